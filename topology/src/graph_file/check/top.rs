//! The top level of the file: name, protocol, model, dim, epsilon, the clock and the mode.

use super::super::raw::RawFile;
use super::super::{Mode, Model, Protocol, Recording, MAX_DT, MAX_NAME, MIN_DT};
use super::Validator;

/// The validated top-level keys.
pub(in crate::graph_file) struct Top {
    pub(in crate::graph_file) name: String,
    pub(in crate::graph_file) protocol: Protocol,
    pub(in crate::graph_file) model: Model,
    pub(in crate::graph_file) dim: usize,
    pub(in crate::graph_file) epsilon: f64,
    pub(in crate::graph_file) dt: f64,
    pub(in crate::graph_file) duration: f64,
    pub(in crate::graph_file) record_every: u64,
    pub(in crate::graph_file) mode: Mode,
    pub(in crate::graph_file) record: Vec<Recording>,
}

impl Top {
    /// Velocity components of one agent's state: none for a single integrator.
    pub(in crate::graph_file) fn vel_dim(&self) -> usize {
        if self.model.has_velocity() {
            self.dim
        } else {
            0
        }
    }
}

impl Validator<'_> {
    /// The top level. `None` when `dim` is unusable, since every vector check needs it.
    pub(in crate::graph_file) fn top(&mut self, raw: &RawFile) -> Option<Top> {
        let name = raw.name.get_ref().clone();
        if name.is_empty()
            || name.len() > MAX_NAME
            || !name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        {
            self.err(
                raw.name.span(),
                format!("name = {name:?} must be 1 to {MAX_NAME} characters of [a-z0-9-] (it names the swarm's shared-memory services), e.g. \"my-swarm\""),
            );
        }
        let protocol = *raw.protocol.get_ref();
        let model = raw
            .model
            .as_ref()
            .map_or(Model::DoubleIntegrator, |m| *m.get_ref());
        let dim_raw = *raw.dim.get_ref();
        let dim = if dim_raw == 2 || dim_raw == 3 {
            dim_raw as usize
        } else {
            self.err(
                raw.dim.span(),
                format!("dim = {dim_raw} is not supported: use 2 (planar) or 3 (with height)"),
            );
            return None;
        };
        let epsilon = *raw.epsilon.get_ref();
        if !(epsilon.is_finite() && epsilon > 0.0 && epsilon <= 1.0) {
            self.err(
                raw.epsilon.span(),
                format!("epsilon = {epsilon} must be in (0, 1] (the low-gain parameter of eq. 3); the paper uses 0.001 and 0.01"),
            );
        }
        let dt = self.positive(&raw.dt, "dt");
        let duration = self.positive(&raw.duration, "duration");
        let (dt_pos, duration_pos) = (
            dt.is_finite() && dt > 0.0,
            duration.is_finite() && duration > 0.0,
        );
        // a dt refused as longer than the run gets no second message; a duration is
        // bounded by its 1e9 ticks of at most MAX_DT each
        let mut dt_told = false;
        if dt_pos && duration_pos {
            if dt > duration {
                self.err(
                    raw.dt.span(),
                    format!("dt = {dt} is longer than duration = {duration}: make dt smaller"),
                );
                dt_told = true;
            } else if duration / dt > 1e9 {
                self.err(raw.duration.span(), format!("duration / dt = {:.3e} ticks is more than 1e9: shorten duration or lengthen dt", duration / dt));
            }
        }
        if dt_pos && !dt_told && !(MIN_DT..=MAX_DT).contains(&dt) {
            self.err(
                raw.dt.span(),
                format!("dt = {dt} s must be from {MIN_DT} s to {MAX_DT} s (one plant step): the paper's cases use 0.001"),
            );
        }
        let record_every = match &raw.record_every {
            Some(r) if *r.get_ref() >= 1 => *r.get_ref() as u64,
            Some(r) => {
                self.err(
                    r.span(),
                    format!(
                        "record_every = {} must be a whole number of ticks, at least 1",
                        r.get_ref()
                    ),
                );
                1
            }
            None => 10,
        };
        let mode = match raw.mode.as_ref().map(|m| (m.get_ref().as_str(), m.span())) {
            None | Some(("lockstep", _)) => Mode::Lockstep,
            Some(("realtime", _)) => Mode::Realtime,
            Some((other, span)) => {
                self.err(span, format!("mode = {other:?} is not a mode: use \"lockstep\" (deterministic simulation, the default) or \"realtime\" (against the wall clock)"));
                Mode::Lockstep
            }
        };
        let mut record = Vec::new();
        for r in raw.record.iter().flatten() {
            let kind = match r.get_ref().as_str() {
                "rrd" => Recording::Rrd,
                "mcap" => Recording::Mcap,
                other => {
                    self.err(r.span(), format!("record = [..., {other:?}, ...]: {other:?} is no recording: use \"rrd\" (run.rrd for Rerun) and/or \"mcap\" (run.mcap, a ROS 2 bag)"));
                    continue;
                }
            };
            if record.contains(&kind) {
                self.err(
                    r.span(),
                    format!("record lists \"{kind}\" twice: name each recording once"),
                );
                continue;
            }
            record.push(kind);
        }
        Some(Top {
            name,
            protocol,
            model,
            dim,
            epsilon,
            dt,
            duration,
            record_every,
            mode,
            record,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::check;
    use super::*;

    const OK: &str = "name = \"a-1\"\nprotocol = \"adaptive\"\ndim = 2\nepsilon = 0.01\ndt = 0.001\nduration = 1.0\n";

    /// The top level of `extra` over a minimal file; the other sections are irrelevant
    /// here, so they are given as empty tables the raw file accepts.
    fn top(text: &str) -> super::super::testing::Said<Option<Top>> {
        let full = format!("{text}[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n[followers]\ninput_bound = 3.0\n[graph]\nedges = []\n");
        check(&full, false, |v, raw: &RawFile| v.top(raw))
    }

    #[test]
    fn record_names_rrd_and_mcap_once_each() {
        let t = top(&format!("{OK}record = [\"mcap\", \"rrd\"]\n"));
        assert!(t.errors().is_empty(), "{:?}", t.errors());
        assert_eq!(t.out.unwrap().record, vec![Recording::Mcap, Recording::Rrd]);
        let t = top(&format!("{OK}record = [\"rrd\", \"bag\", \"rrd\"]\n"));
        let e = t.errors();
        assert_eq!(e.len(), 2, "{e:?}");
        assert!(
            e[0].starts_with("7:18: record = [..., \"bag\", ...]"),
            "{e:?}"
        );
        assert!(
            e[1].starts_with("7:25: record lists \"rrd\" twice"),
            "{e:?}"
        );
        assert!(top(OK).out.unwrap().record.is_empty());
    }

    #[test]
    fn a_plain_top_level_gets_the_defaults() {
        let s = top(OK);
        assert!(s.errors.is_empty(), "{:?}", s.errors());
        let t = s.out.unwrap();
        assert_eq!(t.model, Model::DoubleIntegrator);
        assert_eq!((t.record_every, t.mode), (10, Mode::Lockstep));
        assert_eq!(t.vel_dim(), 2);
    }

    #[test]
    fn every_bad_key_is_reported_at_its_line() {
        let s = top(&OK
            .replace("a-1", "A b")
            .replace("epsilon = 0.01", "epsilon = 2.0")
            .replace("dt = 0.001", "dt = 5.0")
            .replace(
                "duration = 1.0",
                "duration = 1.0\nrecord_every = 0\nmode = \"fast\"",
            ));
        let e = s.errors();
        assert!(
            e[0].starts_with("1:8: name = \"A b\" must be 1 to 40"),
            "{e:?}"
        );
        assert!(
            e[1].starts_with("4:11: epsilon = 2 must be in (0, 1]"),
            "{e:?}"
        );
        assert!(
            e[2].starts_with("5:6: dt = 5 is longer than duration"),
            "{e:?}"
        );
        assert!(e[3].starts_with("7:16: record_every = 0"), "{e:?}");
        assert!(
            e[4].starts_with("8:8: mode = \"fast\" is not a mode"),
            "{e:?}"
        );
        assert_eq!(e.len(), 5);
    }

    #[test]
    fn an_unsupported_dim_stops_the_check_and_realtime_is_a_mode() {
        let s = top(&OK.replace("dim = 2", "dim = 4"));
        assert!(s.out.is_none());
        assert_eq!(
            s.errors(),
            vec!["3:7: dim = 4 is not supported: use 2 (planar) or 3 (with height)"]
        );
        let s = top(&format!(
            "{OK}mode = \"realtime\"\nmodel = \"single-integrator\"\n"
        ));
        let t = s.out.unwrap();
        assert_eq!((t.mode, t.vel_dim()), (Mode::Realtime, 0));
        let s = top(&OK
            .replace("duration = 1.0", "duration = 1e7\n")
            .replace("dt = 0.001", "dt = 1e-3"));
        assert!(
            s.errors()[0].contains("is more than 1e9"),
            "{:?}",
            s.errors()
        );
    }

    #[test]
    fn dt_is_bounded_above_and_below() {
        let s = top(&OK
            .replace("dt = 0.001", "dt = 1e20")
            .replace("duration = 1.0", "duration = 1e21"));
        let e = s.errors();
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(
            e[0].starts_with("5:6: dt = 100000000000000000000 s must be from 0.000001 s to 1 s"),
            "{e:?}"
        );
        let s = top(&OK.replace("dt = 0.001", "dt = 1e-9"));
        assert!(
            s.errors()[0].starts_with("5:6: dt = 0.000000001 s must be from"),
            "{:?}",
            s.errors()
        );
    }
}
