//! Tests of the loader on the fixture and on hand-made files.

use super::*;
use std::collections::{HashMap, HashSet};

/// The fixture: 40 rows of the real file (header and BOM kept), 27 of them pass the filter.
const FIXTURE: &[u8] = include_bytes!("../../tests/data/fifa_fixture.csv");
const FIXTURE_KEPT: usize = 27;
const FIXTURE_COUNTS: [usize; 4] = [3, 9, 9, 6];

fn fixture() -> Dataset {
    Dataset::from_reader(FIXTURE).expect("fixture loads")
}

/// Header and records of the fixture, BOM stripped.
fn fixture_table() -> (Vec<String>, Vec<Vec<String>>) {
    let mut rdr = csv::Reader::from_reader(FIXTURE);
    let mut headers: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    headers[0] = headers[0].trim_start_matches('\u{feff}').to_owned();
    let rows = rdr
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (headers, rows)
}

fn to_csv(headers: &[String], rows: &[Vec<String>]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(headers).unwrap();
    for r in rows {
        w.write_record(r).unwrap();
    }
    w.into_inner().unwrap()
}

fn col(headers: &[String], name: &str) -> usize {
    headers.iter().position(|h| h == name).unwrap()
}

#[test]
fn fixture_has_bom_and_loads_expected_count() {
    assert!(FIXTURE.starts_with(b"\xEF\xBB\xBF"));
    let ds = fixture();
    assert_eq!(ds.len(), FIXTURE_KEPT);
    assert_eq!(ds.position_counts(), FIXTURE_COUNTS);
    let first = &ds.players[0];
    assert_eq!(
        (first.id, first.name.as_str(), first.nationality.as_str()),
        (212129, "Borja López", "Spain")
    );
    assert_eq!(first.position, Position::Defence);
}

#[test]
fn load_from_path_and_io_error() {
    let path = std::env::temp_dir().join(format!("muster-fifa-{}.csv", std::process::id()));
    std::fs::write(&path, FIXTURE).unwrap();
    let loaded = Dataset::load(&path);
    std::fs::remove_file(&path).unwrap();
    assert_eq!(loaded.unwrap(), fixture());
    // Header errors from a file name the file.
    let (mut headers, mut rows) = fixture_table();
    let c = col(&headers, "id");
    headers.remove(c);
    for r in &mut rows {
        r.remove(c);
    }
    std::fs::write(&path, to_csv(&headers, &rows)).unwrap();
    let err = Dataset::load(&path).unwrap_err();
    std::fs::remove_file(&path).unwrap();
    assert!(matches!(&err, FifaError::MissingColumn { path: Some(p), .. } if *p == path));
    assert_eq!(
        err.to_string(),
        format!(
            "{}: no column for \"id\" (looked for: id, sofifa_id)",
            path.display()
        )
    );
    match Dataset::load(Path::new("/nonexistent/players_20.csv")) {
        Err(FifaError::Io { path, .. }) => assert!(path.ends_with("players_20.csv")),
        other => panic!("expected Io error, got {other:?}"),
    }
}

#[test]
fn column_order_extra_columns_and_no_bom_do_not_matter() {
    let (mut headers, mut rows) = fixture_table();
    // Reverse all columns and add an extra one in the middle; no BOM.
    headers.reverse();
    headers.insert(10, "extra_column".into());
    for r in &mut rows {
        r.reverse();
        r.insert(10, "whatever".into());
    }
    let ds = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap();
    assert_eq!(ds, fixture());
}

