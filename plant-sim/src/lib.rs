//! The plant simulator: the exact zero-order-hold integration of every agent under its
//! own saturation ([`plant`]), the run directory every mode writes ([`record`]), and the
//! single-process reference run ([`reference`]), and what the plant does when agents die
//! ([`faults`]).

pub mod faults;
pub mod live;
pub mod lockstep;
pub mod plant;
pub mod plot;
pub mod realtime;
pub mod record;
pub mod reference;

pub use record::{describe, Summary};
pub use reference::{run_in_process, RunError};
