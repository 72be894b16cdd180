//! Reading FIFA CSV data into a [`Dataset`]: the accepted header names of each column,
//! locating them in the header, parsing and filtering the rows, and normalising the traits.

use std::io::Read;

use super::{Dataset, FifaError, Player, Position, NUM_TRAITS, TRAIT_NAMES};

/// Accepted header names of the player id column, preferred first.
pub const ID_COLUMNS: &[&str] = &["id", "sofifa_id"];

/// Accepted header names of the player name column, preferred first (Kaggle files have both
/// `short_name` and `long_name`; the short name matches the trimmed copy's `name`).
pub const NAME_COLUMNS: &[&str] = &["name", "short_name", "long_name"];

/// Accepted header names of the (optional) club column, preferred first.
pub const CLUB_COLUMNS: &[&str] = &["club", "club_name"];

/// Accepted header names of the nationality column, preferred first.
pub const NATIONALITY_COLUMNS: &[&str] = &["nationality", "nationality_name"];

/// Accepted header names of the club line-up position column, preferred first.
pub const POSITION_COLUMNS: &[&str] = &["team_position", "club_position"];

/// Accepted header names of the overall rating column.
pub const OVERALL_COLUMNS: &[&str] = &["overall"];

/// Traits whose column was renamed in some seasons: the [`TRAIT_NAMES`] entry and all the
/// header names accepted for it, preferred first. Other traits are accepted only under their
/// [`TRAIT_NAMES`] entry.
pub const TRAIT_ALIASES: [(&str, &[&str]); 1] = [(
    "defending_marking",
    &["defending_marking", "defending_marking_awareness"],
)];

/// Accepted header names of trait `j` ([`TRAIT_NAMES`]`[j]`), preferred first.
///
/// # Panics
/// If `j >= NUM_TRAITS`.
pub fn trait_columns(j: usize) -> Vec<&'static str> {
    let name = TRAIT_NAMES[j];
    TRAIT_ALIASES
        .iter()
        .find(|(t, _)| *t == name)
        .map_or_else(|| vec![name], |(_, aliases)| aliases.to_vec())
}

/// Inclusive range of `overall` ratings kept by the paper's filter.
const OVERALL_RANGE: std::ops::RangeInclusive<u32> = 60..=70;

/// A column found in the file at hand: its index and its header name as spelt in the file.
#[derive(Clone, Copy)]
struct Column {
    idx: usize,
    header: &'static str,
}

/// The columns the loader reads, located in the file at hand.
struct Columns {
    id: Column,
    name: Column,
    club: Option<Column>,
    nationality: Column,
    team_position: Column,
    overall: Column,
    traits: [Column; NUM_TRAITS],
}

impl Columns {
    fn from_headers(headers: &csv::StringRecord) -> Result<Columns, FifaError> {
        let names: Vec<&str> = headers
            .iter()
            .enumerate()
            .map(|(i, h)| {
                if i == 0 {
                    h.trim_start_matches('\u{feff}').trim()
                } else {
                    h
                }
            })
            .collect();
        // The first accepted name present wins; it must then occur exactly once.
        let locate = |aliases: &[&'static str]| -> Result<Option<Column>, FifaError> {
            for &header in aliases {
                let mut hits = names.iter().enumerate().filter(|(_, &n)| n == header);
                match (hits.next(), hits.next()) {
                    (None, _) => continue,
                    (Some(_), Some(_)) => {
                        return Err(FifaError::DuplicateColumn {
                            path: None,
                            column: header,
                        })
                    }
                    (Some((idx, _)), None) => return Ok(Some(Column { idx, header })),
                }
            }
            Ok(None)
        };
        let find = |column: &'static str, aliases: &[&'static str]| -> Result<Column, FifaError> {
            locate(aliases)?.ok_or_else(|| FifaError::MissingColumn {
                path: None,
                column,
                aliases: aliases.to_vec(),
            })
        };
        let id = find("id", ID_COLUMNS)?;
        let name = find("name", NAME_COLUMNS)?;
        let club = locate(CLUB_COLUMNS)?;
        let nationality = find("nationality", NATIONALITY_COLUMNS)?;
        let team_position = find("team_position", POSITION_COLUMNS)?;
        let overall = find("overall", OVERALL_COLUMNS)?;
        let mut traits = [id; NUM_TRAITS];
        for (j, slot) in traits.iter_mut().enumerate() {
            *slot = find(TRAIT_NAMES[j], &trait_columns(j))?;
        }
        let cols = Columns {
            id,
            name,
            club,
            nationality,
            team_position,
            overall,
            traits,
        };
        Ok(cols)
    }
}

