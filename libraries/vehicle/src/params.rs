//! The physical parameters of a quadrotor, under the names of the reference implementation
//! (rotorpy 3.0.0, `rotorpy/vehicles/crazyflie_params.py`), so that a parameter set can be
//! compared with it line by line.

use nalgebra::{Matrix3, Matrix4, Vector3};

use crate::VehicleError;

/// Standard gravity, as the reference implementation takes it (m/s^2).
pub const G: f64 = 9.81;

/// One quadrotor's physical parameters and its onboard controller's gains.
///
/// Every field is public so that a graph file can override any of them (a Crazyflie with
/// motion-capture markers is heavier); [`Params::validate`] says what a model needs of them.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// mass (kg)
    pub mass: f64,
    /// moment of inertia about body x (kg m^2)
    pub ixx: f64,
    /// moment of inertia about body y (kg m^2)
    pub iyy: f64,
    /// moment of inertia about body z (kg m^2)
    pub izz: f64,
    /// product of inertia xy (kg m^2)
    pub ixy: f64,
    /// product of inertia yz (kg m^2)
    pub iyz: f64,
    /// product of inertia xz (kg m^2)
    pub ixz: f64,
    /// rotor hub positions in the body frame, relative to the centre of mass (m)
    pub rotor_pos: [Vector3<f64>; 4],
    /// spin direction of each rotor: the sign of its yaw reaction moment
    pub rotor_directions: [f64; 4],
    /// parasitic drag of the frame along body x, y, z (N / (m/s)^2)
    pub c_d: Vector3<f64>,
    /// thrust coefficient (N / (rad/s)^2)
    pub k_eta: f64,
    /// yaw moment coefficient (N m / (rad/s)^2)
    pub k_m: f64,
    /// rotor drag coefficient in the rotor plane (kg / rad)
    pub k_d: f64,
    /// induced inflow coefficient along the rotor axis (kg / rad)
    pub k_z: f64,
    /// translational lift coefficient (kg / m)
    pub k_h: f64,
    /// flapping moment coefficient (kg m / rad)
    pub k_flap: f64,
    /// motor time constant: the first-order lag of a rotor's speed behind its command (s)
    pub tau_m: f64,
    /// the lowest rotor speed (rad/s)
    pub rotor_speed_min: f64,
    /// the highest rotor speed (rad/s)
    pub rotor_speed_max: f64,
    /// the attitude controller's proportional gain (1/s^2)
    pub kp_att: f64,
    /// the attitude controller's derivative gain (1/s)
    pub kd_att: f64,
    /// the position controller's proportional gains per world axis (1/s^2)
    pub kp_pos: Vector3<f64>,
    /// the position controller's derivative gains per world axis (1/s)
    pub kd_pos: Vector3<f64>,
}

impl Params {
    /// The Crazyflie 2.x of the paper's flights: rotorpy's `crazyflie_params.py`, with
    /// the gains of its `SE3Control`.
    pub fn crazyflie() -> Self {
        let d = 0.043;
        // rotorpy's literal, not 1/sqrt(2): the rotor positions must be its to the last bit
        #[allow(clippy::approx_constant)]
        let s = 0.70710678118;
        Self {
            mass: 0.03,
            ixx: 1.43e-5,
            iyy: 1.43e-5,
            izz: 2.89e-5,
            ixy: 0.0,
            iyz: 0.0,
            ixz: 0.0,
            rotor_pos: [
                Vector3::new(d * s, d * s, 0.0),
                Vector3::new(d * s, -d * s, 0.0),
                Vector3::new(-d * s, -d * s, 0.0),
                Vector3::new(-d * s, d * s, 0.0),
            ],
            rotor_directions: [1.0, -1.0, 1.0, -1.0],
            c_d: Vector3::zeros(),
            k_eta: 2.3e-08,
            k_m: 7.8e-10,
            k_d: 10.2506e-07,
            k_z: 7.553e-07,
            k_h: 0.0,
            k_flap: 0.0,
            tau_m: 0.072,
            rotor_speed_min: 0.0,
            rotor_speed_max: 2500.0,
            kp_att: 310.0,
            kd_att: 57.0,
            kp_pos: Vector3::new(6.5, 6.5, 15.0),
            kd_pos: Vector3::new(4.0, 4.0, 9.0),
        }
    }

