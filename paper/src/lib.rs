//! # muster-paper
//!
//! The reproduction of Mallampati & Ravichandar's studies with [`muster`]:
//!
//! * [`sim`] — the simulated expert (the paper's and the authors' constructions);
//! * [`experiment`] — the numerical study and the FIFA 20 study, writing reports;
//! * [`stats`] — Kruskal-Wallis and Mann-Whitney U, matching SciPy;
//! * [`fifa`] — the FIFA 20 player data set loader;
//! * [`plot`] — SVG figures.

#![warn(missing_docs)]

pub mod experiment;
pub mod fifa;
pub mod plot;
pub mod sim;
pub mod stats;