#[test]
fn tiny_inline_csv_with_swapped_columns() {
    // `overall` first and `id` last, plus an unknown column; whitespace is trimmed.
    let mut header = vec!["overall", "unused", "team_position", "name", "nationality"];
    header.extend(TRAIT_NAMES);
    header.push("id");
    let row = |overall: &str, pos: &str, name: &str, nat: &str, base: u32, id: u64| {
        let mut r: Vec<String> = vec![overall.into(), "x".into(), pos.into()];
        r.push(name.into());
        r.push(nat.into());
        r.extend((0..NUM_TRAITS as u32).map(|j| (base + j).to_string()));
        r.push(format!(" {id} "));
        r.join(",")
    };
    let text = [
        header.join(","),
        row("65", "ST", "A", "X", 10, 1),
        row("65", "SUB", "B", "X", 99, 2),
        row("70", "GK", "C", "Y", 20, 3),
        row("71", "GK", "D", "Y", 99, 4),
    ]
    .join("\n");
    let ds = Dataset::from_reader(text.as_bytes()).unwrap();
    assert_eq!(ds.len(), 2);
    assert_eq!(
        (ds.players[0].id, ds.players[0].position),
        (1, Position::Attack)
    );
    assert_eq!(
        (ds.players[1].id, ds.players[1].position),
        (3, Position::Goalkeeper)
    );
    assert!(ds.players[0].traits.iter().all(|&v| v == 0.0));
    assert!(ds.players[1].traits.iter().all(|&v| v == 1.0));
}

#[test]
fn constant_trait_maps_to_zero() {
    let (headers, mut rows) = fixture_table();
    let c = col(&headers, "power_jumping");
    for r in &mut rows {
        r[c] = "55".into();
    }
    let ds = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap();
    let j = trait_index("power_jumping").unwrap();
    assert!(ds.players.iter().all(|p| p.traits[j] == 0.0));
}

#[test]
fn missing_column_is_named() {
    for missing in ["mentality_vision", "team_position", "id"] {
        let (mut headers, mut rows) = fixture_table();
        let c = col(&headers, missing);
        headers.remove(c);
        for r in &mut rows {
            r.remove(c);
        }
        match Dataset::from_reader(&to_csv(&headers, &rows)[..]) {
            Err(FifaError::MissingColumn { path, column, .. }) => {
                assert_eq!((path, column), (None, missing))
            }
            other => panic!("expected MissingColumn, got {other:?}"),
        }
    }
}

#[test]
fn missing_column_message_lists_aliases() {
    let cases = [
        (
            "id",
            "FIFA CSV: no column for \"id\" (looked for: id, sofifa_id)",
        ),
        (
            "defending_marking",
            "FIFA CSV: no column for \"defending_marking\" \
             (looked for: defending_marking, defending_marking_awareness)",
        ),
        ("age", "FIFA CSV: no column for \"age\" (looked for: age)"),
    ];
    for (missing, message) in cases {
        let (mut headers, mut rows) = fixture_table();
        let c = col(&headers, missing);
        headers.remove(c);
        for r in &mut rows {
            r.remove(c);
        }
        let err = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap_err();
        assert_eq!(err.to_string(), message);
    }
    // Without a club column the file loads; the club is then empty.
    let (mut headers, mut rows) = fixture_table();
    let c = col(&headers, "club");
    headers.remove(c);
    for r in &mut rows {
        r.remove(c);
    }
    let ds = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap();
    assert!(ds.players.iter().all(|p| p.club.is_empty()));
    let with_club = fixture();
    assert_eq!(with_club.players[0].club, "Real Sporting de Gijón");
    let strip = |ds: Dataset| -> Vec<Player> {
        ds.players
            .into_iter()
            .map(|p| Player {
                club: String::new(),
                ..p
            })
            .collect()
    };
    assert_eq!(strip(ds), strip(with_club));
}

