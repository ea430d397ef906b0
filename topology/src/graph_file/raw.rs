//! The graph file as serde reads it, before any check. Every table denies unknown fields
//! (a typo is an error, not a silent default), and spans are kept wherever a later check
//! must point at the line to change.

use serde::Deserialize;
use toml::Spanned;

use super::{DeadFollower, Feedback, Model, Protocol, SilentNeighbour};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFile {
    pub(super) name: Spanned<String>,
    pub(super) protocol: Spanned<Protocol>,
    pub(super) model: Option<Spanned<Model>>,
    pub(super) dim: Spanned<i64>,
    pub(super) epsilon: Spanned<f64>,
    pub(super) dt: Spanned<f64>,
    pub(super) duration: Spanned<f64>,
    pub(super) record_every: Option<Spanned<i64>>,
    pub(super) allow_violations: Option<bool>,
    pub(super) mode: Option<Spanned<String>>,
    pub(super) record: Option<Vec<Spanned<String>>>,
    pub(super) observer: Option<Spanned<RawObserver>>,
    pub(super) faults: Option<RawFaults>,
    pub(super) realtime: Option<RawRealtime>,
    pub(super) laws: Option<RawLaws>,
    pub(super) live: Option<RawLive>,
    pub(super) disturbance: Option<RawDisturbance>,
    pub(super) safety: Option<Spanned<RawSafety>>,
    #[serde(default)]
    pub(super) formation: Vec<Spanned<RawFormation>>,
    #[serde(rename = "static")]
    pub(super) static_section: Option<Spanned<RawStatic>>,
    pub(super) leader: Spanned<RawLeader>,
    pub(super) followers: Spanned<RawFollowers>,
    #[serde(default)]
    pub(super) follower: Vec<RawFollower>,
    pub(super) graph: Spanned<RawGraph>,
    #[serde(default)]
    pub(super) host: Vec<Spanned<RawHost>>,
    pub(super) plant: Option<Spanned<RawPlant>>,
    pub(super) tls: Option<Spanned<RawTls>>,
    pub(super) vehicle: Option<Spanned<RawVehicle>>,
    pub(super) mavlink: Option<Spanned<RawMavlink>>,
    pub(super) crazyflie: Option<Spanned<RawCrazyflie>>,
}

/// `vehicle = { mavlink = "...", autopilot = "...", origin = [...] }` or
/// `vehicle = { crazyflie = "...", origin = [...] }` of an agent: the real (or simulated)
/// vehicle that flies it. Which family it is follows from the keys given, checked with
/// the rest (`check::vehicles`), so that a mixed-up entry is told what to write.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAgentVehicle {
    pub(super) mavlink: Option<Spanned<String>>,
    pub(super) autopilot: Option<Spanned<String>>,
    pub(super) crazyflie: Option<Spanned<String>>,
    pub(super) origin: Option<Spanned<Vec<f64>>>,
}

/// `[mavlink]`: the ground side of a swarm of MAVLink vehicles.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMavlink {
    pub(super) system_id: Option<Spanned<i64>>,
    pub(super) setpoint_rate: Option<Spanned<f64>>,
    pub(super) fence: Option<Spanned<RawFence>>,
}

/// `[crazyflie]`: the ground side of a swarm of Crazyflies.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCrazyflie {
    pub(super) setpoint_rate: Option<Spanned<f64>>,
    pub(super) fence: Option<Spanned<RawFence>>,
    pub(super) low_battery: Option<Spanned<f64>>,
}

/// `fence = { min = [...], max = [...] }`: the box no setpoint leaves.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFence {
    pub(super) min: Spanned<Vec<f64>>,
    pub(super) max: Spanned<Vec<f64>>,
}

