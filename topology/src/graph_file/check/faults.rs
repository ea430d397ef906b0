//! `[faults]`: what the swarm does when processes die or go silent; `[realtime]`: how real
//! time is flown.

use super::super::raw::{RawAuto, RawFaults, RawRealtime};
use super::super::{FaultPolicy, ParentWait, RealtimePolicy, MAX_TIMEOUT};
use super::Validator;

impl Validator<'_> {
    /// The policies, defaults for what the file leaves out. The two timeouts must be
    /// ordered: an agent waiting out a dead neighbour must not look silent to the plant.
    pub(in crate::graph_file) fn faults(&mut self, raw: Option<&RawFaults>) -> FaultPolicy {
        let mut faults = FaultPolicy::default();
        let Some(f) = raw else {
            return faults;
        };
        if let Some(d) = f.dead_follower {
            faults.dead_follower = d;
        }
        if let Some(s) = f.silent_neighbour {
            faults.silent_neighbour = s;
        }
        if let Some(t) = &f.neighbour_timeout {
            faults.neighbour_timeout = self.timeout(t, "faults.neighbour_timeout");
        }
        if let Some(t) = &f.command_timeout {
            faults.command_timeout = self.timeout(t, "faults.command_timeout");
        }
        if faults.command_timeout <= faults.neighbour_timeout {
            let span = f
                .command_timeout
                .as_ref()
                .or(f.neighbour_timeout.as_ref())
                .map(|t| t.span())
                .unwrap_or(0..0);
            self.err(
                span,
                format!(
                    "faults.command_timeout = {} s must be longer than faults.neighbour_timeout = {} s: the plant would take an agent that waits out a dead neighbour for a silent one; raise command_timeout (twice neighbour_timeout is a good choice)",
                    faults.command_timeout, faults.neighbour_timeout
                ),
            );
        }
        faults
    }
}

impl Validator<'_> {
    /// A timeout in seconds: positive and at most [`MAX_TIMEOUT`], since it becomes a
    /// `Duration` every process waits with.
    fn timeout(&mut self, t: &toml::Spanned<f64>, what: &str) -> f64 {
        let x = self.positive(t, what);
        if x.is_finite() && x > MAX_TIMEOUT {
            self.err(
                t.span(),
                format!("{what} = {x} s is longer than {MAX_TIMEOUT} s (an hour): a process silent that long is gone; give seconds such as 1.0"),
            );
        }
        x
    }
}

impl Validator<'_> {
    /// The real-time policy, defaults for what the file leaves out.
    pub(in crate::graph_file) fn realtime(&mut self, raw: Option<&RawRealtime>) -> RealtimePolicy {
        let mut out = RealtimePolicy::default();
        let Some(w) = raw.and_then(|r| r.parent_wait.as_ref()) else {
            return out;
        };
        match w.get_ref() {
            RawAuto::Text(t) if t == "auto" => {}
            RawAuto::Number(f) if f.is_finite() && (0.0..=0.9).contains(f) => {
                out.parent_wait = ParentWait::Fraction(*f);
            }
            RawAuto::Text(t) => self.err(
                w.span(),
                format!("realtime.parent_wait = {t:?} is not understood: write \"auto\" or a fraction of the period from 0 to 0.9"),
            ),
            RawAuto::Number(f) => self.err(
                w.span(),
                format!("realtime.parent_wait = {f} must be a fraction of the period from 0 (never wait) to 0.9, or \"auto\""),
            ),
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::check;
    use super::*;
    use crate::{DeadFollower, SilentNeighbour};

    #[test]
    fn no_section_is_the_defaults_and_a_partial_one_keeps_the_rest() {
        let s = check("", false, |v, _: &toml::Table| v.faults(None));
        assert_eq!(s.out, FaultPolicy::default());
        let s = check(
            "dead_follower = \"zero\"\nsilent_neighbour = \"hold\"\n",
            false,
            |v, raw: &RawFaults| v.faults(Some(raw)),
        );
        assert!(s.errors.is_empty());
        assert_eq!(s.out.dead_follower, DeadFollower::Zero);
        assert_eq!(s.out.silent_neighbour, SilentNeighbour::Hold);
        assert_eq!(s.out.command_timeout, 2.0);
    }

    #[test]
    fn the_parent_wait_is_auto_or_a_fraction() {
        let s = check("", false, |v, _: &toml::Table| v.realtime(None));
        assert_eq!(s.out.parent_wait, ParentWait::Auto);
        assert_eq!(s.out.parent_wait_seconds(0.005), 0.0025);
        assert_eq!(s.out.parent_wait_seconds(0.001), 0.0);
        let s = check("parent_wait = 0.25\n", false, |v, raw: &RawRealtime| {
            v.realtime(Some(raw))
        });
        assert_eq!(s.out.parent_wait_seconds(0.001), 0.00025);
        for bad in ["1.5", "-0.1", "\"always\""] {
            let s = check(
                &format!("parent_wait = {bad}\n"),
                false,
                |v, raw: &RawRealtime| v.realtime(Some(raw)),
            );
            assert!(
                s.errors()[0].starts_with("1:15: realtime.parent_wait"),
                "{:?}",
                s.errors()
            );
        }
    }

    #[test]
    fn timeouts_must_be_positive_and_ordered() {
        let s = check(
            "neighbour_timeout = 3.0\ncommand_timeout = 1.0\n",
            false,
            |v, raw: &RawFaults| v.faults(Some(raw)),
        );
        assert_eq!(s.errors.len(), 1);
        assert!(s.errors()[0].starts_with("2:19: faults.command_timeout = 1 s must be longer"));
        let s = check("neighbour_timeout = -1.0\n", false, |v, raw: &RawFaults| {
            v.faults(Some(raw))
        });
        assert!(s.errors()[0].starts_with("1:21: faults.neighbour_timeout = -1 must be"));
        // finite but no Duration: refused here, before any process converts it
        let s = check(
            "command_timeout = 1e20
",
            false,
            |v, raw: &RawFaults| v.faults(Some(raw)),
        );
        assert_eq!(s.errors.len(), 1, "{:?}", s.errors());
        assert!(s.errors()[0].starts_with(
            "1:19: faults.command_timeout = 100000000000000000000 s is longer than 3600 s"
        ));
    }

    #[test]
    fn the_timeouts_become_durations_that_cannot_panic() {
        let mut f = FaultPolicy::default();
        assert_eq!(f.command_wait(), std::time::Duration::from_secs(2));
        f.command_timeout = 1e20;
        f.neighbour_timeout = f64::NAN;
        assert_eq!(f.command_wait(), std::time::Duration::MAX);
        assert_eq!(f.neighbour_wait(), std::time::Duration::ZERO);
    }
}