#[test]
fn aliases_follow_preference_order() {
    let (mut headers, mut rows) = fixture_table();
    let id = col(&headers, "id");
    let name = col(&headers, "name");
    let marking = col(&headers, "defending_marking");
    // Lower-preference duplicates of id / name / marking that must be ignored.
    headers.extend(["sofifa_id", "long_name", "defending_marking_awareness"].map(String::from));
    headers.extend(["sofifa_id", "long_name"].map(String::from));
    for r in &mut rows {
        r.extend(["1", "Long Name", "0", "2", "Other"].map(String::from));
    }
    assert_eq!(
        Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap(),
        fixture()
    );
    // Renaming the preferred ones: the next accepted name is used.
    headers.truncate(headers.len() - 5);
    for r in &mut rows {
        r.truncate(r.len() - 5);
    }
    headers[id] = "sofifa_id".into();
    headers[name] = "short_name".into();
    headers[marking] = "defending_marking_awareness".into();
    headers.push("long_name".into());
    for r in &mut rows {
        r.push(format!("{} (long)", r[name]));
    }
    assert_eq!(
        Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap(),
        fixture()
    );
    // With only long_name, that is the name.
    headers[name] = "unused".into();
    let ds = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap();
    assert_eq!(ds.players[0].name, "Borja López (long)");
    // Value errors name the column as spelt in the file.
    rows[3][id] = "x".into();
    assert!(matches!(
        Dataset::from_reader(&to_csv(&headers, &rows)[..]),
        Err(FifaError::BadValue {
            line: 5,
            column: "sofifa_id",
            ..
        })
    ));
    // The chosen name twice is ambiguous, even with a lower-preference one present.
    headers[id] = "id".into();
    headers[name] = "id".into();
    headers.push("sofifa_id".into());
    for r in &mut rows {
        r.push("7".into());
    }
    let err = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap_err();
    assert!(matches!(
        err,
        FifaError::DuplicateColumn {
            path: None,
            column: "id"
        }
    ));
    assert_eq!(
        err.to_string(),
        "FIFA CSV: column \"id\" appears more than once in the header"
    );
}

#[test]
fn trait_column_tables() {
    for (j, name) in TRAIT_NAMES.iter().enumerate() {
        let cols = trait_columns(j);
        assert_eq!(cols[0], *name, "the TRAIT_NAMES entry comes first");
        let expected = usize::from(*name == "defending_marking") + 1;
        assert_eq!(cols.len(), expected, "{name}");
    }
    for (t, aliases) in TRAIT_ALIASES {
        assert!(trait_index(t).is_some());
        assert_eq!(aliases[0], t);
    }
    for table in [
        ID_COLUMNS,
        NAME_COLUMNS,
        CLUB_COLUMNS,
        NATIONALITY_COLUMNS,
        POSITION_COLUMNS,
        OVERALL_COLUMNS,
    ] {
        assert!(!table.is_empty());
        assert!(table.iter().all(|h| trait_index(h).is_none()));
    }
}

#[test]
fn duplicate_column_is_named() {
    let (mut headers, mut rows) = fixture_table();
    headers.push("overall".into());
    for r in &mut rows {
        r.push("65".into());
    }
    assert!(matches!(
        Dataset::from_reader(&to_csv(&headers, &rows)[..]),
        Err(FifaError::DuplicateColumn {
            path: None,
            column: "overall"
        })
    ));
}

#[test]
fn bad_value_names_line_and_column() {
    let (headers, rows) = fixture_table();
    // rows[3] is line 5 of the file (header is line 1); it is a kept player.
    let kept_row = 3;
    assert_eq!(rows[kept_row][col(&headers, "id")], "212129");
    for (column, value) in [
        ("skill_curve", "abc"),
        ("age", ""),
        ("height_cm", "NaN"),
        ("overall", "6x"),
        ("id", "-1"),
    ] {
        let mut rows = rows.clone();
        rows[kept_row][col(&headers, column)] = value.into();
        let err = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap_err();
        match &err {
            FifaError::BadValue {
                line,
                column: c,
                value: v,
                ..
            } => assert_eq!((*line, *c, v.as_str()), (5, column, value)),
            other => panic!("expected BadValue, got {other:?}"),
        }
        assert!(err.to_string().contains("line 5"), "{err}");
    }
    // Traits of a filtered-out row are not validated; `overall` is.
    let sub_row = rows
        .iter()
        .position(|r| r[col(&headers, "team_position")] == "SUB")
        .unwrap();
    let mut bad_trait = rows.clone();
    bad_trait[sub_row][col(&headers, "skill_curve")] = "abc".into();
    assert!(Dataset::from_reader(&to_csv(&headers, &bad_trait)[..]).is_ok());
    let mut bad_overall = rows.clone();
    bad_overall[sub_row][col(&headers, "overall")] = "abc".into();
    assert!(matches!(
        Dataset::from_reader(&to_csv(&headers, &bad_overall)[..]),
        Err(FifaError::BadValue { line, column: "overall", .. }) if line == sub_row as u64 + 2
    ));
}

