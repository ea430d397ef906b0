//! The rigid-body quadrotor (rotorpy's `Multirotor` with `aero = True` and the ground on):
//! translational and rotational dynamics, rotor drag, first-order motor lag, the ground at
//! `z = 0`, and the classical RK4 step over one tick with the rotor command held. The
//! ground lets go of a vehicle whose rotors lift it, where rotorpy holds it within 1 mm
//! ([`Quadrotor::held_by_ground`]).

use nalgebra::{Matrix3, Vector3, Vector4};

use crate::params::{Params, G};
use crate::VehicleError;

/// A vehicle's state: 17 numbers, as a file row writes them.
///
/// The quaternion is stored scalar first (`qw, qx, qy, qz`), body to world; inside an RK4
/// step it need not have unit norm (the rotation matrix is taken from it normalised, and
/// the step renormalises it at its end, as the reference implementation does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// position in the world frame, z up (m)
    pub p: Vector3<f64>,
    /// velocity in the world frame (m/s)
    pub v: Vector3<f64>,
    /// attitude `(qw, qx, qy, qz)`, body to world
    pub q: Vector4<f64>,
    /// body rates (rad/s)
    pub w: Vector3<f64>,
    /// rotor speeds `eta_1..4` (rad/s)
    pub eta: Vector4<f64>,
}

impl State {
    /// Level and at rest at `p`, rotors at `eta` each (hover: [`Params::hover_rotor_speed`];
    /// on the ground: 0).
    pub fn level(p: Vector3<f64>, eta: f64) -> Self {
        Self {
            p,
            v: Vector3::zeros(),
            q: Vector4::new(1.0, 0.0, 0.0, 0.0),
            w: Vector3::zeros(),
            eta: Vector4::repeat(eta),
        }
    }

    /// The rotation matrix, body to world, of the normalised quaternion.
    pub fn rotation(&self) -> Matrix3<f64> {
        rotation(&self.q)
    }

    /// The angle between body z and world z (degrees): how far the vehicle leans.
    pub fn tilt_deg(&self) -> f64 {
        self.rotation()[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees()
    }

    /// Whether every number is finite: a vehicle that is not is refused, not flown on.
    pub fn is_finite(&self) -> bool {
        self.p
            .iter()
            .chain(self.v.iter())
            .chain(self.q.iter())
            .chain(self.w.iter())
            .chain(self.eta.iter())
            .all(|x| x.is_finite())
    }

    fn axpy(&self, h: f64, d: &State) -> State {
        State {
            p: self.p + d.p * h,
            v: self.v + d.v * h,
            q: self.q + d.q * h,
            w: self.w + d.w * h,
            eta: self.eta + d.eta * h,
        }
    }
}

/// Rotation matrix of the quaternion `(w, x, y, z)` after normalising it (scipy's
/// `Rotation.from_quat` normalises too).
pub fn rotation(q: &Vector4<f64>) -> Matrix3<f64> {
    let q = q / q.norm();
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - z * w),
        2.0 * (x * z + y * w),
        2.0 * (x * y + z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - x * w),
        2.0 * (x * z - y * w),
        2.0 * (y * z + x * w),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// The quaternion's rate for body rates `w`: `q' = q (x) (0, w) / 2` (rotorpy's
/// `quat_dot`, in scalar-first order).
fn quat_dot(q: &Vector4<f64>, w: &Vector3<f64>) -> Vector4<f64> {
    let (qw, qx, qy, qz) = (q[0], q[1], q[2], q[3]);
    0.5 * Vector4::new(
        -qx * w.x - qy * w.y - qz * w.z,
        qw * w.x - qz * w.y + qy * w.z,
        qz * w.x + qw * w.y - qx * w.z,
        -qy * w.x + qx * w.y + qw * w.z,
    )
}

/// Below this height a vehicle is on the ground (m), as in the reference implementation.
pub const GROUND_CONTACT: f64 = 0.001;

/// How much of its horizontal speed a vehicle on the ground loses per tick: a friction
/// stand-in (rotorpy's `ground_friction_beta`, default 0.3).
pub const GROUND_FRICTION_BETA: f64 = 0.3;

/// The force and moment on the body, both in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// total force (N)
    pub force: Vector3<f64>,
    /// total moment about the centre of mass (N m)
    pub moment: Vector3<f64>,
}

/// One quadrotor model: its parameters and what is derived from them once.
#[derive(Debug, Clone)]
pub struct Quadrotor {
    params: Params,
    inertia: Matrix3<f64>,
    inv_inertia: Matrix3<f64>,
    rotor_drag: Matrix3<f64>,
    /// whether the ground at `z = 0` holds the vehicle (the swarm's vehicles: yes)
    pub ground: bool,
}

