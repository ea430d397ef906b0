//! The plant simulator: the exact zero-order-hold integration of every agent under its
//! own saturation ([`plant`]), the run directory every mode writes ([`record`]), the
//! single-process reference run ([`reference`]), the plant of a swarm of processes on any
//! link ([`run`]), live edits of the graph file ([`live`]), the figures ([`plot`]) and the
//! study beyond the paper's ideal law ([`study`]).

pub mod live;
pub mod plant;
pub mod plot;
pub mod record;
pub mod reference;
pub mod run;
pub mod study;
pub mod summarize;
pub mod telemetry;

pub use record::{describe, Summary};
pub use reference::{run_in_process, RunError};
