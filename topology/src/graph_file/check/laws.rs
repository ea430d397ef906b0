//! `[laws]` and `[disturbance]`: the settings beyond the paper's ideal law (docs/spec.md
//! "Beyond the paper"). Every default is the paper's law, so a file
//! without these tables flies exactly as before.

use super::super::raw::{RawDisturbance, RawLaws};
use super::super::{tick_time, Disturbance, FaultPolicy, Laws, MAX_LINK_DELAY};
use super::Validator;

/// How close `control_period / dt` must be to an integer: a period written in decimals
/// (0.01 with dt = 0.001) is 10.000000000000002 periods in binary.
const MULTIPLE_TOLERANCE: f64 = 1e-9;

impl Validator<'_> {
    /// The law settings; a control period must be a whole number of plant steps, and
    /// shorter than the neighbour timeout (a follower that commands every period also
    /// publishes only that often in real time, and must not look silent).
    /// `[live] transition`: positive, finite, at least one tick and at most
    /// [`MAX_TRANSITION`](crate::graph_file::MAX_TRANSITION).
    pub(in crate::graph_file) fn live(
        &mut self,
        raw: Option<&super::super::raw::RawLive>,
        dt: f64,
    ) -> crate::graph_file::Live {
        let transition = raw.and_then(|l| l.transition.as_ref()).map(|t| {
            let x = self.positive(t, "live.transition");
            if x.is_finite() && (x > crate::graph_file::MAX_TRANSITION || x < dt) {
                self.err(
                    t.span(),
                    format!("live.transition = {x} s must be between one tick (dt = {dt} s) and {} s: how long a live edit's offsets take to blend to the new ones, such as 4.0", crate::graph_file::MAX_TRANSITION),
                );
            }
            x
        });
        crate::graph_file::Live { transition }
    }

    pub(in crate::graph_file) fn laws(
        &mut self,
        raw: Option<&RawLaws>,
        dt: f64,
        faults: &FaultPolicy,
    ) -> Laws {
        let mut laws = Laws::paper(dt);
        let Some(l) = raw else {
            return laws;
        };
        if let Some(d) = &l.boundary_layer {
            let x = *d.get_ref();
            if x.is_finite() && x >= 0.0 {
                laws.boundary_layer = x;
            } else {
                self.err(
                    d.span(),
                    format!("laws.boundary_layer = {x} must be 0 (the paper's law) or a positive width delta of the layer, such as 0.01"),
                );
            }
        }
        if let Some(c) = &l.control_period {
            let x = *c.get_ref();
            let m = (x / dt).round();
            if !(x.is_finite() && x > 0.0 && m >= 1.0) {
                self.err(
                    c.span(),
                    format!("laws.control_period = {x} must be a positive multiple of dt = {dt} s, such as {}", 10.0 * dt),
                );
            } else if (x / dt - m).abs() > MULTIPLE_TOLERANCE * m {
                self.err(
                    c.span(),
                    {
                        let below = ((x / dt).floor() as u64).max(1);
                        format!(
                            "laws.control_period = {x} s is not a whole number of plant steps dt = {dt} s: use {} or {}",
                            tick_time(below, dt),
                            tick_time(below + 1, dt)
                        )
                    },
                );
            } else if x >= faults.neighbour_timeout {
                self.err(
                    c.span(),
                    format!(
                        "laws.control_period = {x} s must be shorter than faults.neighbour_timeout = {} s, or every neighbour looks silent between two commands: shorten the period or raise the timeout",
                        faults.neighbour_timeout
                    ),
                );
            } else {
                laws.control_ticks = m as u64;
                laws.control_period = x;
            }
        }
        laws
    }

    /// The disturbance settings: a delay of whole ticks, at most [`MAX_LINK_DELAY`].
    pub(in crate::graph_file) fn disturbance(
        &mut self,
        raw: Option<&RawDisturbance>,
        dt: f64,
    ) -> Disturbance {
        let mut out = Disturbance::default();
        let Some(d) = raw else {
            return out;
        };
        if let Some(l) = &d.link_delay {
            let x = *l.get_ref();
            let longest = (MAX_LINK_DELAY / dt).floor() as i64;
            if x < 0 {
                self.err(
                    l.span(),
                    format!("disturbance.link_delay = {x} must be 0 or more ticks (0: no delay)"),
                );
            } else if x > longest {
                self.err(
                    l.span(),
                    format!(
                        "disturbance.link_delay = {x} ticks is {} s, longer than {MAX_LINK_DELAY} s: at dt = {dt} s give at most {longest} ticks",
                        x as f64 * dt
                    ),
                );
            } else {
                out.link_delay = x as u64;
            }
        }
        if let Some(n) = &d.position_noise {
            let x = *n.get_ref();
            if x.is_finite() && x >= 0.0 {
                out.position_noise = x;
            } else {
                self.err(
                    n.span(),
                    format!("disturbance.position_noise = {x} must be 0 (none) or a positive standard deviation in m, such as 0.01"),
                );
            }
        }
        if let Some(s) = &d.seed {
            let x = *s.get_ref();
            if x < 0 {
                self.err(
                    s.span(),
                    format!("disturbance.seed = {x} must be 0 or a positive integer"),
                );
            } else {
                out.seed = x as u64;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::check;
    use super::*;

    fn laws(text: &str) -> super::super::testing::Said<Laws> {
        check(text, false, |v, raw: &RawLaws| {
            v.laws(Some(raw), 0.001, &FaultPolicy::default())
        })
    }

    fn disturbance(text: &str) -> super::super::testing::Said<Disturbance> {
        check(text, false, |v, raw: &RawDisturbance| {
            v.disturbance(Some(raw), 0.001)
        })
    }

    #[test]
    fn a_transition_is_a_positive_time_of_at_least_a_tick() {
        let live = |text: &str| {
            check(text, false, |v, raw: &super::super::super::raw::RawLive| {
                v.live(Some(raw), 0.001)
            })
        };
        assert_eq!(live("transition = 4.0").out.transition, Some(4.0));
        assert_eq!(live("").out.transition, None);
        for (bad, says) in [
            (
                "transition = 0.0",
                "1:14: live.transition = 0 must be a finite number greater than 0",
            ),
            (
                "transition = -3.0",
                "must be a finite number greater than 0",
            ),
            (
                "transition = 0.0001",
                "must be between one tick (dt = 0.001 s) and 600 s",
            ),
            ("transition = 900.0", "must be between one tick"),
        ] {
            let e = live(bad).errors().join("\n");
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn no_tables_are_the_paper_law() {
        let s = check("", false, |v, _: &toml::Table| {
            (
                v.laws(None, 0.001, &FaultPolicy::default()),
                v.disturbance(None, 0.001),
            )
        });
        assert_eq!(s.out.0, Laws::paper(0.001));
        assert_eq!(s.out.0.control_ticks, 1);
        assert_eq!(s.out.1, Disturbance::default());
    }

    #[test]
    fn a_decimal_control_period_is_a_whole_number_of_ticks() {
        let s = laws("control_period = 0.01\nboundary_layer = 0.05\n");
        assert!(s.errors.is_empty(), "{:?}", s.errors());
        assert_eq!(s.out.control_ticks, 10);
        assert_eq!(s.out.boundary_layer, 0.05);
        assert!(s.out.computes_at(20) && !s.out.computes_at(21));
    }

    #[test]
    fn bad_laws_point_at_their_value() {
        let s = laws("control_period = 0.0025\n");
        assert!(
            s.errors()[0].starts_with("1:18: laws.control_period = 0.0025 s is not a whole number"),
            "{:?}",
            s.errors()
        );
        assert!(
            s.errors()[0].ends_with("use 0.002 or 0.003"),
            "{:?}",
            s.errors()
        );
        for bad in ["0.0", "-0.01", "0.0001"] {
            let s = laws(&format!("control_period = {bad}\n"));
            assert!(
                s.errors()[0].starts_with("1:18: laws.control_period"),
                "{:?}",
                s.errors()
            );
        }
        let s = laws("control_period = 0.5\n");
        assert!(s.errors()[0].contains("shorter than faults.neighbour_timeout"));
        let s = laws("boundary_layer = -0.1\n");
        assert!(s.errors()[0].starts_with("1:18: laws.boundary_layer = -0.1 must be 0"));
    }

    #[test]
    fn delays_are_whole_ticks_up_to_a_second() {
        let s = disturbance("link_delay = 20\nposition_noise = 0.01\nseed = 7\n");
        assert!(s.errors.is_empty());
        assert_eq!(s.out.link_delay, 20);
        assert_eq!(s.out.source_tick(5), 0);
        assert_eq!(s.out.source_tick(25), 5);
        let s = disturbance("link_delay = -1\n");
        assert!(s.errors()[0].starts_with("1:14: disturbance.link_delay = -1 must be 0"));
        let s = disturbance("link_delay = 1001\n");
        assert!(
            s.errors()[0].contains("at most 1000 ticks"),
            "{:?}",
            s.errors()
        );
        let s = disturbance("position_noise = -0.1\n");
        assert!(s.errors()[0].starts_with("1:18: disturbance.position_noise"));
    }
}
