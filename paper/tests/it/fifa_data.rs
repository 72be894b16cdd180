//! Checks the loader against the real `players_20.csv` (those tests are skipped if the file is
//! absent) and against the Kaggle layouts of the same data, built from the trimmed fixture
//! `tests/data/fifa_fixture.csv` (40 rows of the real file) into temporary files.

use std::collections::{HashMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use muster_paper::fifa::{Dataset, FifaError, Position, TRAIT_NAMES};
use rand::SeedableRng;

fn data_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/fifa20/players_20.csv")
}

fn load() -> Option<Dataset> {
    let path = data_path();
    if !path.exists() {
        println!("skipping: {} not found", path.display());
        return None;
    }
    let t = Instant::now();
    let ds = Dataset::load(&path).expect("real file loads");
    println!("loaded {} players in {:?}", ds.len(), t.elapsed());
    Some(ds)
}

#[test]
fn real_file_counts() {
    let Some(ds) = load() else { return };
    let counts = ds.position_counts();
    for p in Position::ALL {
        println!("{p}: {}", counts[p.index()]);
    }
    assert_eq!(ds.len(), 4104);
    assert_eq!(counts, [361, 1613, 1500, 630]);
    assert_eq!(
        ds.players[0].name, "A. Pinamonti",
        "first kept player in file order"
    );
}

#[test]
fn real_file_traits_normalised() {
    let Some(ds) = load() else { return };
    for (j, name) in TRAIT_NAMES.iter().enumerate() {
        let vals = ds.players.iter().map(|p| p.traits[j]);
        let lo = vals.clone().fold(f64::INFINITY, f64::min);
        let hi = vals.fold(f64::NEG_INFINITY, f64::max);
        assert_eq!((lo, hi), (0.0, 1.0), "trait {name}");
    }
}

#[test]
fn real_file_folds_and_lineups() {
    let Some(ds) = load() else { return };
    let folds = ds.nationality_folds(5, 0);
    let sizes: Vec<usize> = folds.iter().map(Vec::len).collect();
    println!("5 nationality folds (seed 0): {sizes:?}");
    assert_eq!(sizes.iter().sum::<usize>(), ds.len());
    let mut fold_of = HashMap::new();
    for (f, fold) in folds.iter().enumerate() {
        for &i in fold {
            let nat = ds.players[i].nationality.as_str();
            assert_eq!(*fold_of.entry(nat).or_insert(f), f);
        }
    }
    println!("{} nationalities", fold_of.len());
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for fold in &folds {
        let lineup = ds
            .sample_lineup(fold, &mut rng)
            .expect("each fold fields a team");
        assert!(lineup.iter().all(|i| fold.contains(i)));
    }
}

/// FNV-1a over everything a kept player carries (ids, names, positions, trait bits).
fn fingerprint(ds: &Dataset) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for p in &ds.players {
        eat(&p.id.to_le_bytes());
        eat(p.name.as_bytes());
        eat(&[0]);
        eat(p.nationality.as_bytes());
        eat(&[0, p.position.index() as u8]);
        for &t in &p.traits {
            eat(&t.to_bits().to_le_bytes());
        }
    }
    h
}

/// Fingerprint of the real file's kept players as loaded before the loader learnt the Kaggle
/// layouts; the study's figures depend on it staying the same.
const REAL_FILE_FINGERPRINT: u64 = 0xf4fe_232b_e69a_06ee;

#[test]
fn real_file_fingerprint_unchanged() {
    let Some(ds) = load() else { return };
    println!("fingerprint {:#018x}", fingerprint(&ds));
    assert_eq!(fingerprint(&ds), REAL_FILE_FINGERPRINT);
}