/// `[vehicle]`: the quadrotors of `model = "quadrotor"`. Every parameter of the built-in
/// set may be overridden under its reference implementation's name (rotorpy's), and a key
/// that names none is refused like any other typo.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawVehicle {
    pub(super) params: Option<Spanned<String>>,
    pub(super) feedback: Option<Spanned<Feedback>>,
    pub(super) altitude: Option<Spanned<f64>>,
    pub(super) substeps: Option<Spanned<i64>>,
    pub(super) takeoff_speed: Option<Spanned<f64>>,
    pub(super) mass: Option<Spanned<f64>>,
    #[serde(rename = "Ixx")]
    pub(super) ixx: Option<Spanned<f64>>,
    #[serde(rename = "Iyy")]
    pub(super) iyy: Option<Spanned<f64>>,
    #[serde(rename = "Izz")]
    pub(super) izz: Option<Spanned<f64>>,
    #[serde(rename = "Ixy")]
    pub(super) ixy: Option<Spanned<f64>>,
    #[serde(rename = "Iyz")]
    pub(super) iyz: Option<Spanned<f64>>,
    #[serde(rename = "Ixz")]
    pub(super) ixz: Option<Spanned<f64>>,
    pub(super) arm_length: Option<Spanned<f64>>,
    #[serde(rename = "c_Dx")]
    pub(super) c_dx: Option<Spanned<f64>>,
    #[serde(rename = "c_Dy")]
    pub(super) c_dy: Option<Spanned<f64>>,
    #[serde(rename = "c_Dz")]
    pub(super) c_dz: Option<Spanned<f64>>,
    pub(super) k_eta: Option<Spanned<f64>>,
    pub(super) k_m: Option<Spanned<f64>>,
    pub(super) k_d: Option<Spanned<f64>>,
    pub(super) k_z: Option<Spanned<f64>>,
    pub(super) k_h: Option<Spanned<f64>>,
    pub(super) k_flap: Option<Spanned<f64>>,
    pub(super) tau_m: Option<Spanned<f64>>,
    pub(super) rotor_speed_min: Option<Spanned<f64>>,
    pub(super) rotor_speed_max: Option<Spanned<f64>>,
    pub(super) kp_att: Option<Spanned<f64>>,
    pub(super) kd_att: Option<Spanned<f64>>,
    pub(super) kp_pos: Option<Spanned<Vec<f64>>>,
    pub(super) kd_pos: Option<Spanned<Vec<f64>>>,
}

/// `[[host]]`: a machine of a swarm that spans hosts.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawHost {
    pub(super) name: Spanned<String>,
    pub(super) endpoints: Spanned<Vec<Spanned<String>>>,
}

/// `[plant]`: where the plant simulator runs.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlant {
    pub(super) host: Option<Spanned<String>>,
}

/// `[tls]`: the certificates of the bridges (scripts/certs.sh).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTls {
    pub(super) dir: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObserver {
    pub(super) mu1: Option<Spanned<f64>>,
    pub(super) rho: Option<Spanned<String>>,
    pub(super) seed: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFaults {
    pub(super) dead_follower: Option<DeadFollower>,
    pub(super) neighbour_timeout: Option<Spanned<f64>>,
    pub(super) silent_neighbour: Option<SilentNeighbour>,
    pub(super) command_timeout: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRealtime {
    pub(super) parent_wait: Option<Spanned<RawAuto>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLive {
    pub(super) transition: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLaws {
    pub(super) boundary_layer: Option<Spanned<f64>>,
    pub(super) control_period: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDisturbance {
    pub(super) link_delay: Option<Spanned<i64>>,
    pub(super) position_noise: Option<Spanned<f64>>,
    pub(super) seed: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSafety {
    pub(super) radius: Spanned<f64>,
    pub(super) sensing_radius: Option<Spanned<f64>>,
    pub(super) filter: Option<Spanned<super::SafetyFilter>>,
    pub(super) barrier_gain: Option<Spanned<f64>>,
}

/// One `[[formation]]` change: from `at`, over `duration`, the named followers' offsets
/// blend to these (keys are follower ids).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFormation {
    pub(super) at: Spanned<f64>,
    pub(super) duration: Spanned<f64>,
    pub(super) offsets: Spanned<std::collections::BTreeMap<String, Spanned<Vec<f64>>>>,
}

/// `"auto"` or a number.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawAuto {
    Text(String),
    Number(f64),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStatic {
    pub(super) mu2: Option<Spanned<RawMu2>>,
}

#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawMu2 {
    Text(String),
    Number(f64),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLeader {
    pub(super) input_bound: Spanned<f64>,
    pub(super) p: Spanned<Vec<f64>>,
    pub(super) v: Option<Spanned<Vec<f64>>>,
    pub(super) input: Option<Spanned<RawInput>>,
    pub(super) host: Option<Spanned<String>>,
    pub(super) vehicle: Option<Spanned<RawAgentVehicle>>,
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub(super) enum RawInput {
    Zero {},
    Sine {
        amplitude: Vec<f64>,
        omega: Vec<f64>,
        phase: Option<Vec<f64>>,
    },
    Zigzag {
        points: Vec<Vec<f64>>,
        speed: f64,
        accel: Option<f64>,
    },
    Waypoints {
        points: Vec<Vec<f64>>,
        speed: f64,
    },
    Csv {
        path: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFollowers {
    pub(super) input_bound: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFollower {
    pub(super) id: Spanned<i64>,
    pub(super) p: Spanned<Vec<f64>>,
    pub(super) v: Option<Spanned<Vec<f64>>>,
    pub(super) offset: Option<Spanned<Vec<f64>>>,
    pub(super) gamma0: Option<Spanned<f64>>,
    pub(super) alpha0: Option<Spanned<f64>>,
    pub(super) host: Option<Spanned<String>>,
    pub(super) vehicle: Option<Spanned<RawAgentVehicle>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawGraph {
    pub(super) edges: Vec<Spanned<String>>,
}
