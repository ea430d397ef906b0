//! The high-level commander's planner, as the firmware's `planner.c` and `pptraj.c` plan:
//! one 7th-order polynomial per axis (x, y, z, yaw) over the command's duration, matching
//! position, velocity and acceleration at both ends with zero jerk at both ends
//! (`piecewise_plan_7th_order_no_jerk`, `poly7_nojerk`). Pure.

use nalgebra::{Matrix4, Vector3, Vector4};
use vehicle::frame::wrap_pi;

/// One axis: `p(t) = sum c_k s^k`, `s = (t - t0) / T`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Poly7 {
    c: [f64; 8],
}

impl Poly7 {
    /// `poly7_nojerk`: from `(p0, v0, a0)` to `(p1, v1, a1)` in `T` (s), jerk 0 at both
    /// ends. In `s`: `c0 = p0`, `c1 = v0 T`, `c2 = a0 T^2 / 2`, `c3 = 0`, and `c4..c7` from
    /// the end's position, velocity, acceleration and jerk.
    fn no_jerk(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, t: f64) -> Self {
        let (c0, c1, c2) = (p0, v0 * t, a0 * t * t / 2.0);
        let m = Matrix4::new(
            1.0, 1.0, 1.0, 1.0, //
            4.0, 5.0, 6.0, 7.0, //
            12.0, 20.0, 30.0, 42.0, //
            24.0, 60.0, 120.0, 210.0,
        );
        let r = Vector4::new(
            p1 - (c0 + c1 + c2),
            v1 * t - (c1 + 2.0 * c2),
            a1 * t * t - 2.0 * c2,
            0.0,
        );
        // the matrix is constant and regular (its determinant is 1440)
        let x = m.lu().solve(&r).unwrap_or_else(Vector4::zeros);
        Self {
            c: [c0, c1, c2, 0.0, x[0], x[1], x[2], x[3]],
        }
    }

    /// Position, velocity and acceleration at `s` in `[0, 1]` of a piece `T` long.
    fn eval(&self, s: f64, t: f64) -> (f64, f64, f64) {
        let c = &self.c;
        let (mut p, mut v, mut a) = (0.0, 0.0, 0.0);
        for k in (0..8).rev() {
            p = p * s + c[k];
        }
        for k in (1..8).rev() {
            v = v * s + k as f64 * c[k];
        }
        for k in (2..8).rev() {
            a = a * s + (k * (k - 1)) as f64 * c[k];
        }
        (p, v / t, a / (t * t))
    }
}

/// Where a trajectory is at a time: what the high-level commander sends the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eval {
    /// position, m (the vehicle's own frame)
    pub p: Vector3<f64>,
    /// velocity, m/s
    pub v: Vector3<f64>,
    /// acceleration, m/s^2
    pub a: Vector3<f64>,
    /// yaw, rad
    pub yaw: f64,
    /// yaw rate, rad/s
    pub yaw_rate: f64,
}

/// One planned piece from a start to a goal over a duration.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    t0: f64,
    duration: f64,
    axes: [Poly7; 4],
    goal: Eval,
}

/// A boundary of a piece: position, velocity, acceleration, yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct End {
    /// m
    pub p: Vector3<f64>,
    /// m/s
    pub v: Vector3<f64>,
    /// m/s^2
    pub a: Vector3<f64>,
    /// rad
    pub yaw: f64,
}

impl End {
    /// At rest at `p`, heading `yaw`.
    pub fn rest(p: Vector3<f64>, yaw: f64) -> Self {
        Self {
            p,
            v: Vector3::zeros(),
            a: Vector3::zeros(),
            yaw,
        }
    }
}

