//! The onboard controller: the geometric SE3 tracking controller of Lee, Leok and
//! McClamroch (2010), as rotorpy's `SE3Control` computes it, on the true state (a perfect
//! estimate, as motion capture gives). It turns a setpoint (position, velocity,
//! acceleration, yaw) into the four rotor speed commands the motors are given.

use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

use crate::params::{Params, G};
use crate::quadrotor::State;
use crate::VehicleError;

/// What a vehicle is told to track. An axis whose position or velocity term is `None`
/// drops that term of the desired force: the acceleration-only setpoint of the
/// `"measured"` feedback mode has neither.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// position reference per world axis (m)
    pub p: [Option<f64>; 3],
    /// velocity reference per world axis (m/s)
    pub v: [Option<f64>; 3],
    /// acceleration feed-forward (m/s^2)
    pub a: Vector3<f64>,
    /// heading reference (rad)
    pub yaw: f64,
    /// heading rate reference (rad/s)
    pub yaw_rate: f64,
}

impl Setpoint {
    /// The full setpoint of the `"reference"` feedback mode: position, velocity and
    /// acceleration on every axis, yaw held at 0.
    pub fn full(p: Vector3<f64>, v: Vector3<f64>, a: Vector3<f64>) -> Self {
        Self {
            p: [Some(p.x), Some(p.y), Some(p.z)],
            v: [Some(v.x), Some(v.y), Some(v.z)],
            a,
            yaw: 0.0,
            yaw_rate: 0.0,
        }
    }
}

/// The controller's output for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// rotor speed commands, before the motors clip them to their range (rad/s)
    pub eta_c: Vector4<f64>,
    /// collective thrust `u1 = F_des . b3` (N)
    pub thrust: f64,
    /// body moment `u2` (N m)
    pub moment: Vector3<f64>,
    /// the desired force `F_des` in the world frame (N)
    pub f_des: Vector3<f64>,
}

/// The SE3 controller of one vehicle: its gains and the allocation from thrust and
/// moments to rotor thrusts, inverted once.
#[derive(Debug, Clone)]
pub struct Se3Control {
    mass: f64,
    inertia: Matrix3<f64>,
    k_eta: f64,
    kp_pos: Vector3<f64>,
    kd_pos: Vector3<f64>,
    kp_att: f64,
    kd_att: f64,
    tm_to_f: Matrix4<f64>,
}

impl Se3Control {
    /// The controller of a vehicle with `params` (its mass, inertia, rotor layout, gains).
    pub fn new(params: &Params) -> Result<Self, VehicleError> {
        params.validate()?;
        let tm_to_f = params.f_to_tm().try_inverse().ok_or(VehicleError::Param {
            name: "rotor_pos",
            why: "the rotor layout gives no invertible thrust and moment allocation",
        })?;
        Ok(Self {
            mass: params.mass,
            inertia: params.inertia(),
            k_eta: params.k_eta,
            kp_pos: params.kp_pos,
            kd_pos: params.kd_pos,
            kp_att: params.kp_att,
            kd_att: params.kd_att,
            tm_to_f,
        })
    }

    /// The rotor commands for state `s` and setpoint `sp`:
    /// `F_des = m (-Kp e_p - Kd e_v + a_ref + (0, 0, g))`, `u1 = F_des . b3`;
    /// `b3_des = F_des / |F_des|`, `b2_des = unit(b3_des x c1)` with
    /// `c1 = (cos yaw, sin yaw, 0)`, `b1_des = b2_des x b3_des`;
    /// `e_R = vee(R_des^T R - R^T R_des) / 2`;
    /// `M = J (-kp_att e_R - kd_att (w - (0, 0, yaw_rate))) + w x J w`;
    /// rotor thrusts from `[u1; M]`, `eta_c = sign(f) sqrt(|f| / k_eta)`.
    pub fn update(&self, s: &State, sp: &Setpoint) -> Command {
        let mut feedback = Vector3::zeros();
        for axis in 0..3 {
            if let Some(p) = sp.p[axis] {
                feedback[axis] -= self.kp_pos[axis] * (s.p[axis] - p);
            }
            if let Some(v) = sp.v[axis] {
                feedback[axis] -= self.kd_pos[axis] * (s.v[axis] - v);
            }
        }
        let f_des = self.mass * (feedback + sp.a + Vector3::new(0.0, 0.0, G));
        let r = s.rotation();
        let b3 = r.column(2).into_owned();
        let u1 = f_des.dot(&b3);
        let b3_des = f_des / f_des.norm();
        let c1 = Vector3::new(sp.yaw.cos(), sp.yaw.sin(), 0.0);
        let b2_des = b3_des.cross(&c1).normalize();
        let b1_des = b2_des.cross(&b3_des);
        let r_des = Matrix3::from_columns(&[b1_des, b2_des, b3_des]);
        let s_err = 0.5 * (r_des.transpose() * r - r.transpose() * r_des);
        let e_r = Vector3::new(-s_err[(1, 2)], s_err[(0, 2)], -s_err[(0, 1)]);
        let w_err = s.w - Vector3::new(0.0, 0.0, sp.yaw_rate);
        let moment = self.inertia * (-self.kp_att * e_r - self.kd_att * w_err)
            + s.w.cross(&(self.inertia * s.w));
        let f = self.tm_to_f * Vector4::new(u1, moment.x, moment.y, moment.z);
        let eta_c = f.map(|fi| {
            let x = fi / self.k_eta;
            x.signum() * x.abs().sqrt()
        });
        Command {
            eta_c,
            thrust: u1,
            moment,
            f_des,
        }
    }
}
