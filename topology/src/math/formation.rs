//! Formation changes: a follower's offset `p_di(t)` moving from one shape to the next
//! (`[[formation]]` in the graph file, docs/spec.md "Formation changes").
//!
//! Each change blends the offset from the one in force to the new over `duration` with
//! the quintic `s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`, `tau = (t - at) / duration`,
//! whose first and second derivatives vanish at both ends: the offset's velocity and
//! acceleration are continuous, so the law is never handed a jump. With the offset
//! moving, the formation frame is `xbar_i = [p_i - p_di(t); v_i - p_di'(t)]`, and a
//! double integrator's `xbar_i' = A xbar_i + B (u_i - p_di''(t))`: the law of eq. 15 (or
//! 5) on `xbar_i` plus the feedforward `p_di''(t)` keeps the paper's closed loop in the
//! moving frame (a single integrator's feedforward is `p_di'(t)`). The feedforward spends
//! part of the input bound: at most `PEAK_ACCEL` times `|to - from|_inf / duration^2`.

/// `max |s''(tau)|` over [0, 1]: `10 / sqrt(3)`, at `tau = 1/2 -+ sqrt(3)/6`.
pub const PEAK_ACCEL: f64 = 5.773_502_691_896_258;

/// `max s'(tau)` over [0, 1]: `15 / 8`, at `tau = 1/2`.
pub const PEAK_SPEED: f64 = 1.875;

/// One change of a follower's offset.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetChange {
    /// s: the blend starts
    pub at: f64,
    /// s: the blend takes this long (> 0)
    pub duration: f64,
    /// the offset it ends at, `dim` components
    pub to: Vec<f64>,
}

/// `p_di(t)`, `p_di'(t)`, `p_di''(t)`, three components (unused ones zero).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffsetMotion {
    /// the offset
    pub p: [f64; 3],
    /// its rate
    pub v: [f64; 3],
    /// its acceleration: the feedforward of a double integrator
    pub a: [f64; 3],
}

/// `s(tau)`, `s'(tau)`, `s''(tau)` of the quintic blend, `tau` clamped to [0, 1].
pub fn blend(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let (t2, t3) = (t * t, t * t * t);
    (
        t3 * (10.0 - 15.0 * t + 6.0 * t2),
        30.0 * t2 * (1.0 - t) * (1.0 - t),
        60.0 * t * (1.0 - t) * (1.0 - 2.0 * t),
    )
}

/// The offset at time `t` of a follower whose offset starts at `initial` and goes through
/// `changes` (in time order, not overlapping, as the graph file's check leaves them).
pub fn motion(initial: &[f64], changes: &[OffsetChange], t: f64) -> OffsetMotion {
    let mut out = OffsetMotion::default();
    out.p[..initial.len()].copy_from_slice(initial);
    for c in changes {
        if t < c.at {
            break;
        }
        let from = out.p;
        let (s, ds, dds) = blend((t - c.at) / c.duration);
        for (r, (&to, &from)) in c.to.iter().zip(&from).enumerate() {
            let delta = to - from;
            out.p[r] = from + delta * s;
            out.v[r] = delta * ds / c.duration;
            out.a[r] = delta * dds / (c.duration * c.duration);
        }
        if t < c.at + c.duration {
            break;
        }
        // past this change: its end exactly, at rest
        out.p[..c.to.len()].copy_from_slice(&c.to);
        out.v = [0.0; 3];
        out.a = [0.0; 3];
    }
    out
}

/// Where `changes` leave a follower's offset in the end: the last change's, or `initial`.
pub fn final_offset<'a>(initial: &'a [f64], changes: &'a [OffsetChange]) -> &'a [f64] {
    changes.last().map_or(initial, |c| &c.to)
}

