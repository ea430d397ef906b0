//! The vehicle link: what the swarm's plant stand-in says to PX4 and ArduPilot vehicles
//! over MAVLink 2, and how it flies them through their flight sequence.

#![warn(missing_docs)]