/// Header of the Kaggle "FIFA 20 complete player dataset" `players_20.csv` (104 columns).
const KAGGLE_20_HEADER: &str = "sofifa_id,player_url,short_name,long_name,age,dob,height_cm,\
    weight_kg,nationality,club,overall,potential,value_eur,wage_eur,player_positions,\
    preferred_foot,international_reputation,weak_foot,skill_moves,work_rate,body_type,real_face,\
    release_clause_eur,player_tags,team_position,team_jersey_number,loaned_from,joined,\
    contract_valid_until,nation_position,nation_jersey_number,pace,shooting,passing,dribbling,\
    defending,physic,gk_diving,gk_handling,gk_kicking,gk_reflexes,gk_speed,gk_positioning,\
    player_traits,attacking_crossing,attacking_finishing,attacking_heading_accuracy,\
    attacking_short_passing,attacking_volleys,skill_dribbling,skill_curve,skill_fk_accuracy,\
    skill_long_passing,skill_ball_control,movement_acceleration,movement_sprint_speed,\
    movement_agility,movement_reactions,movement_balance,power_shot_power,power_jumping,\
    power_stamina,power_strength,power_long_shots,mentality_aggression,mentality_interceptions,\
    mentality_positioning,mentality_vision,mentality_penalties,mentality_composure,\
    defending_marking,defending_standing_tackle,defending_sliding_tackle,goalkeeping_diving,\
    goalkeeping_handling,goalkeeping_kicking,goalkeeping_positioning,goalkeeping_reflexes,ls,st,\
    rs,lw,lf,cf,rf,rw,lam,cam,ram,lm,lcm,cm,rcm,rm,lwb,ldm,cdm,rdm,rwb,lb,lcb,cb,rcb,rb";

/// A CSV file as header and rows (a leading byte-order mark is dropped).
struct Table {
    headers: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Table {
        let mut rdr = csv::Reader::from_path(path).unwrap();
        let mut headers: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
        headers[0] = headers[0].trim_start_matches('\u{feff}').to_owned();
        let rows = rdr
            .records()
            .map(|r| r.unwrap().iter().map(String::from).collect())
            .collect();
        Table { headers, rows }
    }

    fn fixture() -> Table {
        Table::read(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/fifa_fixture.csv"))
    }

    fn col(&self, name: &str) -> usize {
        let mut hits = self.headers.iter().enumerate().filter(|(_, h)| *h == name);
        let (i, _) = hits.next().unwrap_or_else(|| panic!("no column {name}"));
        assert!(hits.next().is_none(), "{name} twice");
        i
    }

    /// The table with columns `headers`: each taken from the column of this table named by
    /// `source` (which maps a new header name to an old one, or `None`), or else made up by
    /// `fill(header, row)`.
    fn relayout(
        &self,
        headers: &[&str],
        source: impl Fn(&str) -> Option<&'static str>,
        fill: impl Fn(&str, &[String]) -> String,
    ) -> Table {
        let picks: Vec<Option<usize>> = headers
            .iter()
            .map(|h| source(h).map(|old| self.col(old)))
            .collect();
        let rows = self
            .rows
            .iter()
            .map(|r| {
                picks
                    .iter()
                    .zip(headers)
                    .map(|(pick, h)| pick.map_or_else(|| fill(h, r), |i| r[i].clone()))
                    .collect()
            })
            .collect();
        Table {
            headers: headers.iter().map(|h| h.to_string()).collect(),
            rows,
        }
    }

    /// Writes the table to a fresh temporary `players*.csv` file.
    fn write(&self) -> tempfile::NamedTempFile {
        let mut file = tempfile::Builder::new()
            .prefix("players")
            .suffix(".csv")
            .tempfile()
            .unwrap();
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&self.headers).unwrap();
        for r in &self.rows {
            w.write_record(r).unwrap();
        }
        file.write_all(&w.into_inner().unwrap()).unwrap();
        file.flush().unwrap();
        file
    }
}

/// The trimmed copy's column that a Kaggle FIFA 20 column corresponds to, if it has one.
fn trimmed_source_20(kaggle: &str) -> Option<&'static str> {
    match kaggle {
        "sofifa_id" => Some("id"),
        "short_name" => Some("name"),
        other => TRIMMED_COLUMNS.iter().find(|&&c| c == other).copied(),
    }
}

