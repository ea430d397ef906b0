//! The leader's input `u_0(t)`: the profiles of the graph file, evaluated at `t_k` and
//! saturated at gamma (docs/spec.md "Discrete time"), and the leader on the wire protocol
//! ([`member::LeaderMember`]). The leader is autonomous: its input depends only on time
//! and its own state, never on the followers.

#![warn(missing_docs)]

pub mod member;

use nalgebra::SVector;
use topology::LeaderInput;

/// One leg of a zigzag: rest-to-rest along `dir` with a trapezoidal speed profile.
#[derive(Debug, Clone, PartialEq)]
struct Leg<const D: usize> {
    start: f64,
    t_acc: f64,
    t_cruise: f64,
    dir: SVector<f64, D>,
}

/// A profile ready to evaluate, with whatever it precomputed or remembers.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile<const D: usize> {
    gamma: f64,
    /// time the profile starts; timed profiles (zigzag, csv) run on `t - t0`
    t0: f64,
    kind: Kind<D>,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind<const D: usize> {
    Zero,
    Sine {
        amplitude: SVector<f64, D>,
        omega: SVector<f64, D>,
        phase: SVector<f64, D>,
    },
    Zigzag {
        legs: Vec<Leg<D>>,
        accel: f64,
    },
    Waypoints {
        points: Vec<SVector<f64, D>>,
        speed: f64,
        current: usize,
    },
    Csv {
        rows: Vec<(f64, SVector<f64, D>)>,
    },
}

/// Proportional gain of the waypoint tracker's velocity loop, 1/s. Slow enough that a
/// low-gain swarm can follow, fast enough to settle on a leg in a few seconds.
const WAYPOINT_GAIN: f64 = 1.0;
/// A waypoint counts as reached within this distance, m.
const WAYPOINT_TOLERANCE: f64 = 0.05;

fn vec_of<const D: usize>(v: &[f64]) -> SVector<f64, D> {
    SVector::from_fn(|k, _| v.get(k).copied().unwrap_or(0.0))
}

/// Scales `u` into the Euclidean ball of radius `r`: the proofs need `|u_0|_2 <= gamma`,
/// which elementwise saturation alone does not give (docs/spec.md "A gap in the paper's
/// proofs").
fn into_ball<const D: usize>(u: SVector<f64, D>, r: f64) -> SVector<f64, D> {
    let n = u.norm();
    if n > r {
        u * (r / n)
    } else {
        u
    }
}

impl<const D: usize> Profile<D> {
    /// Prepares `input` for a leader with bound `gamma` that starts at `p0` at t = 0.
    pub fn new(input: &LeaderInput, gamma: f64, p0: &[f64]) -> Self {
        Self::starting_at(input, gamma, p0, 0.0)
    }

    /// Prepares `input` to start at time `t0` from position `p0` (a live edit of the
    /// graph file changes the profile of a flying leader). A sine keeps absolute time so
    /// that it continues smoothly; a zigzag's legs and a CSV table start at `t0`.
    pub fn starting_at(input: &LeaderInput, gamma: f64, p0: &[f64], t0: f64) -> Self {
        let kind = match input {
            LeaderInput::Zero => Kind::Zero,
            LeaderInput::Sine {
                amplitude,
                omega,
                phase,
            } => Kind::Sine {
                amplitude: vec_of(amplitude),
                omega: vec_of(omega),
                phase: vec_of(phase),
            },
            LeaderInput::Zigzag {
                points,
                speed,
                accel,
            } => {
                let mut legs = Vec::new();
                let mut from: SVector<f64, D> = vec_of(p0);
                let mut start = 0.0;
                for p in points {
                    let to: SVector<f64, D> = vec_of(p);
                    let len = (to - from).norm();
                    if len > 0.0 {
                        // trapezoid if the leg is long enough to reach `speed`, else triangle
                        let (t_acc, t_cruise) = if len >= speed * speed / accel {
                            (speed / accel, (len - speed * speed / accel) / speed)
                        } else {
                            ((len / accel).sqrt(), 0.0)
                        };
                        legs.push(Leg {
                            start,
                            t_acc,
                            t_cruise,
                            dir: (to - from) / len,
                        });
                        start += 2.0 * t_acc + t_cruise;
                    }
                    from = to;
                }
                Kind::Zigzag {
                    legs,
                    accel: *accel,
                }
            }
            LeaderInput::Waypoints { points, speed } => Kind::Waypoints {
                points: points.iter().map(|p| vec_of(p)).collect(),
                speed: *speed,
                current: 0,
            },
            LeaderInput::Csv { rows, .. } => Kind::Csv {
                rows: rows.iter().map(|(t, u)| (*t, vec_of(u))).collect(),
            },
        };
        Self { gamma, t0, kind }
    }

