//! The plant simulator: the exact zero-order-hold integration of every agent under its
//! own saturation ([`plant`]), the run directory every mode writes ([`record`]) and the
//! schema of its `summary.json` ([`summary`]), the quadrotors of `model = "quadrotor"` ([`fleet`]), the single-process reference run
//! ([`reference`]), the plant of a swarm of processes on any link ([`run`]) and the shell
//! of every plant process ([`shell`]), live edits of the graph file ([`live`]), the
//! telemetry stream ([`telemetry`]), the figures (the `figures` crate draws them,
//! [`plot`] hands it the summary and the ideal run),
//! the summary of a crashed run ([`summarize`]), the percentiles of what the plant
//! times ([`samples`]) and the study beyond the paper's ideal law ([`study`]).

#![warn(missing_docs)]

pub mod filter_book;
pub mod fleet;
pub mod live;
pub mod plant;
pub mod plot;
pub mod record;
pub mod reference;
pub mod run;
pub mod samples;
pub mod separation;
pub mod shell;
pub mod study;
pub mod summarize;
pub mod summary;
pub mod takeover;
pub mod telemetry;
pub mod vehicles;

pub use reference::{run_in_process, RunError};
pub use summary::{describe, Summary};