/// A live edit's new offset `to`, in force from time `at`, blended over `duration`
/// (`[live] transition`): a change pushed onto `changes` when `to` differs from where they
/// end. A change edited while the last one still blends starts when that one ends, so the
/// offset never jumps and the changes stay in time order, one after the other. Returns
/// whether a change was pushed.
pub fn retarget(
    initial: &[f64],
    changes: &mut Vec<OffsetChange>,
    to: &[f64],
    at: f64,
    duration: f64,
) -> bool {
    let end = changes
        .last()
        .map_or(f64::NEG_INFINITY, |c| c.at + c.duration);
    if final_offset(initial, changes) == to {
        return false;
    }
    changes.push(OffsetChange {
        at: at.max(end),
        duration,
        to: to.to_vec(),
    });
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_retarget_blends_from_where_the_offset_is_and_never_overlaps() {
        let mut changes = Vec::new();
        // the same offset: nothing to blend
        assert!(!retarget(&[1.0, 0.0], &mut changes, &[1.0, 0.0], 5.0, 2.0));
        assert!(retarget(&[1.0, 0.0], &mut changes, &[0.0, 1.0], 5.0, 2.0));
        assert_eq!(motion(&[1.0, 0.0], &changes, 5.0).p, [1.0, 0.0, 0.0]);
        assert_eq!(motion(&[1.0, 0.0], &changes, 7.0).p, [0.0, 1.0, 0.0]);
        // edited again at 6 s, mid-blend: it starts at 7 s, where the first one ends
        assert!(retarget(&[1.0, 0.0], &mut changes, &[2.0, 2.0], 6.0, 2.0));
        assert_eq!(changes[1].at, 7.0);
        assert_eq!(motion(&[1.0, 0.0], &changes, 7.0).p, [0.0, 1.0, 0.0]);
        assert_eq!(motion(&[1.0, 0.0], &changes, 9.0).p, [2.0, 2.0, 0.0]);
        assert_eq!(final_offset(&[1.0, 0.0], &changes), [2.0, 2.0]);
    }

    fn change(at: f64, duration: f64, to: &[f64]) -> OffsetChange {
        OffsetChange {
            at,
            duration,
            to: to.to_vec(),
        }
    }

    #[test]
    fn the_blend_starts_and_ends_at_rest_and_its_peaks_are_the_constants() {
        assert_eq!(blend(0.0), (0.0, 0.0, 0.0));
        assert_eq!(blend(1.0), (1.0, 0.0, 0.0));
        assert_eq!(blend(-3.0), blend(0.0));
        assert_eq!(blend(7.0), blend(1.0));
        let (s, ds, _) = blend(0.5);
        assert!((s - 0.5).abs() < 1e-15 && (ds - PEAK_SPEED).abs() < 1e-15);
        let at = 0.5 - 3f64.sqrt() / 6.0;
        assert!((blend(at).2 - PEAK_ACCEL).abs() < 1e-12);
        // and nothing on a fine grid is above them
        for k in 0..=10_000 {
            let (_, ds, dds) = blend(k as f64 / 10_000.0);
            assert!(ds <= PEAK_SPEED + 1e-12 && dds.abs() <= PEAK_ACCEL + 1e-12);
        }
    }

    #[test]
    fn the_derivatives_are_those_of_the_offset() {
        // central differences of p and v against v and a, through two changes
        let cs = [
            change(1.0, 2.0, &[1.0, -1.0]),
            change(4.0, 0.5, &[0.0, 2.0]),
        ];
        let h = 1e-6;
        // off the ends of the changes, where the jerk jumps and a difference quotient
        // of v is off by jerk * h / 2
        for k in 0..600 {
            let t = k as f64 * 0.01 + 0.005;
            let (m, lo, hi) = (
                motion(&[0.5, 0.5], &cs, t),
                motion(&[0.5, 0.5], &cs, t - h),
                motion(&[0.5, 0.5], &cs, t + h),
            );
            for r in 0..2 {
                assert!(
                    ((hi.p[r] - lo.p[r]) / (2.0 * h) - m.v[r]).abs() < 1e-5,
                    "v at {t}"
                );
                assert!(
                    ((hi.v[r] - lo.v[r]) / (2.0 * h) - m.a[r]).abs() < 1e-4,
                    "a at {t}"
                );
            }
        }
    }

    #[test]
    fn before_between_and_after_the_changes_the_offset_is_held() {
        let cs = [
            change(1.0, 2.0, &[1.0, -1.0]),
            change(4.0, 1.0, &[0.0, 2.0]),
        ];
        let at = |t| motion(&[0.5, 0.5], &cs, t);
        assert_eq!(at(0.0).p, [0.5, 0.5, 0.0]);
        assert_eq!(at(1.0).p, [0.5, 0.5, 0.0]);
        assert_eq!(at(2.0).p, [0.75, -0.25, 0.0]);
        assert_eq!(
            at(3.0),
            OffsetMotion {
                p: [1.0, -1.0, 0.0],
                ..Default::default()
            }
        );
        assert_eq!(at(3.9).p, [1.0, -1.0, 0.0]);
        assert_eq!(
            at(9.0),
            OffsetMotion {
                p: [0.0, 2.0, 0.0],
                ..Default::default()
            }
        );
        // no change: the file's offset, at rest
        assert_eq!(motion(&[0.2, 0.1], &[], 5.0).p, [0.2, 0.1, 0.0]);
    }
}