/// Columns of the trimmed copy (and of the fixture), in its order.
const TRIMMED_COLUMNS: [&str; 64] = [
    "id",
    "name",
    "age",
    "height_cm",
    "weight_kg",
    "nationality",
    "club",
    "value_eur",
    "wage_eur",
    "player_positions",
    "preferred_foot",
    "international_reputation",
    "weak_foot",
    "skill_moves",
    "release_clause_eur",
    "team_position",
    "contract_valid_until",
    "pace",
    "shooting",
    "passing",
    "dribbling",
    "defending",
    "physic",
    "gk_diving",
    "gk_handling",
    "gk_kicking",
    "gk_reflexes",
    "gk_speed",
    "gk_positioning",
    "attacking_crossing",
    "attacking_finishing",
    "attacking_heading_accuracy",
    "attacking_short_passing",
    "attacking_volleys",
    "skill_dribbling",
    "skill_curve",
    "skill_fk_accuracy",
    "skill_long_passing",
    "skill_ball_control",
    "movement_acceleration",
    "movement_sprint_speed",
    "movement_agility",
    "movement_reactions",
    "movement_balance",
    "power_shot_power",
    "power_jumping",
    "power_stamina",
    "power_strength",
    "power_long_shots",
    "mentality_aggression",
    "mentality_interceptions",
    "mentality_positioning",
    "mentality_vision",
    "mentality_penalties",
    "mentality_composure",
    "defending_marking",
    "defending_standing_tackle",
    "defending_sliding_tackle",
    "goalkeeping_diving",
    "goalkeeping_handling",
    "goalkeeping_kicking",
    "goalkeeping_positioning",
    "goalkeeping_reflexes",
    "overall",
];

/// Made-up values for the Kaggle columns the trimmed copy lacks (some contain commas).
fn kaggle_extra(header: &str, row: &[String]) -> String {
    match header {
        "player_url" => format!("https://sofifa.com/player/{}/x/20/159586", row[0]),
        "long_name" => format!("{} Long", row[1]),
        "dob" => "1994-06-24".into(),
        "potential" => "72".into(),
        "work_rate" => "Medium/High".into(),
        "body_type" => "Normal".into(),
        "real_face" => "No".into(),
        "player_tags" => "#Speedster, #Dribbler".into(),
        "player_traits" => "Finesse Shot, Long Shot Taker (CPU AI Only)".into(),
        "team_jersey_number" | "nation_jersey_number" => "9".into(),
        "joined" => "2019-07-01".into(),
        "loaned_from" | "nation_position" => String::new(),
        position_rating => {
            assert!(matches!(position_rating.len(), 2 | 3), "{position_rating}");
            "63+2".into()
        }
    }
}

/// The fixture's rows in the Kaggle FIFA 20 layout: its 104 columns in its order.
fn kaggle_20(trimmed: &Table) -> Table {
    let headers: Vec<&str> = KAGGLE_20_HEADER.split(',').map(str::trim).collect();
    assert_eq!(headers.len(), 104);
    assert_eq!(headers.iter().collect::<HashSet<_>>().len(), 104);
    trimmed.relayout(&headers, trimmed_source_20, kaggle_extra)
}

fn load_table(table: &Table) -> Result<Dataset, FifaError> {
    let file = table.write();
    Dataset::load(file.path())
}

#[test]
fn kaggle_20_layout_gives_same_players_as_trimmed() {
    let trimmed = Table::fixture();
    assert_eq!(trimmed.headers, TRIMMED_COLUMNS);
    let kaggle = kaggle_20(&trimmed);
    // Really another layout: other names, other order, more columns.
    assert_ne!(kaggle.col("overall"), trimmed.col("overall"));
    assert_ne!(kaggle.col("club"), trimmed.col("club"));
    assert!(kaggle.rows[0][kaggle.col("player_tags")].contains(','));
    assert!(kaggle.headers.iter().all(|h| h != "id" && h != "name"));

    let expected = load_table(&trimmed).unwrap();
    assert_eq!(
        expected,
        Dataset::load(
            &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/fifa_fixture.csv")
        )
        .unwrap(),
        "re-written fixture loads as the fixture"
    );
    let ds = load_table(&kaggle).unwrap();
    assert_eq!(ds, expected);
    assert_eq!(ds.len(), 27);
    let first = &ds.players[0];
    assert_eq!(
        (first.id, first.name.as_str(), first.club.as_str()),
        (212129, "Borja López", "Real Sporting de Gijón"),
        "short_name, not long_name"
    );
    // Bit-identical traits, not just equal within tolerance.
    for (a, b) in ds.players.iter().zip(&expected.players) {
        for (x, y) in a.traits.iter().zip(&b.traits) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }

    // The Kaggle columns shuffled: order does not matter.
    let mut order: Vec<usize> = (0..kaggle.headers.len()).collect();
    rand::seq::SliceRandom::shuffle(&mut order[..], &mut rand::rngs::StdRng::seed_from_u64(20));
    let shuffled = Table {
        headers: order.iter().map(|&i| kaggle.headers[i].clone()).collect(),
        rows: kaggle
            .rows
            .iter()
            .map(|r| order.iter().map(|&i| r[i].clone()).collect())
            .collect(),
    };
    assert_ne!(shuffled.headers, kaggle.headers);
    assert_eq!(load_table(&shuffled).unwrap(), expected);
}