impl Quadrotor {
    /// A model of `params`, with the ground on; refused if the parameters cannot fly.
    pub fn new(params: Params) -> Result<Self, VehicleError> {
        params.validate()?;
        let inertia = params.inertia();
        let inv_inertia = inertia.try_inverse().ok_or(VehicleError::Param {
            name: "Ixx",
            why: "the inertia must be invertible",
        })?;
        let rotor_drag = Matrix3::from_diagonal(&Vector3::new(params.k_d, params.k_d, params.k_z));
        Ok(Self {
            params,
            inertia,
            inv_inertia,
            rotor_drag,
            ground: true,
        })
    }

    /// The parameters this model flies.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The body wrench of rotor speeds `eta` at body rates `w` and body airspeed `va`
    /// (rotorpy's `compute_body_wrench`, aero on): rotor thrust along body z with
    /// translational lift, the frame's parasitic drag, each rotor's drag
    /// `H_i = -eta_i diag(k_d, k_d, k_z) v_i` at its local airspeed `v_i = va + w x r_i`,
    /// the flapping moment, and the rotors' yaw reaction `dir_i k_m eta_i^2`.
    pub fn body_wrench(&self, w: &Vector3<f64>, eta: &Vector4<f64>, va: &Vector3<f64>) -> Wrench {
        let p = &self.params;
        let drag = -va.norm() * va.component_mul(&p.c_d);
        let mut force = drag;
        let mut moment = Vector3::zeros();
        for i in 0..4 {
            let r = &p.rotor_pos[i];
            let local = va + w.cross(r);
            let thrust = Vector3::new(
                0.0,
                0.0,
                p.k_eta * eta[i] * eta[i] + p.k_h * (local.x * local.x + local.y * local.y),
            );
            let h = -eta[i] * (self.rotor_drag * local);
            let flap = -p.k_flap * eta[i] * local.cross(&Vector3::z());
            let f = thrust + h;
            force += f;
            moment += r.cross(&f)
                + Vector3::new(0.0, 0.0, p.rotor_directions[i] * p.k_m * eta[i] * eta[i])
                + flap;
        }
        Wrench { force, moment }
    }

    /// Whether the vehicle touches the ground.
    pub fn on_ground(&self, s: &State) -> bool {
        self.ground && s.p.z <= GROUND_CONTACT
    }

    /// Whether the vehicle's own forces lift it: the vertical force without the ground's
    /// (weight plus rotor thrust and drag, in the world frame) is upward.
    pub fn lifts(&self, s: &State) -> bool {
        let r = s.rotation();
        let wrench = self.body_wrench(&s.w, &s.eta, &(r.transpose() * s.v));
        (r * wrench.force).z - self.params.mass * G > 0.0
    }

    /// Whether the ground holds the vehicle at the end of a step: it has gone below
    /// `z = 0`, or it is within [`GROUND_CONTACT`] of it and its rotors do not lift it.
    ///
    /// The reference implementation holds every vehicle within the contact height, which
    /// at a 1 ms tick undoes every climb slower than 1 m/s (the height is reset to 0 each
    /// tick), so a vehicle asked for a gentle take-off never leaves the ground. A real one
    /// lifts off as soon as its thrust exceeds its weight: here too.
    pub fn held_by_ground(&self, s: &State) -> bool {
        self.ground && (s.p.z < 0.0 || (s.p.z <= GROUND_CONTACT && !self.lifts(s)))
    }

    /// The state derivative with the rotor command `eta_c` held (rotorpy's `_s_dot_fn`):
    /// `eta' = (eta_c - eta) / tau_m`, `p' = v`, `m v' = m (0, 0, -g) + R F_B` (plus the
    /// ground's normal force when it pushes the vehicle into the ground),
    /// `q' = q (x) (0, w) / 2`, `J w' = M_B - w x J w`. No wind.
    pub fn derivative(&self, s: &State, eta_c: &Vector4<f64>) -> State {
        let p = &self.params;
        let r = s.rotation();
        let wrench = self.body_wrench(&s.w, &s.eta, &(r.transpose() * s.v));
        let weight = Vector3::new(0.0, 0.0, -p.mass * G);
        let mut f = r * wrench.force;
        if self.on_ground(s) {
            let z = weight.z + f.z;
            if z < 0.0 {
                f.z -= z;
            }
        }
        State {
            p: s.v,
            v: (weight + f) / p.mass,
            q: quat_dot(&s.q, &s.w),
            w: self.inv_inertia * (wrench.moment - s.w.cross(&(self.inertia * s.w))),
            eta: (eta_c - s.eta) / p.tau_m,
        }
    }

