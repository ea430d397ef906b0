//! `[faults]`: what the swarm does when processes die or go silent.

use super::super::raw::RawFaults;
use super::super::FaultPolicy;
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
            faults.neighbour_timeout = self.positive(t, "faults.neighbour_timeout");
        }
        if let Some(t) = &f.command_timeout {
            faults.command_timeout = self.positive(t, "faults.command_timeout");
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
    }
}
