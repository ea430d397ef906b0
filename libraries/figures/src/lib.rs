//! The swarm's figures, drawn with plotters to SVG and PNG with an embedded font (no
//! system font library needed): those of a run directory ([`run`], `plant-sim plot`) and
//! those of the study of docs/beyond-the-paper.md ([`study`]), all with the one chart
//! helper of [`chart`]. The crate knows the run directory's CSV files but not plant-sim:
//! what only the plant knows (the summary's facts, the ideal run) it is given as plain
//! data, so the plant's crates depend on the figures and not the other way round.

#![warn(missing_docs)]

pub mod chart;
pub mod run;
pub mod study;

pub use chart::{Axis, Chart, Figure, Series};
pub use run::{plot_run, Epoch, RunFacts};

use thiserror::Error;

/// Why a figure could not be drawn.
#[derive(Debug, Error)]
pub enum PlotError {
    /// A file of the run directory is missing or unreadable.
    #[error("{path}: {msg}")]
    Input {
        /// the file
        path: String,
        /// what is wrong
        msg: String,
    },
    /// plotters failed to draw or write a figure.
    #[error("drawing {figure}: {msg}")]
    Draw {
        /// the figure
        figure: String,
        /// plotters' error
        msg: String,
    },
}

impl PlotError {
    /// A file of the run directory that could not be read, and why.
    pub fn input(path: &std::path::Path, msg: impl ToString) -> Self {
        PlotError::Input {
            path: path.display().to_string(),
            msg: msg.to_string(),
        }
    }
}