/// The FIFA 21 release of `players_20.csv`: `defending_marking` is empty in every row. The
/// column is left out (36 traits, the others unchanged); a column empty in only some kept
/// rows is still an error (`bad_value_names_line_and_column`, "age").
#[test]
fn a_trait_column_empty_for_every_kept_player_is_left_out() {
    let (headers, mut rows) = fixture_table();
    let full = fixture();
    let j = col(&headers, "defending_marking");
    for r in &mut rows {
        r[j] = String::new();
    }
    let ds = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap();
    assert_eq!(ds.left_out, vec!["defending_marking"]);
    assert_eq!(ds.num_traits(), NUM_TRAITS - 1);
    assert!(!ds.traits.contains(&"defending_marking"));
    let gone = trait_index("defending_marking").unwrap();
    assert_eq!(ds.len(), full.len());
    for (p, q) in ds.players.iter().zip(&full.players) {
        assert_eq!(p.traits.len(), NUM_TRAITS - 1);
        let kept: Vec<f64> = (0..NUM_TRAITS)
            .filter(|&t| t != gone)
            .map(|t| q.traits[t])
            .collect();
        assert_eq!(p.traits, kept);
    }
    // Empty only where the row is filtered out (overall outside 60..=70, SUB, RES): the
    // kept players have it, so nothing is left out.
    let (headers, mut rows) = fixture_table();
    let pos = col(&headers, "team_position");
    for r in &mut rows {
        if r[pos] == "SUB" {
            r[j] = String::new();
        }
    }
    let ds = Dataset::from_reader(&to_csv(&headers, &rows)[..]).unwrap();
    assert!(ds.left_out.is_empty());
    assert_eq!(ds, full);
}

#[test]
fn unknown_position_of_kept_player_is_error() {
    let (headers, mut rows) = fixture_table();
    rows[3][col(&headers, "team_position")] = "LIB".into();
    match Dataset::from_reader(&to_csv(&headers, &rows)[..]) {
        Err(FifaError::UnknownPosition { line: 5, value }) => assert_eq!(value, "LIB"),
        other => panic!("expected UnknownPosition, got {other:?}"),
    }
}

#[test]
fn ragged_row_is_csv_error_with_line() {
    let mut text = FIXTURE.to_vec();
    text.extend_from_slice(b"1,2,3\n");
    match Dataset::from_reader(&text[..]) {
        Err(FifaError::Csv { line, .. }) => assert_eq!(line, Some(42)),
        other => panic!("expected Csv error, got {other:?}"),
    }
}

#[test]
fn normalisation_spans_zero_to_one() {
    let ds = fixture();
    for (j, name) in TRAIT_NAMES.iter().enumerate() {
        let vals: Vec<f64> = ds.players.iter().map(|p| p.traits[j]).collect();
        let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!((lo, hi), (0.0, 1.0), "trait {name}");
    }
}

#[test]
fn position_mapping() {
    for (i, p) in Position::ALL.iter().enumerate() {
        assert_eq!(p.index(), i);
        assert_eq!(Position::from_index(i), Some(*p));
    }
    assert_eq!(Position::from_index(4), None);
    let codes = [
        ("GK", 1, Position::Goalkeeper),
        ("CB LCB RCB LB RB LWB RWB", 7, Position::Defence),
        (
            "CDM LDM RDM CM LCM RCM CAM LAM RAM LM RM",
            11,
            Position::Midfield,
        ),
        ("LW RW LF RF CF ST LS RS", 8, Position::Attack),
    ];
    for (list, n, pos) in codes {
        let list: Vec<&str> = list.split(' ').collect();
        assert_eq!(list.len(), n);
        for code in list {
            assert_eq!(Position::from_team_position(code), Some(pos), "{code}");
        }
    }
    for code in ["SUB", "RES", "", "gk", "LIB"] {
        assert_eq!(Position::from_team_position(code), None);
    }
    assert_eq!(LINEUP.iter().sum::<usize>(), LINEUP_SIZE);
    for (t, &n) in LINEUP.iter().enumerate() {
        let slots = LINEUP_POSITIONS.iter().filter(|p| p.index() == t).count();
        assert_eq!(slots, n);
    }
    assert_eq!(TRAIT_NAMES.iter().collect::<HashSet<_>>().len(), NUM_TRAITS);
}