    /// The command as the motors take it: each rotor's speed command clipped to the range.
    pub fn clip(&self, eta_c: &Vector4<f64>) -> Vector4<f64> {
        eta_c.map(|e| e.clamp(self.params.rotor_speed_min, self.params.rotor_speed_max))
    }

    /// One tick of `dt` with the rotor command `eta_c` held (clipped to the rotor range):
    /// `substeps` classical RK4 steps, then the quaternion renormalised, the ground's hold
    /// (while [`held_by_ground`](Self::held_by_ground): at `z = 0`, no downward speed,
    /// horizontal speed damped, level with its heading kept, no body rates) and the rotor
    /// speeds clipped to their range, in the order of rotorpy's `Multirotor.step`.
    pub fn step(&self, s: &State, eta_c: &Vector4<f64>, dt: f64, substeps: u32) -> State {
        let eta_c = self.clip(eta_c);
        let h = dt / f64::from(substeps.max(1));
        let mut x = *s;
        for _ in 0..substeps.max(1) {
            let k1 = self.derivative(&x, &eta_c);
            let k2 = self.derivative(&x.axpy(h / 2.0, &k1), &eta_c);
            let k3 = self.derivative(&x.axpy(h / 2.0, &k2), &eta_c);
            let k4 = self.derivative(&x.axpy(h, &k3), &eta_c);
            x = State {
                p: x.p + (k1.p + 2.0 * k2.p + 2.0 * k3.p + k4.p) * (h / 6.0),
                v: x.v + (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v) * (h / 6.0),
                q: x.q + (k1.q + 2.0 * k2.q + 2.0 * k3.q + k4.q) * (h / 6.0),
                w: x.w + (k1.w + 2.0 * k2.w + 2.0 * k3.w + k4.w) * (h / 6.0),
                eta: x.eta + (k1.eta + 2.0 * k2.eta + 2.0 * k3.eta + k4.eta) * (h / 6.0),
            };
        }
        x.q /= x.q.norm();
        if self.held_by_ground(&x) {
            x.p.z = 0.0;
            x.v.z = x.v.z.max(0.0);
            x.v.x *= 1.0 - GROUND_FRICTION_BETA;
            x.v.y *= 1.0 - GROUND_FRICTION_BETA;
            x.w = Vector3::zeros();
            x.q = level_keeping_heading(&x.q);
        }
        x.eta = self.clip(&x.eta);
        x
    }
}

