//! Which team to demonstrate next, asked of the learner (`muster/<fleet>/suggest`): a pool
//! of candidate teams in, the teams ranked by the disagreement of its bootstrap's models
//! out ([`crate::infer::suggest`]).
//!
//! Request (JSON): `{"teams": [{"q": S×U, "available": [S]}, ...], "models": K?,
//! "top": n?}`; reply: `{"suggestions": [{"team", "disagreement", "distinct"}, ...],
//! "version", "demonstrations"}`, most informative first. Errors are error replies
//! (`no_model` while the learner keeps no bootstrap or has too few demonstrations).

use crate::allocate::Team;
use crate::error::{Location, Result};
use crate::infer::suggest::Suggestion;
use crate::matrix;
use serde::{Deserialize, Serialize};

/// Most candidate teams one request may carry.
pub const MAX_SUGGEST_TEAMS: usize = 1000;

/// Default committee size.
pub const DEFAULT_MODELS: usize = 30;

/// One candidate team.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeamDoc {
    /// S species rows of U traits, finite and ≥ 0.
    pub q: Vec<Vec<f64>>,
    /// Agents available per species (S).
    pub available: Vec<u32>,
}

/// A request for the most informative teams of a pool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuggestRequest {
    /// Protocol version (optional in JSON; see [`crate::message::bus`]).
    #[serde(default)]
    pub protocol: Option<u16>,
    /// The candidate teams, at most [`MAX_SUGGEST_TEAMS`].
    pub teams: Vec<TeamDoc>,
    /// Models in the committee (default [`DEFAULT_MODELS`], at least 2).
    #[serde(default)]
    pub models: Option<usize>,
    /// Answer only the first this many teams (default all).
    #[serde(default)]
    pub top: Option<usize>,
}

/// The pool ranked, most informative first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuggestReply {
    /// The ranked teams (indices into the request's pool).
    pub suggestions: Vec<SuggestionDoc>,
    /// The learner's model version the committee comes from.
    pub version: u64,
    /// Its demonstrations N.
    pub demonstrations: u64,
}

/// One ranked team ([`Suggestion`]'s wire form).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuggestionDoc {
    /// Index in the request's pool.
    pub team: usize,
    /// `1 − c/K` ([`crate::infer::suggest`]).
    pub disagreement: f64,
    /// Distinct allocations of the committee.
    pub distinct: usize,
}

impl From<&Suggestion> for SuggestionDoc {
    fn from(s: &Suggestion) -> Self {
        SuggestionDoc {
            team: s.team,
            disagreement: s.disagreement,
            distinct: s.distinct,
        }
    }
}

impl SuggestRequest {
    /// The request's teams, checked (each as [`Team::new`]; the error names the team), and
    /// its count against [`MAX_SUGGEST_TEAMS`].
    pub fn checked_teams(&self) -> Result<Vec<Team>> {
        if self.teams.is_empty() || self.teams.len() > MAX_SUGGEST_TEAMS {
            return Err(crate::Error::Limit(format!(
                "a suggest request carries 1 to {MAX_SUGGEST_TEAMS} teams, this one {}",
                self.teams.len()
            )));
        }
        self.teams
            .iter()
            .enumerate()
            .map(|(i, t)| {
                matrix::from_rows("q", &t.q)
                    .and_then(|q| Team::new(q, t.available.clone()))
                    .map_err(|e| e.at(Location::Index(i)))
            })
            .collect()
    }
}
