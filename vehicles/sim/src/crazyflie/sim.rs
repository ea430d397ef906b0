//! One simulated Crazyflie: the quadrotor of `model = "quadrotor"` (its `[vehicle]` table)
//! under its onboard SE3 controller, flying what its [`Firmware`] says, as
//! `crate::mavlink::sim` does for a MAVLink vehicle. Pure: the shell feeds it packets and
//! sends what it answers.

use crtp::Packet;
use nalgebra::{Vector3, Vector4};
use topology::VehicleSpec;
use vehicle::{Quadrotor, Se3Control, State, VehicleError};

use super::firmware::{Control, Firmware, Options};

/// The physics step (s): 1 kHz, as the MAVLink vehicles' (`crate::mavlink::PHYSICS_DT`),
/// the rate of a Crazyflie's own stabilizer loop.
pub const PHYSICS_DT: f64 = crate::mavlink::PHYSICS_DT;

/// What every simulated Crazyflie of a swarm shares: the model, its controller, the step.
#[derive(Debug, Clone)]
pub struct Physics {
    model: Quadrotor,
    control: Se3Control,
    substeps: u32,
    weight: f64,
}

impl Physics {
    /// The physics of `spec` (the graph file's `[vehicle]` table).
    pub fn new(spec: &VehicleSpec) -> Result<Self, VehicleError> {
        Ok(Self {
            model: Quadrotor::new(spec.params.clone())?,
            control: Se3Control::new(&spec.params)?,
            substeps: spec.substeps.max(1),
            weight: spec.params.mass * vehicle::G,
        })
    }

    /// The rotors' thrust at `s` as a multiple of the weight (what the battery feeds).
    fn thrust_ratio(&self, s: &State) -> f64 {
        let k = self.model.params().k_eta;
        s.eta.iter().map(|e| k * e * e).sum::<f64>() / self.weight
    }
}

/// One simulated Crazyflie: its true state and its firmware.
#[derive(Debug, Clone)]
pub struct SimCrazyflie {
    /// the agent it stands for (0 = the leader)
    pub agent: usize,
    /// the true state, world frame
    pub state: State,
    /// its firmware
    pub firmware: Firmware,
    /// what the motors did in the last step
    pub control: Control,
}

impl SimCrazyflie {
    /// Agent `agent`'s Crazyflie, standing on the ground at world `(x, y, 0)`, level, yaw
    /// 0 (body x along world x, as a Crazyflie is placed for its positioning system),
    /// motors off, its estimate's origin at `origin`.
    pub fn new(agent: usize, xy: [f64; 2], origin: Vector3<f64>, opts: Options) -> Self {
        let state = State::level(Vector3::new(xy[0], xy[1], 0.0), 0.0);
        Self {
            agent,
            firmware: Firmware::new(opts, origin, &state),
            state,
            control: Control::Off,
        }
    }

    /// A packet from the ground at time `t`; the answers go to `out`.
    pub fn receive(&mut self, t: f64, p: &Packet, out: &mut Vec<Packet>) {
        self.firmware.receive(t, p, out);
    }

    /// One physics step from `t` to `t + PHYSICS_DT`: the firmware's update (its log
    /// data into `out`), the controller, the model. A state that stops being finite is
    /// put back on the ground below where it was, motors off, and `false` returned.
    pub fn step(&mut self, t: f64, physics: &Physics, out: &mut Vec<Packet>) -> bool {
        let thrust = physics.thrust_ratio(&self.state);
        self.control = self.firmware.update(t, &self.state, thrust, out);
        let eta_c = match &self.control {
            Control::Off => Vector4::zeros(),
            Control::Fly(sp) => physics.control.update(&self.state, sp).eta_c,
        };
        let next = physics
            .model
            .step(&self.state, &eta_c, PHYSICS_DT, physics.substeps);
        if next.is_finite() {
            self.state = next;
            true
        } else {
            self.state = State::level(Vector3::new(self.state.p.x, self.state.p.y, 0.0), 0.0);
            false
        }
    }
}