/// Field `idx` of `record` (present: csv enforces equal field counts).
fn field(record: &csv::StringRecord, idx: usize) -> &str {
    record.get(idx).unwrap_or("")
}

fn bad_value(line: u64, column: &'static str, value: &str, expected: &'static str) -> FifaError {
    FifaError::BadValue {
        line,
        column,
        value: value.to_owned(),
        expected,
    }
}

impl Dataset {
    /// Reads and preprocesses FIFA CSV data from any reader (see the module docs for the
    /// conventions). An input whose rows are all filtered out gives an empty dataset.
    pub fn from_reader<R: Read>(r: R) -> Result<Dataset, FifaError> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(r);
        let cols = Columns::from_headers(reader.headers()?)?;

        let mut players = Vec::new();
        let mut record = csv::StringRecord::new();
        // Per trait: the first line of a kept player with the cell empty, and whether any
        // kept player has it filled.
        let mut empty: [Option<u64>; NUM_TRAITS] = [None; NUM_TRAITS];
        let mut filled = [false; NUM_TRAITS];
        while reader.read_record(&mut record)? {
            let line = record.position().map_or(0, |p| p.line());
            let id_str = field(&record, cols.id.idx);
            let id: u64 = id_str
                .parse()
                .map_err(|_| bad_value(line, cols.id.header, id_str, "unsigned integer"))?;
            let overall_str = field(&record, cols.overall.idx);
            let overall: u32 = overall_str.parse().map_err(|_| {
                bad_value(line, cols.overall.header, overall_str, "unsigned integer")
            })?;
            let team_position = field(&record, cols.team_position.idx);
            if !OVERALL_RANGE.contains(&overall) || matches!(team_position, "SUB" | "RES" | "") {
                continue;
            }
            let position = Position::from_team_position(team_position).ok_or_else(|| {
                FifaError::UnknownPosition {
                    line,
                    value: team_position.to_owned(),
                }
            })?;
            let mut traits = vec![0.0; NUM_TRAITS];
            for (j, (slot, col)) in traits.iter_mut().zip(&cols.traits).enumerate() {
                let s = field(&record, col.idx);
                if s.is_empty() {
                    // Decided once every row is read: a column empty everywhere is left
                    // out, one empty only here and there is an error at its first gap.
                    empty[j].get_or_insert(line);
                    continue;
                }
                filled[j] = true;
                *slot = s
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| bad_value(line, col.header, s, "finite number"))?;
            }
            players.push(Player {
                id,
                name: field(&record, cols.name.idx).to_owned(),
                club: cols
                    .club
                    .map_or_else(String::new, |c| field(&record, c.idx).to_owned()),
                nationality: field(&record, cols.nationality.idx).to_owned(),
                position,
                traits,
            });
        }
        let mut kept = Vec::with_capacity(NUM_TRAITS);
        let mut left_out = Vec::new();
        for (j, col) in cols.traits.iter().enumerate() {
            match (empty[j], filled[j]) {
                (Some(line), true) => return Err(bad_value(line, col.header, "", "finite number")),
                (Some(_), false) => left_out.push(TRAIT_NAMES[j]),
                (None, _) => kept.push(j),
            }
        }
        if !left_out.is_empty() {
            tracing::warn!(
                traits = ?left_out,
                "trait columns empty in every kept row are left out (the FIFA 21 release of \
                 players_20.csv has defending_marking empty)"
            );
            for p in &mut players {
                p.traits = kept.iter().map(|&j| p.traits[j]).collect();
            }
        }
        normalise(&mut players, kept.len());
        Ok(Dataset {
            players,
            traits: kept.iter().map(|&j| TRAIT_NAMES[j]).collect(),
            left_out,
        })
    }
}

/// Min-max normalises each of the `traits` traits over `players` in place (constant trait
/// -> 0).
fn normalise(players: &mut [Player], traits: usize) {
    for j in 0..traits {
        let (lo, hi) = players
            .iter()
            .map(|p| p.traits[j])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        let range = hi - lo;
        for p in players.iter_mut() {
            p.traits[j] = if range > 0.0 {
                (p.traits[j] - lo) / range
            } else {
                0.0
            };
        }
    }
}