    /// The inertia tensor `J` in the body frame.
    pub fn inertia(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.ixx, self.ixy, self.ixz, //
            self.ixy, self.iyy, self.iyz, //
            self.ixz, self.iyz, self.izz,
        )
    }

    /// The map from the four rotor thrusts to the collective thrust and the body moments
    /// (rotorpy's `f_to_TM`): ones; the x and y rows of `r_i x (0, 0, 1)`; `(k_m / k_eta) dir_i`.
    /// It assumes every rotor's thrust is along body z.
    pub fn f_to_tm(&self) -> Matrix4<f64> {
        let k = self.k_m / self.k_eta;
        let mut m = Matrix4::zeros();
        for (i, r) in self.rotor_pos.iter().enumerate() {
            let c = r.cross(&Vector3::z());
            m[(0, i)] = 1.0;
            m[(1, i)] = c.x;
            m[(2, i)] = c.y;
            m[(3, i)] = k * self.rotor_directions[i];
        }
        m
    }

    /// The rotor speed at which the four rotors carry the vehicle's weight (rad/s).
    pub fn hover_rotor_speed(&self) -> f64 {
        (self.mass * G / (4.0 * self.k_eta)).sqrt()
    }

    /// The largest thrust over the weight, all rotors at their highest speed.
    pub fn thrust_to_weight(&self) -> f64 {
        4.0 * self.k_eta * self.rotor_speed_max.powi(2) / (self.mass * G)
    }

    /// The largest horizontal acceleration the vehicle can hold without losing height:
    /// the tilted thrust must still carry the weight, `g sqrt(TW^2 - 1)` (m/s^2); zero when
    /// it cannot even hover.
    pub fn max_level_acceleration(&self) -> f64 {
        let tw = self.thrust_to_weight();
        if tw <= 1.0 {
            0.0
        } else {
            G * (tw * tw - 1.0).sqrt()
        }
    }

    /// What a model needs of the parameters, checked once instead of producing NaN later:
    /// a positive mass, a positive-definite inertia, positive thrust coefficient and motor
    /// lag, a rotor range that includes hover, an invertible allocation, finite numbers.
    pub fn validate(&self) -> Result<(), VehicleError> {
        let bad = |name: &'static str, why: &'static str| Err(VehicleError::Param { name, why });
        let scalars = [
            ("mass", self.mass),
            ("Ixx", self.ixx),
            ("Iyy", self.iyy),
            ("Izz", self.izz),
            ("Ixy", self.ixy),
            ("Iyz", self.iyz),
            ("Ixz", self.ixz),
            ("k_eta", self.k_eta),
            ("k_m", self.k_m),
            ("k_d", self.k_d),
            ("k_z", self.k_z),
            ("k_h", self.k_h),
            ("k_flap", self.k_flap),
            ("tau_m", self.tau_m),
            ("rotor_speed_min", self.rotor_speed_min),
            ("rotor_speed_max", self.rotor_speed_max),
            ("kp_att", self.kp_att),
            ("kd_att", self.kd_att),
        ];
        for (name, x) in scalars {
            if !x.is_finite() {
                return bad(name, "must be a finite number");
            }
        }
        let vectors = self
            .rotor_pos
            .iter()
            .chain([&self.c_d, &self.kp_pos, &self.kd_pos]);
        if vectors.flat_map(|v| v.iter()).any(|x| !x.is_finite()) {
            return bad("rotor_pos", "every vector entry must be a finite number");
        }
        if self.mass <= 0.0 {
            return bad("mass", "must be positive");
        }
        if self.inertia().cholesky().is_none() {
            return bad(
                "Ixx",
                "the inertia (Ixx, Iyy, Izz, Ixy, Iyz, Ixz) must be positive definite",
            );
        }
        if self.k_eta <= 0.0 {
            return bad("k_eta", "must be positive");
        }
        if self.tau_m <= 0.0 {
            return bad("tau_m", "must be positive");
        }
        if self.rotor_speed_min < 0.0 || self.rotor_speed_max <= self.rotor_speed_min {
            return bad(
                "rotor_speed_max",
                "the rotor range needs 0 <= rotor_speed_min < rotor_speed_max",
            );
        }
        if self.hover_rotor_speed() > self.rotor_speed_max {
            return bad(
                "rotor_speed_max",
                "the rotors cannot carry the vehicle's weight",
            );
        }
        if self.f_to_tm().try_inverse().is_none() {
            return bad(
                "rotor_pos",
                "the rotor layout gives no invertible thrust and moment allocation",
            );
        }
        Ok(())
    }
}
