//! FIFA 20 player data (`players_20.csv`) as used in the paper's football experiment.
//!
//! # Accepted layouts
//!
//! Two layouts of the same sofifa.com data are read, and any mix of them:
//!
//! * the **trimmed copy** shipped with the study (`shared/data/fifa20/players_20.csv`: columns
//!   `id`, `name`, `club`, `nationality`, `team_position`, `overall`, the 37 traits and some
//!   others);
//! * the **Kaggle "FIFA 20 complete player dataset"** `players_20.csv` (`sofifa_id`,
//!   `short_name`, `long_name`, `club`, `nationality`, `team_position`, ...), and the files of
//!   other seasons of that dataset, which renamed some columns (`club_name`,
//!   `nationality_name`, `club_position`, `defending_marking_awareness`).
//!
//! Each column the loader reads is found under the first of its accepted header names, in this
//! order of preference, that the header contains:
//!
//! | column          | accepted header names (preferred first)              | required |
//! |-----------------|------------------------------------------------------|----------|
//! | id              | `id`, `sofifa_id`                                    | yes      |
//! | name            | `name`, `short_name`, `long_name`                    | yes      |
//! | club            | `club`, `club_name`                                  | no       |
//! | nationality     | `nationality`, `nationality_name`                    | yes      |
//! | position        | `team_position`, `club_position`                     | yes      |
//! | overall         | `overall`                                            | yes      |
//! | each trait      | its [`TRAIT_NAMES`] entry, plus [`TRAIT_ALIASES`]:   | yes      |
//! |                 | `defending_marking`, `defending_marking_awareness`   |          |
//!
//! So a Kaggle file that has both `short_name` and `long_name` gives the short name, like the
//! trimmed copy's `name`. The goalkeeping traits are the `goalkeeping_*` columns, which keep
//! their names in every season (the `gk_*` summary columns and `goalkeeping_speed` are not
//! used). The tables are [`ID_COLUMNS`], [`NAME_COLUMNS`], [`CLUB_COLUMNS`],
//! [`NATIONALITY_COLUMNS`], [`POSITION_COLUMNS`], [`OVERALL_COLUMNS`] and [`TRAIT_ALIASES`]
//! (see also [`trait_columns`]).
//!
//! A required column absent under every accepted name is [`FifaError::MissingColumn`], e.g.
//! `players.csv: no column for "id" (looked for: id, sofifa_id)`; the chosen header name
//! appearing twice is [`FifaError::DuplicateColumn`] (other accepted names, if also present,
//! are ignored like any extra column). Without a club column [`Player::club`] is empty.
//!
//! # Conventions
//!
//! * **Columns are looked up by name**, never by position: extra columns and any column order
//!   are accepted. A UTF-8 byte-order mark before the first header is stripped, and every header
//!   and field has surrounding whitespace trimmed.
//! * **Line numbers** in errors are 1-based physical line numbers in the file: the header is
//!   line 1 and the first player is line 2. (A record spanning several lines because of a quoted
//!   newline is reported at the line it starts on; the real file has none.)
//! * **Filter** (as in the paper): a player is kept iff `overall` is in `60..=70` (inclusive)
//!   and the position column (`team_position`) is not `SUB`, `RES` or empty. The real file keeps exactly 4,104 of its
//!   18,278 players. Players keep the file's row order.
//! * **Validation**: `id` (a `u64`), `overall` (a `u32`) and `team_position` are checked on
//!   every row, because the filter needs them; `name`, `club`, `nationality` and the 37 traits
//!   are only read for kept players. Errors about a value name the column as it is spelt in the
//!   file (e.g. `sofifa_id`). A trait must parse as a finite `f64` or be empty: a trait
//!   column empty for *every* kept player is left out of the data set (one warning names
//!   it; [`Dataset::traits`] lists the traits used and [`Dataset::left_out`] the others),
//!   as the FIFA 21 release of `players_20.csv` has `defending_marking` empty in every row;
//!   a column empty for only some kept players is an error at the first such line. A
//!   kept player whose
//!   `team_position` is not one of the 27 codes listed under [`Position`] is an error.
//! * **Traits**: the 37 columns of [`TRAIT_NAMES`], in that order, less any left out
//!   (index `j` of [`Player::traits`] is [`Dataset::traits`]`[j]`, which is
//!   `TRAIT_NAMES[j]` when none is). They are min-max normalised over the *kept*
//!   players to `[0, 1]`: `(x - min) / (max - min)`. A trait that is constant over all kept
//!   players (`max == min`) maps to `0.0` for everyone.
//! * **Positions / tasks**: four tasks with indices `0..4`, see [`Position`]; a line-up has
//!   [`LINEUP`] (`[1, 4, 4, 2]`) players per task (1-4-4-2).