#[test]
fn folds_partition_and_keep_nationalities_together() {
    let ds = fixture();
    for k in [1, 2, 3, 5, 10] {
        for seed in 0..5 {
            let folds = ds.nationality_folds(k, seed);
            assert_eq!(folds.len(), k);
            let mut all: Vec<usize> = folds.concat();
            all.sort_unstable();
            assert_eq!(all, (0..ds.len()).collect::<Vec<_>>());
            let mut fold_of: HashMap<&str, usize> = HashMap::new();
            for (f, fold) in folds.iter().enumerate() {
                assert!(fold.windows(2).all(|w| w[0] < w[1]));
                for &i in fold {
                    let nat = ds.players[i].nationality.as_str();
                    assert_eq!(*fold_of.entry(nat).or_insert(f), f, "{nat} split");
                }
            }
            assert_eq!(folds, ds.nationality_folds(k, seed), "deterministic");
        }
    }
    assert!(ds.nationality_folds(0, 1).is_empty());
}

#[test]
fn folds_are_balanced_for_equal_groups() {
    // 12 nationalities of 3 players each into 4 folds: exactly 9 players per fold.
    let base = fixture().players[0].clone();
    let players = (0..36)
        .map(|i| Player {
            id: i as u64,
            nationality: format!("N{}", i % 12),
            ..base.clone()
        })
        .collect();
    let ds = Dataset::with_all_traits(players);
    for seed in 0..10 {
        let sizes: Vec<usize> = ds.nationality_folds(4, seed).iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![9; 4]);
    }
    assert_ne!(ds.nationality_folds(4, 0), ds.nationality_folds(4, 1));
}

#[test]
fn lineup_sampling_positions() {
    let ds = fixture();
    let pool: Vec<usize> = (0..ds.len()).collect();
    let mut rng = StdRng::seed_from_u64(42);
    let mut seen = HashSet::new();
    for _ in 0..200 {
        let lineup = ds
            .sample_lineup(&pool, &mut rng)
            .expect("fixture has enough");
        for (slot, &i) in lineup.iter().enumerate() {
            assert_eq!(ds.players[i].position, LINEUP_POSITIONS[slot]);
        }
        assert_eq!(lineup.iter().collect::<HashSet<_>>().len(), LINEUP_SIZE);
        for block in [&lineup[1..5], &lineup[5..9], &lineup[9..11]] {
            assert!(block.windows(2).all(|w| w[0] < w[1]));
        }
        seen.extend(lineup);
    }
    assert_eq!(seen.len(), ds.len(), "every player gets drawn eventually");

    // Deterministic for a seed; duplicates in the pool count once.
    let a = ds.sample_lineup(&pool, &mut StdRng::seed_from_u64(7));
    let doubled: Vec<usize> = pool.iter().chain(&pool).copied().collect();
    let b = ds.sample_lineup(&doubled, &mut StdRng::seed_from_u64(7));
    assert_eq!(a, b);

    // Too few attackers (only one) -> None.
    let one_attacker: Vec<usize> = {
        let mut attackers_seen = 0;
        pool.iter()
            .copied()
            .filter(|&i| {
                if ds.players[i].position != Position::Attack {
                    return true;
                }
                attackers_seen += 1;
                attackers_seen == 1
            })
            .collect()
    };
    assert_eq!(ds.sample_lineup(&one_attacker, &mut rng), None);
    assert_eq!(ds.sample_lineup(&[], &mut rng), None);

    // Works with a trait object too.
    let dyn_rng: &mut dyn rand::RngCore = &mut rng;
    assert!(ds.sample_lineup(&pool, dyn_rng).is_some());
}