/// The attitude with roll and pitch removed and the heading kept: a rotation about world
/// z by the heading of the intrinsic x-y-z Euler angles (rotorpy's `flatten_attitude`).
fn level_keeping_heading(q: &Vector4<f64>) -> Vector4<f64> {
    let r = rotation(q);
    // intrinsic XYZ: R = Rx(a) Ry(b) Rz(c); then R[0,1] = -cos b sin c, R[0,0] = cos b cos c
    let heading = (-r[(0, 1)]).atan2(r[(0, 0)]);
    Vector4::new((heading / 2.0).cos(), 0.0, 0.0, (heading / 2.0).sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crazyflie() -> Quadrotor {
        Quadrotor::new(Params::crazyflie()).unwrap()
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let m = crazyflie();
        let eta = m.params().hover_rotor_speed();
        let s = State::level(Vector3::new(0.0, 0.0, 1.0), eta);
        let d = m.derivative(&s, &Vector4::repeat(eta));
        assert!(
            d.v.norm() < 1e-12 && d.w.norm() < 1e-9 && d.eta.norm() == 0.0,
            "{d:?}"
        );
        let after = m.step(&s, &Vector4::repeat(eta), 0.001, 1);
        assert!((after.p - s.p).norm() < 1e-15, "{after:?}");
    }

    #[test]
    fn the_ground_holds_a_vehicle_whose_rotors_are_off() {
        let m = crazyflie();
        let mut s = State::level(Vector3::new(0.3, -0.2, 0.0), 0.0);
        s.v = Vector3::new(0.5, 0.0, -1.0);
        for _ in 0..100 {
            s = m.step(&s, &Vector4::zeros(), 0.001, 1);
        }
        assert_eq!(s.p.z, 0.0);
        assert!(s.v.z >= 0.0 && s.v.x.abs() < 1e-9, "{s:?}");
        // and without the ground it falls
        let free = Quadrotor {
            ground: false,
            ..crazyflie()
        };
        let fell = free.step(
            &State::level(Vector3::zeros(), 0.0),
            &Vector4::zeros(),
            0.1,
            10,
        );
        assert!((fell.p.z + 0.5 * G * 0.01).abs() < 1e-12, "{fell:?}");
    }

    /// Flies `ticks` of 1 ms from rest on the ground under `setpoint(t)`; the heights.
    fn climb(setpoint: impl Fn(f64) -> crate::se3::Setpoint, ticks: usize) -> Vec<f64> {
        let m = crazyflie();
        let control = crate::se3::Se3Control::new(m.params()).unwrap();
        let mut s = State::level(Vector3::zeros(), 0.0);
        (0..ticks)
            .map(|k| {
                let cmd = control.update(&s, &setpoint(k as f64 * 0.001));
                s = m.step(&s, &cmd.eta_c, 0.001, 1);
                s.p.z
            })
            .collect()
    }

    #[test]
    fn a_climb_slower_than_a_contact_height_a_tick_lifts_off() {
        // a velocity setpoint of 0.2 m/s up: 0.2 mm a tick, under the contact height,
        // which a hold of every vehicle within it undid at every tick
        let z = climb(
            |_| crate::se3::Setpoint {
                p: [Some(0.0), Some(0.0), None],
                v: [Some(0.0), Some(0.0), Some(0.2)],
                a: Vector3::zeros(),
                yaw: 0.0,
                yaw_rate: 0.0,
            },
            3000,
        );
        // it climbs at the setpoint's speed once its rotors have spun up from rest (less
        // the 2 % that the rotors' drag leaves a velocity loop without a position term)
        let rate = z[2999] - z[1999];
        assert!(
            (rate - 0.2).abs() < 0.01,
            "climbed {rate} m in its third second, {} m in all",
            z[2999]
        );
        // a position reference climbing at 0.1 m/s to 0.3 m is tracked from the start
        // (the hold within the contact height kept this vehicle on the ground for good)
        let reference = |t: f64| (0.1 * t).min(0.3);
        let z = climb(
            |t| {
                let v = if t < 3.0 { 0.1 } else { 0.0 };
                crate::se3::Setpoint::full(
                    Vector3::new(0.0, 0.0, reference(t)),
                    Vector3::new(0.0, 0.0, v),
                    Vector3::zeros(),
                )
            },
            5000,
        );
        let off = |from: usize| {
            z.iter()
                .enumerate()
                .skip(from)
                .map(|(k, z)| (z - reference((k + 1) as f64 * 0.001)).abs())
                .fold(0.0, f64::max)
        };
        // behind by the rotors' spin-up from rest (72 ms lag) at first, then by about the
        // centimetre of the rotors' drag on the climb
        assert!(
            off(0) < 0.04,
            "the climb was {} m off its reference",
            off(0)
        );
        assert!(
            off(1000) < 0.015,
            "after a second the climb was {} m off",
            off(1000)
        );
        assert!((z[4999] - 0.3).abs() < 0.001, "it ended at {} m", z[4999]);
    }

    #[test]
    fn a_landed_vehicle_is_level_with_its_heading_kept() {
        // R = Rx(0.2) Rz(0.7): intrinsic x-y-z Euler angles (0.2, 0, 0.7), heading 0.7
        let yaw = Vector4::new(0.35f64.cos(), 0.0, 0.0, 0.35f64.sin());
        let roll = Vector4::new(0.1f64.cos(), 0.1f64.sin(), 0.0, 0.0);
        let (a, b) = (roll, yaw);
        let q = Vector4::new(
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        );
        let flat = level_keeping_heading(&q);
        assert!((flat - yaw).norm() < 1e-12, "{flat:?}");
        assert!(
            State {
                q: flat,
                ..State::level(Vector3::zeros(), 0.0)
            }
            .tilt_deg()
                < 1e-6
        );
    }

    #[test]
    fn parameters_that_cannot_fly_are_refused_by_name() {
        type Spoil = fn(&mut Params);
        let cases: [(&str, Spoil); 5] = [
            ("mass", |p| p.mass = 0.0),
            ("Ixx", |p| p.iyy = -1e-5),
            ("tau_m", |p| p.tau_m = 0.0),
            ("rotor_speed_max", |p| p.rotor_speed_max = 500.0),
            ("k_eta", |p| p.k_eta = f64::NAN),
        ];
        for (name, spoil) in cases {
            let mut p = Params::crazyflie();
            spoil(&mut p);
            match Quadrotor::new(p) {
                Err(VehicleError::Param { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn the_crazyflie_figures() {
        let p = Params::crazyflie();
        // 0.03 kg on four rotors of k_eta = 2.3e-8: about 1789 rad/s, and 1.95 times its weight
        assert!((p.hover_rotor_speed() - (0.03 * 9.81 / (4.0 * 2.3e-8f64)).sqrt()).abs() < 1e-9);
        assert!(
            (p.thrust_to_weight() - 4.0 * 2.3e-8 * 2500.0f64.powi(2) / (0.03 * 9.81)).abs() < 1e-12
        );
        assert!(p.max_level_acceleration() > 15.0 && p.max_level_acceleration() < 17.0);
    }
}