impl Trajectory {
    /// `piecewise_plan_7th_order_no_jerk` from `from` to `to` in `duration` starting at
    /// `t0`; the yaw turns the shortest way (`planner.c`: goal yaw = current + the
    /// shortest signed angle). A duration of 0 or less jumps to the goal.
    pub fn plan(t0: f64, from: End, to: End, duration: f64) -> Self {
        let yaw1 = from.yaw + wrap_pi(to.yaw - from.yaw);
        let goal = Eval {
            p: to.p,
            v: to.v,
            a: to.a,
            yaw: yaw1,
            yaw_rate: 0.0,
        };
        let d = if duration > 0.0 { duration } else { 0.0 };
        let t = d.max(1e-6);
        let axis = |r: usize| {
            Poly7::no_jerk(
                from.p[r], from.v[r], from.a[r], to.p[r], to.v[r], to.a[r], t,
            )
        };
        Self {
            t0,
            duration: d,
            axes: [
                axis(0),
                axis(1),
                axis(2),
                Poly7::no_jerk(from.yaw, 0.0, 0.0, yaw1, 0.0, 0.0, t),
            ],
            goal,
        }
    }

    /// Where it is at `t`; after the end it holds the goal at rest (`piecewise_eval`).
    pub fn eval(&self, t: f64) -> Eval {
        if t >= self.t0 + self.duration {
            return Eval {
                v: Vector3::zeros(),
                a: Vector3::zeros(),
                ..self.goal
            };
        }
        let s = ((t - self.t0) / self.duration).clamp(0.0, 1.0);
        let e: Vec<(f64, f64, f64)> = self.axes.iter().map(|a| a.eval(s, self.duration)).collect();
        Eval {
            p: Vector3::new(e[0].0, e[1].0, e[2].0),
            v: Vector3::new(e[0].1, e[1].1, e[2].1),
            a: Vector3::new(e[0].2, e[1].2, e[2].2),
            yaw: e[3].0,
            yaw_rate: e[3].1,
        }
    }

    /// Whether `t` is past its end (`plan_is_finished`).
    pub fn finished(&self, t: f64) -> bool {
        t >= self.t0 + self.duration
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_is_the_firmwares_polynomial() {
        // p(t) = p0 + (p1 - p0)(35 s^4 - 84 s^5 + 70 s^6 - 20 s^7)
        let from = End::rest(Vector3::new(0.0, 1.0, 0.0), 0.0);
        let to = End::rest(Vector3::new(0.0, 1.0, 0.5), 0.0);
        let tr = Trajectory::plan(1.0, from, to, 2.0);
        for s in [0.0f64, 0.25, 0.5, 0.9] {
            let shape = 35.0 * s.powi(4) - 84.0 * s.powi(5) + 70.0 * s.powi(6) - 20.0 * s.powi(7);
            let e = tr.eval(1.0 + 2.0 * s);
            assert!((e.p.z - 0.5 * shape).abs() < 1e-12, "{s}: {e:?}");
            assert!((e.p.y - 1.0).abs() < 1e-12);
        }
        let end = tr.eval(3.0);
        assert_eq!((end.p.z, end.v.z), (0.5, 0.0));
        assert!(tr.finished(3.0) && !tr.finished(2.9));
    }

    #[test]
    fn a_replan_from_motion_keeps_velocity_and_acceleration_and_linear_is_straight() {
        let from = End {
            p: Vector3::zeros(),
            v: Vector3::new(0.3, 0.0, 0.0),
            a: Vector3::new(0.1, 0.0, 0.0),
            yaw: 3.0,
        };
        let to = End::rest(Vector3::new(1.0, 0.0, 0.0), -3.0);
        let tr = Trajectory::plan(0.0, from, to, 1.5);
        let e = tr.eval(0.0);
        assert!((e.v.x - 0.3).abs() < 1e-12 && (e.a.x - 0.1).abs() < 1e-12);
        // the yaw turns the short way through pi
        assert!((tr.eval(1.5).yaw - (3.0 + wrap_pi(-6.0))).abs() < 1e-12);
        assert!(tr.eval(1.5).yaw > 3.0);
        let v = Vector3::new(1.0, 0.0, 0.0) / 2.0;
        let lin = Trajectory::plan(
            0.0,
            End {
                v,
                ..End::rest(Vector3::zeros(), 0.0)
            },
            End {
                v,
                ..End::rest(Vector3::new(1.0, 0.0, 0.0), 0.0)
            },
            2.0,
        );
        let m = lin.eval(0.7);
        assert!((m.p.x - 0.35).abs() < 1e-12 && (m.v.x - 0.5).abs() < 1e-12);
    }
}
