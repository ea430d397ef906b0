//! The math every process shares, as plain functions over nalgebra types: graph algebra
//! ([`graph`]), the low-gain Riccati solver ([`riccati`]) and the agents' dynamics
//! ([`dynamics`]: saturation, the exact zero-order-hold step, the formation frame). The
//! controller (`agent`) and the plant (`plant-sim`) both take them from here, so that
//! neither borrows from the other and both compute the same numbers.

pub mod dynamics;
pub mod formation;
pub mod graph;
pub mod noise;
pub mod riccati;