/// The names later seasons of the Kaggle dataset use (FIFA 21/22 files).
fn later_season_source(header: &str) -> Option<&'static str> {
    match header {
        "club_name" => Some("club"),
        "nationality_name" => Some("nationality"),
        "club_position" => Some("team_position"),
        "defending_marking_awareness" => Some("defending_marking"),
        "club" | "nationality" | "team_position" | "defending_marking" => None,
        other => trimmed_source_20(other),
    }
}

#[test]
fn later_season_column_names_load() {
    let trimmed = Table::fixture();
    let expected = load_table(&trimmed).unwrap();
    let mut headers: Vec<&str> = KAGGLE_20_HEADER
        .split(',')
        .map(str::trim)
        .map(|h| match h {
            "club" => "club_name",
            "nationality" => "nationality_name",
            "team_position" => "club_position",
            "defending_marking" => "defending_marking_awareness",
            "gk_speed" => "goalkeeping_speed",
            other => other,
        })
        .filter(|h| !h.starts_with("gk_"))
        .collect();
    headers.extend([
        "club_team_id",
        "league_name",
        "nationality_id",
        "nation_team_id",
    ]);
    headers.reverse();
    let fill = |h: &str, r: &[String]| match h {
        "goalkeeping_speed" => String::new(),
        "club_team_id" | "nationality_id" | "nation_team_id" => "241".into(),
        "league_name" => "Spain Segunda División".into(),
        other => kaggle_extra(other, r),
    };
    let later = trimmed.relayout(&headers, later_season_source, fill);
    for old in ["club", "nationality", "team_position", "defending_marking"] {
        assert!(later.headers.iter().all(|h| h != old));
    }
    let ds = load_table(&later).unwrap();
    assert_eq!(ds, expected);
    assert_eq!(ds.players[0].club, "Real Sporting de Gijón");
}

#[test]
fn missing_id_column_names_its_aliases() {
    let mut kaggle = kaggle_20(&Table::fixture());
    let c = kaggle.col("sofifa_id");
    kaggle.headers[c] = "player_id".into();
    let file = kaggle.write();
    let err = Dataset::load(file.path()).unwrap_err();
    match &err {
        FifaError::MissingColumn {
            path,
            column,
            aliases,
        } => {
            assert_eq!(path.as_deref(), Some(file.path()));
            assert_eq!(*column, "id");
            assert_eq!(aliases, &["id", "sofifa_id"]);
        }
        other => panic!("expected MissingColumn, got {other:?}"),
    }
    assert_eq!(
        err.to_string(),
        format!(
            "{}: no column for \"id\" (looked for: id, sofifa_id)",
            file.path().display()
        )
    );

    // Likewise a position column under neither name.
    let mut kaggle = kaggle_20(&Table::fixture());
    let c = kaggle.col("team_position");
    kaggle.headers[c] = "position".into();
    let err = load_table(&kaggle).unwrap_err().to_string();
    assert!(
        err.ends_with(
            ": no column for \"team_position\" (looked for: team_position, club_position)"
        ),
        "{err}"
    );
}

#[test]
fn real_file_in_kaggle_layout_loads_the_same() {
    let Some(expected) = load() else { return };
    let kaggle = kaggle_20(&Table::read(&data_path()));
    assert_eq!(kaggle.rows.len(), 18_278);
    let ds = load_table(&kaggle).unwrap();
    assert_eq!(fingerprint(&ds), REAL_FILE_FINGERPRINT);
    assert_eq!(ds, expected);
}