use std::collections::BTreeMap;
use std::path::Path;

use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

mod error;
mod parse;
mod position;

pub use error::FifaError;
pub use parse::{
    trait_columns, CLUB_COLUMNS, ID_COLUMNS, NAME_COLUMNS, NATIONALITY_COLUMNS, OVERALL_COLUMNS,
    POSITION_COLUMNS, TRAIT_ALIASES,
};
pub use position::Position;

/// Number of traits per player (length of [`TRAIT_NAMES`]).
pub const NUM_TRAITS: usize = 37;

/// Number of tasks (positions): goalkeeper, defence, midfield, attack.
pub const NUM_POSITIONS: usize = 4;

/// The 37 trait columns, in the order used for [`Player::traits`] (and by the paper).
///
/// All are integer-valued columns of `players_20.csv`. Note that the goalkeeping traits are the
/// `goalkeeping_*` columns (filled for every player), not the `gk_*` summary columns (empty for
/// outfield players).
pub const TRAIT_NAMES: [&str; NUM_TRAITS] = [
    "age",
    "height_cm",
    "weight_kg",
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
];

/// Players per task in one line-up (1-4-4-2), indexed by [`Position::index`]:
/// 1 goalkeeper, 4 defence, 4 midfield, 2 attack.
pub const LINEUP: [usize; NUM_POSITIONS] = [1, 4, 4, 2];

/// Number of players in one line-up (the sum of [`LINEUP`]).
pub const LINEUP_SIZE: usize = 11;

/// Task of each slot of a line-up returned by [`Dataset::sample_lineup`]:
/// slot 0 goalkeeper, slots 1..5 defence, 5..9 midfield, 9..11 attack.
pub const LINEUP_POSITIONS: [Position; LINEUP_SIZE] = [
    Position::Goalkeeper,
    Position::Defence,
    Position::Defence,
    Position::Defence,
    Position::Defence,
    Position::Midfield,
    Position::Midfield,
    Position::Midfield,
    Position::Midfield,
    Position::Attack,
    Position::Attack,
];

/// Index of a trait in [`TRAIT_NAMES`] (and [`Player::traits`]), by exact column name.
pub fn trait_index(name: &str) -> Option<usize> {
    TRAIT_NAMES.iter().position(|&t| t == name)
}

/// One kept player.
#[derive(Debug, Clone, PartialEq)]
pub struct Player {
    /// sofifa player id (`id` or `sofifa_id` column).
    pub id: u64,
    /// Short name (`name`, else `short_name`, else `long_name` column); not unique in the data.
    pub name: String,
    /// Club (`club` or `club_name` column); empty for free agents and when the file has no
    /// club column. Not used by the experiment.
    pub club: String,
    /// `nationality` (or `nationality_name`) column; used to group cross-validation folds.
    pub nationality: String,
    /// Task derived from `team_position` (or `club_position`).
    pub position: Position,
    /// The traits of [`Dataset::traits`], in that order, min-max normalised over the kept
    /// players to `[0, 1]` (a trait constant over all kept players is `0.0`).
    pub traits: Vec<f64>,
}

/// The kept players of `players_20.csv` (see the module docs for the filter), in file order.
/// Player indices used by [`Dataset::nationality_folds`] and [`Dataset::sample_lineup`] index
/// into [`Dataset::players`].
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Kept players, in file order, with normalised traits.
    pub players: Vec<Player>,
    /// The traits used, in [`TRAIT_NAMES`] order: all 37 unless a column was empty for
    /// every kept player.
    pub traits: Vec<&'static str>,
    /// The trait columns left out because they were empty for every kept player.
    pub left_out: Vec<&'static str>,
}

impl Dataset {
    /// Loads and preprocesses `players_20.csv` from `path` (see the module docs).
    pub fn load(path: &Path) -> Result<Dataset, FifaError> {
        let file = std::fs::File::open(path).map_err(|source| FifaError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_reader(std::io::BufReader::new(file)).map_err(|e| e.in_file(path))
    }

    /// A data set of `players` with every trait of [`TRAIT_NAMES`] (each player's
    /// `traits` holds all 37).
    pub fn with_all_traits(players: Vec<Player>) -> Dataset {
        Dataset {
            players,
            traits: TRAIT_NAMES.to_vec(),
            left_out: Vec::new(),
        }
    }

    /// The traits of `players` (indices into [`Dataset::players`]), one row each
    /// (players × [`Dataset::num_traits`]).
    pub fn trait_matrix(&self, players: &[usize]) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(players.len(), self.num_traits(), |i, u| {
            self.players[players[i]].traits[u]
        })
    }

    /// Number of traits used (the length of every player's `traits`).
    pub fn num_traits(&self) -> usize {
        self.traits.len()
    }

