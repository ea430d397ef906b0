//! The plant: every agent's integrator under its own saturation bound (eq. 1, 2, 24), and
//! under `model = "quadrotor"` every agent's vehicle ([`Fleet`]).

use nalgebra::SVector;

use crate::fleet::{Fleet, FleetError};
use topology::math::dynamics::{sat, zoh_step};
use topology::Swarm;

/// What every agent senses of the vehicles near it (`[safety] sensing_radius`), from the
/// states the agents are handed (`x_i`, index = agent id): positions and velocities in
/// the world frame, no noise (motion capture). Kept by the plant, the one process that
/// knows every vehicle; each agent gets its own list and nothing else.
#[derive(Debug, Clone)]
pub struct Sensors {
    proximity: wire::sense::Proximity,
    p: Vec<[f64; 3]>,
    v: Vec<[f64; 3]>,
    /// index = agent id: the lists of the last [`Sensors::sense`]
    pub sensed: Vec<wire::Sensed>,
}

impl Sensors {
    /// The sensors of `swarm`, when its `[safety]` gives a sensing radius.
    pub fn of(swarm: &Swarm) -> Option<Self> {
        let r = swarm.safety?.sensing_radius?;
        Some(Self {
            proximity: wire::sense::Proximity::new(r),
            p: Vec::new(),
            v: Vec::new(),
            sensed: Vec::new(),
        })
    }

    /// Every agent's list at the states `x`.
    pub fn sense<const D: usize, const N: usize>(
        &mut self,
        x: &[SVector<f64, N>],
    ) -> &[wire::Sensed] {
        let pv = |xi: &SVector<f64, N>, from: usize| -> [f64; 3] {
            std::array::from_fn(|r| {
                if r < D && from + r < N {
                    xi[from + r]
                } else {
                    0.0
                }
            })
        };
        self.p.clear();
        self.p.extend(x.iter().map(|xi| pv(xi, 0)));
        self.v.clear();
        // a single integrator has no velocity state: its relative velocity is 0
        self.v.extend(
            x.iter()
                .map(|xi| if N == 2 * D { pv(xi, D) } else { [0.0; 3] }),
        );
        self.sensed.clear();
        for i in 0..x.len() {
            let s = self.proximity.sense(i, &self.p, &self.v);
            self.sensed.push(s);
        }
        &self.sensed
    }
}

/// All agents' states (index 0 = leader) and their input bounds.
#[derive(Debug, Clone)]
pub struct Plant<const D: usize, const N: usize> {
    /// `x_i(k)`, index = agent id
    pub x: Vec<SVector<f64, N>>,
    /// saturation bound of each agent: gamma for the leader, Delta for followers
    pub bounds: Vec<f64>,
    /// the quadrotors, under `model = "quadrotor"`
    pub fleet: Option<Fleet>,
}

impl<const D: usize, const N: usize> Plant<D, N> {
    /// The plant at the swarm's initial states (of the agents and of their vehicles).
    pub fn from_swarm(swarm: &Swarm) -> Result<Self, FleetError> {
        let x = (0..=swarm.n())
            .map(|i| SVector::from_vec(swarm.initial_state(i)))
            .collect();
        let mut bounds = vec![swarm.delta; swarm.n() + 1];
        bounds[0] = swarm.leader.gamma;
        Ok(Self {
            x,
            bounds,
            fleet: Fleet::from_swarm(swarm)?,
        })
    }

    /// After saturating tick `k`'s inputs, before recording it: every vehicle's setpoint
    /// and rotor command from its agent's `x_i(k)` and `sat(u_i(k))`.
    pub fn command(&mut self, applied: &[SVector<f64, D>]) {
        if let Some(f) = &mut self.fleet {
            f.command(&self.x, applied);
        }
    }

    /// `sat(u_i)` with agent i's own bound.
    pub fn saturate(&self, i: usize, u: &SVector<f64, D>) -> SVector<f64, D> {
        sat(u, self.bounds[i])
    }

    /// Step 3 of a tick: applies the saturated inputs and integrates to `x(k + 1)`, and
    /// the vehicles with the rotor commands of [`command`](Self::command) held; under
    /// `feedback = "measured"` `x(k + 1)` is then the vehicles' (`t` is tick k's time, for
    /// the message of a vehicle that diverges).
    pub fn step(&mut self, applied: &[SVector<f64, D>], dt: f64, t: f64) -> Result<(), FleetError> {
        for (x, u) in self.x.iter_mut().zip(applied) {
            *x = zoh_step(x, u, dt);
        }
        if let Some(f) = &mut self.fleet {
            f.step(dt, t)?;
            f.measure(&mut self.x);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn each_agent_is_saturated_with_its_own_bound_and_stepped_exactly() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../graphs/paper-static.toml"
        ))
        .unwrap();
        let swarm = Swarm::parse(&text, std::path::Path::new("paper-static.toml")).unwrap();
        let mut plant = Plant::<2, 4>::from_swarm(&swarm).unwrap();
        let u = Vector2::new(5.0, -0.5);
        // gamma = 1 for the leader, Delta = 3 for the followers
        assert_eq!(plant.saturate(0, &u), Vector2::new(1.0, -0.5));
        assert_eq!(plant.saturate(2, &u), Vector2::new(3.0, -0.5));
        let x2 = plant.x[2];
        let applied = vec![Vector2::zeros(); 5];
        plant.step(&applied, 0.5, 0.0).unwrap();
        assert_eq!(plant.x[2], zoh_step(&x2, &Vector2::zeros(), 0.5));
    }
}