    /// `u_0(t_k)` for the leader at position `p` with velocity `v` (empty slices are
    /// zeros), saturated elementwise at gamma. Call once per tick, in tick order: the
    /// waypoint tracker remembers which point it is heading for.
    pub fn input(&mut self, t: f64, p: &SVector<f64, D>, v: &SVector<f64, D>) -> SVector<f64, D> {
        let u = match &mut self.kind {
            Kind::Zero => SVector::zeros(),
            Kind::Sine {
                amplitude,
                omega,
                phase,
            } => SVector::from_fn(|k, _| amplitude[k] * (omega[k] * t + phase[k]).sin()),
            Kind::Zigzag { legs, accel } => {
                let mut u = SVector::zeros();
                for leg in legs.iter() {
                    let s = t - self.t0 - leg.start;
                    if s < 0.0 {
                        break;
                    }
                    if s < leg.t_acc {
                        u = leg.dir * *accel;
                    } else if s < leg.t_acc + leg.t_cruise {
                        u = SVector::zeros();
                    } else if s < 2.0 * leg.t_acc + leg.t_cruise {
                        u = -leg.dir * *accel;
                    } else {
                        u = SVector::zeros();
                    }
                }
                u
            }
            Kind::Waypoints {
                points,
                speed,
                current,
            } => {
                while *current + 1 < points.len()
                    && (points[*current] - p).norm() < WAYPOINT_TOLERANCE
                {
                    *current += 1;
                }
                let to = points[*current] - p;
                let dist = to.norm();
                // brake in time: v^2 = 2 a d with half the bound as the braking budget
                let v_max = speed.min((self.gamma * dist).sqrt());
                let v_des = if dist > 1e-9 {
                    to * (v_max / dist)
                } else {
                    SVector::zeros()
                };
                into_ball((v_des - v) * WAYPOINT_GAIN, self.gamma)
            }
            Kind::Csv { rows } => {
                let idx = rows.partition_point(|(tr, _)| *tr <= t - self.t0);
                if idx == 0 {
                    SVector::zeros()
                } else {
                    rows[idx - 1].1
                }
            }
        };
        u.map(|x| x.clamp(-self.gamma, self.gamma))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn fly(
        profile: &mut Profile<2>,
        p0: Vector2<f64>,
        dt: f64,
        secs: f64,
    ) -> (Vector2<f64>, Vector2<f64>, f64) {
        let (mut p, mut v) = (p0, Vector2::zeros());
        let mut umax: f64 = 0.0;
        let ticks = (secs / dt) as usize;
        for k in 0..ticks {
            let u = profile.input(k as f64 * dt, &p, &v);
            umax = umax.max(u.norm());
            p += v * dt + u * (dt * dt / 2.0);
            v += u * dt;
        }
        (p, v, umax)
    }

    #[test]
    fn sine_is_the_formula_and_saturates() {
        let input = LeaderInput::Sine {
            amplitude: vec![0.5, 2.0],
            omega: vec![0.5, 0.3],
            phase: vec![0.0, 1.0],
        };
        let mut pr = Profile::<2>::new(&input, 1.0, &[0.0, 0.0]);
        let z = Vector2::zeros();
        let u = pr.input(1.3, &z, &z);
        assert_eq!(u[0], 0.5 * (0.5f64 * 1.3).sin());
        assert_eq!(u[1], (2.0 * (0.3f64 * 1.3 + 1.0).sin()).clamp(-1.0, 1.0));
        for k in 0..1000 {
            assert!(pr.input(k as f64 * 0.05, &z, &z).amax() <= 1.0);
        }
    }

    #[test]
    fn zigzag_flies_the_z_and_stops() {
        let input = LeaderInput::Zigzag {
            points: vec![vec![3.0, 2.5], vec![1.0, 0.5], vec![3.0, 0.5]],
            speed: 0.3,
            accel: 0.2,
        };
        let mut pr = Profile::<2>::new(&input, 1.0, &[1.0, 2.5]);
        let (p, v, umax) = fly(&mut pr, Vector2::new(1.0, 2.5), 1e-3, 60.0);
        assert!((p - Vector2::new(3.0, 0.5)).norm() < 0.01, "ended at {p}");
        assert!(v.norm() < 1e-9);
        assert!(umax <= 0.2 + 1e-12);
    }

    #[test]
    fn waypoints_reach_the_last_point_within_the_gamma_ball() {
        let input = LeaderInput::Waypoints {
            points: vec![vec![2.0, 0.0], vec![2.0, 2.0]],
            speed: 0.5,
        };
        let mut pr = Profile::<2>::new(&input, 1.0, &[0.0, 0.0]);
        let (p, v, umax) = fly(&mut pr, Vector2::zeros(), 1e-3, 40.0);
        assert!((p - Vector2::new(2.0, 2.0)).norm() < 0.02, "ended at {p}");
        assert!(v.norm() < 0.02);
        assert!(umax <= 1.0 + 1e-12);
    }

    #[test]
    fn csv_is_held_between_rows() {
        let input = LeaderInput::Csv {
            path: "x.csv".into(),
            rows: vec![(1.0, vec![0.5, 0.0]), (2.0, vec![-3.0, 0.25])],
        };
        let mut pr = Profile::<2>::new(&input, 1.0, &[0.0, 0.0]);
        let z = Vector2::zeros();
        assert_eq!(pr.input(0.5, &z, &z), Vector2::zeros());
        assert_eq!(pr.input(1.0, &z, &z), Vector2::new(0.5, 0.0));
        assert_eq!(pr.input(1.99, &z, &z), Vector2::new(0.5, 0.0));
        assert_eq!(pr.input(7.0, &z, &z), Vector2::new(-1.0, 0.25));
    }
}