    /// Number of kept players.
    pub fn len(&self) -> usize {
        self.players.len()
    }

    /// True if no player was kept.
    pub fn is_empty(&self) -> bool {
        self.players.is_empty()
    }

    /// Number of players per task, indexed by [`Position::index`].
    pub fn position_counts(&self) -> [usize; NUM_POSITIONS] {
        let mut counts = [0; NUM_POSITIONS];
        for p in &self.players {
            counts[p.position.index()] += 1;
        }
        counts
    }

    /// Splits the player indices `0..len()` into `k` cross-validation folds grouped by
    /// nationality: all players of one nationality land in the same fold.
    ///
    /// Nationalities (sorted by name, then shuffled with `StdRng::seed_from_u64(seed)`) are
    /// assigned one at a time to the fold with the fewest players so far (lowest fold index on
    /// ties), which keeps fold sizes balanced. The result is deterministic for a given data set,
    /// `k` and `seed` (with this `rand` version). Each fold's indices are sorted ascending; the
    /// folds together are a partition of `0..len()`. Folds may be empty when there are fewer
    /// nationalities than `k`; `k == 0` returns no folds.
    pub fn nationality_folds(&self, k: usize, seed: u64) -> Vec<Vec<usize>> {
        if k == 0 {
            return Vec::new();
        }
        let mut groups: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
        for (i, p) in self.players.iter().enumerate() {
            groups.entry(p.nationality.as_str()).or_default().push(i);
        }
        let mut groups: Vec<Vec<usize>> = groups.into_values().collect();
        let mut rng = StdRng::seed_from_u64(seed);
        groups.shuffle(&mut rng);
        let mut folds: Vec<Vec<usize>> = vec![Vec::new(); k];
        for group in groups {
            let smallest = (0..k).min_by_key(|&f| (folds[f].len(), f)).unwrap_or(0);
            folds[smallest].extend(group);
        }
        for fold in &mut folds {
            fold.sort_unstable();
        }
        folds
    }

    /// Splits `pool` (player indices) by task, indexed by [`Position::index`]. Duplicate
    /// indices are removed and each list is sorted ascending.
    ///
    /// # Panics
    /// If an index is `>= len()`.
    pub fn partition_by_position(&self, pool: &[usize]) -> [Vec<usize>; NUM_POSITIONS] {
        let mut sorted = pool.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        let mut by_position: [Vec<usize>; NUM_POSITIONS] = Default::default();
        for i in sorted {
            by_position[self.players[i].position.index()].push(i);
        }
        by_position
    }

    /// Draws a random 1-4-4-2 line-up from `pool` (player indices into
    /// [`Dataset::players`]), without replacement; duplicate indices in `pool` count once.
    ///
    /// The returned array is ordered by task as in [`LINEUP_POSITIONS`]: slot 0 the goalkeeper,
    /// slots 1..5 the defence, 5..9 the midfield and 9..11 the attack; within each task the
    /// indices are sorted ascending. Each set of players is drawn uniformly. Returns `None` if
    /// the pool has fewer than 1 goalkeeper, 4 defence, 4 midfield or 2 attack players.
    ///
    /// For many draws from one pool, call [`Dataset::partition_by_position`] once and then
    /// [`sample_lineup_from_partition`].
    ///
    /// # Panics
    /// If an index in `pool` is `>= len()`.
    pub fn sample_lineup<R: Rng + ?Sized>(
        &self,
        pool: &[usize],
        rng: &mut R,
    ) -> Option<[usize; LINEUP_SIZE]> {
        sample_lineup_from_partition(&self.partition_by_position(pool), rng)
    }
}

/// Draws a 1-4-4-2 line-up from candidates already split by task (`by_position[t]` holds the
/// candidates for the task with index `t`, as returned by [`Dataset::partition_by_position`]).
/// Same output conventions as [`Dataset::sample_lineup`]; `by_position[t]` should not contain
/// duplicates. Returns `None` if some task has too few candidates.
pub fn sample_lineup_from_partition<R: Rng + ?Sized>(
    by_position: &[Vec<usize>; NUM_POSITIONS],
    rng: &mut R,
) -> Option<[usize; LINEUP_SIZE]> {
    if by_position
        .iter()
        .zip(LINEUP)
        .any(|(cands, need)| cands.len() < need)
    {
        return None;
    }
    let mut lineup = [0usize; LINEUP_SIZE];
    let mut start = 0;
    for (cands, need) in by_position.iter().zip(LINEUP) {
        let slots = &mut lineup[start..start + need];
        for (slot, j) in slots
            .iter_mut()
            .zip(rand::seq::index::sample(rng, cands.len(), need))
        {
            *slot = cands[j];
        }
        slots.sort_unstable();
        start += need;
    }
    Some(lineup)
}

#[cfg(test)]
mod tests;
