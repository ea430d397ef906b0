//! A quadrotor as the paper's flights flew it: a rigid body with four rotors (thrust, rotor
//! drag, motor lag, the ground) under its onboard geometric SE3 controller, which tracks the
//! position, velocity and acceleration that the consensus law generates.
//!
//! Pure code, no process, no I/O: the plant integrates it, the tests check it against the
//! reference implementation it follows term by term, rotorpy 3.0.0 (`Multirotor` with
//! `aero = True`, `SE3Control`; `libraries/vehicle/tests/rotorpy.rs`). Names are rotorpy's
//! (`k_eta`, `k_m`, `tau_m`, ...); frames are world x-y-z with z up and body x forward, z up.
//!
//! ```
//! use nalgebra::{Vector3, Vector4};
//! use vehicle::{Params, Quadrotor, Se3Control, Setpoint, State};
//!
//! let params = Params::crazyflie();
//! let model = Quadrotor::new(params.clone()).unwrap();
//! let control = Se3Control::new(&params).unwrap();
//! // hover at 1 m, asked to hold a point 10 cm to the side
//! let mut s = State::level(Vector3::new(0.0, 0.0, 1.0), params.hover_rotor_speed());
//! let sp = Setpoint::full(Vector3::new(0.1, 0.0, 1.0), Vector3::zeros(), Vector3::zeros());
//! for _ in 0..5000 {
//!     let cmd = control.update(&s, &sp);
//!     s = model.step(&s, &cmd.eta_c, 0.001, 1);
//! }
//! assert!((s.p - Vector3::new(0.1, 0.0, 1.0)).norm() < 1e-3);
//! ```
#![warn(missing_docs)]

pub mod frame;
pub mod params;
pub mod quadrotor;
pub mod se3;

pub use params::{Params, G};
pub use quadrotor::{Quadrotor, State, Wrench};
pub use se3::{Command, Se3Control, Setpoint};

use thiserror::Error;

/// A parameter set that no model can fly.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum VehicleError {
    /// a parameter out of its range
    #[error("vehicle parameter {name}: {why}")]
    Param {
        /// the parameter's name, as a graph file's `[vehicle]` table writes it
        name: &'static str,
        /// what it must be
        why: &'static str,
    },
}
