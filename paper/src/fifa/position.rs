//! The four tasks of a line-up ([`Position`]) and the `team_position` codes of each.

use std::fmt;

use super::NUM_POSITIONS;

/// One of the four tasks a player can be allocated to, derived from `team_position`.
///
/// Index (see [`Position::index`]) and mapping of `team_position` codes:
///
/// | index | variant      | `team_position` codes                                  |
/// |-------|--------------|--------------------------------------------------------|
/// | 0     | `Goalkeeper` | GK                                                     |
/// | 1     | `Defence`    | CB, LCB, RCB, LB, RB, LWB, RWB                         |
/// | 2     | `Midfield`   | CDM, LDM, RDM, CM, LCM, RCM, CAM, LAM, RAM, LM, RM     |
/// | 3     | `Attack`     | LW, RW, LF, RF, CF, ST, LS, RS                         |
///
/// The derived `Ord` follows the index.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum Position {
    /// Goalkeeper (index 0).
    Goalkeeper,
    /// Defence (index 1).
    Defence,
    /// Midfield (index 2).
    Midfield,
    /// Attack (index 3).
    Attack,
}

impl Position {
    /// All positions in index order.
    pub const ALL: [Position; NUM_POSITIONS] = [
        Position::Goalkeeper,
        Position::Defence,
        Position::Midfield,
        Position::Attack,
    ];

    /// Task index in `0..4` (Goalkeeper 0, Defence 1, Midfield 2, Attack 3).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Inverse of [`Position::index`]; `None` for `i >= 4`.
    pub fn from_index(i: usize) -> Option<Position> {
        Self::ALL.get(i).copied()
    }

    /// Maps a FIFA `team_position` code (exact, upper case, e.g. `"LCB"`) to its task;
    /// `None` for anything else, including `SUB`, `RES` and the empty string.
    pub fn from_team_position(code: &str) -> Option<Position> {
        match code {
            "GK" => Some(Position::Goalkeeper),
            "CB" | "LCB" | "RCB" | "LB" | "RB" | "LWB" | "RWB" => Some(Position::Defence),
            "CDM" | "LDM" | "RDM" | "CM" | "LCM" | "RCM" | "CAM" | "LAM" | "RAM" | "LM" | "RM" => {
                Some(Position::Midfield)
            }
            "LW" | "RW" | "LF" | "RF" | "CF" | "ST" | "LS" | "RS" => Some(Position::Attack),
            _ => None,
        }
    }

    /// Lower-case name: `"goalkeeper"`, `"defence"`, `"midfield"` or `"attack"`.
    pub fn name(self) -> &'static str {
        match self {
            Position::Goalkeeper => "goalkeeper",
            Position::Defence => "defence",
            Position::Midfield => "midfield",
            Position::Attack => "attack",
        }
    }
}

impl fmt::Display for Position {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
