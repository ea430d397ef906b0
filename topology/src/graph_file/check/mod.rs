//! The checks of the graph file, one validator per section. Each collects every problem it
//! finds as a [`Diagnostic`] pointing at the line to change, so that a user fixes a file
//! in one pass instead of one error per run; [`Validator::validate`] strings them together
//! in the order in which later sections depend on earlier ones (dim before vectors, the
//! number of followers before edges, the graph before mu2).

mod crazyflie;
mod edges;
mod faults;
mod fleet;
mod followers;
mod formation;
mod hosts;
mod laws;
mod leader;
mod mavlink;
mod mu2;
mod observer;
mod safety;
mod top;
mod vehicle;

use std::ops::Range;

use toml::Spanned;

use super::raw::RawFile;
use super::{Diagnostic, LeaderSpec, Source, Swarm};

/// Collects the diagnostics of one file.
pub(super) struct Validator<'a> {
    pub(super) src: Source<'a>,
    pub(super) errors: Vec<Diagnostic>,
    pub(super) warnings: Vec<Diagnostic>,
    /// `allow_violations`: the theorems' assumptions become warnings
    pub(super) allow: bool,
}

impl<'a> Validator<'a> {
    /// A validator over `src`.
    pub(super) fn new(src: Source<'a>, allow: bool) -> Self {
        Self {
            src,
            errors: Vec::new(),
            warnings: Vec::new(),
            allow,
        }
    }

    fn err(&mut self, span: Range<usize>, msg: impl Into<String>) {
        let d = self.src.diag(span, msg);
        self.errors.push(d);
    }

    fn warn(&mut self, span: Range<usize>, msg: impl Into<String>) {
        let d = self.src.diag(span, msg);
        self.warnings.push(d);
    }

    /// An assumption of the theorems: an error, or a loud warning with allow_violations.
    fn violation(&mut self, span: Range<usize>, msg: String) {
        if self.allow {
            self.warn(
                span,
                format!("{msg} [allowed by allow_violations = true: the paper's theorems do not cover this run]"),
            );
        } else {
            self.err(
                span,
                format!(
                    "{msg} (set allow_violations = true at the top of the file to run it anyway)"
                ),
            );
        }
    }

    fn positive(&mut self, v: &Spanned<f64>, what: &str) -> f64 {
        let x = *v.get_ref();
        if !(x.is_finite() && x > 0.0) {
            self.err(
                v.span(),
                format!("{what} = {x} must be a finite number greater than 0"),
            );
        }
        x
    }

    fn vector(&mut self, v: &Spanned<Vec<f64>>, dim: usize, what: &str) -> Vec<f64> {
        let x = v.get_ref().clone();
        if x.len() != dim {
            self.err(
                v.span(),
                format!(
                    "{what} has {} component(s) but dim = {dim}: give exactly {dim} numbers",
                    x.len()
                ),
            );
        } else if let Some(bad) = x.iter().find(|c| !c.is_finite()) {
            self.err(
                v.span(),
                format!("{what} contains {bad}: every number must be finite"),
            );
        }
        x
    }

    fn optional_vector(
        &mut self,
        v: &Option<Spanned<Vec<f64>>>,
        dim: usize,
        what: &str,
    ) -> Vec<f64> {
        match v {
            Some(v) => self.vector(v, dim, what),
            None => vec![0.0; dim],
        }
    }

    /// Every section in turn; `None` when the file has errors (they are in `errors`).
    pub(super) fn validate(&mut self, raw: RawFile) -> Option<Swarm> {
        let top = self.top(&raw)?;
        let faults = self.faults(raw.faults.as_ref());
        let realtime = self.realtime(raw.realtime.as_ref());
        let laws = self.laws(raw.laws.as_ref(), top.dt, &faults);
        let live = self.live(raw.live.as_ref(), top.dt);
        let disturbance = self.disturbance(raw.disturbance.as_ref(), top.dt);
        let safety = raw.safety.as_ref().map(|s| self.safety(s));
        let observer = self.observer(raw.observer.as_ref());
        let (gamma, delta) = self.bounds(&raw);
        let leader = raw.leader.get_ref();
        let (p, v) = self.initial_state(&leader.p, &leader.v, &top, "leader.");
        let input = match &leader.input {
            None => super::LeaderInput::Zero,
            Some(i) => self.leader_input(i, top.dim, gamma),
        };
        let (mut followers, id_spans) = self.followers(&raw, &top, observer.seed)?;
        self.formation(&raw.formation, &mut followers, &top, gamma, delta);
        if let (Some(r), Some(s)) = (&raw.safety, &safety) {
            self.safety_fits(r, s, top.model, (delta, gamma), &laws, &v, &followers);
        }
        let n = raw.follower.len();
        let graph = self.edges(&raw.graph, n, top.protocol, &id_spans, followers.len() == n);
        let mu2 = self.mu2(raw.static_section.as_ref(), top.protocol, &graph);
        let vehicle = if followers.len() == n {
            self.vehicle(&raw, &top, gamma, delta)
        } else {
            None
        };
        let hosts = if followers.len() == n {
            self.hosts(&raw)
        } else {
            None
        };
        let (mavlink, crazyflie) = if followers.len() == n {
            self.vehicles(&raw, &top, &followers)
        } else {
            (None, None)
        };
        if !self.errors.is_empty() || followers.len() != n {
            return None;
        }
        Some(Swarm {
            path: self.src.path.to_path_buf(),
            source: self.src.text.to_string(),
            name: top.name,
            protocol: top.protocol,
            model: top.model,
            dim: top.dim,
            epsilon: top.epsilon,
            dt: top.dt,
            duration: top.duration,
            record_every: top.record_every,
            allow_violations: self.allow,
            mode: top.mode,
            record: top.record,
            faults,
            realtime,
            laws,
            live,
            disturbance,
            safety,
            mu1: observer.mu1,
            rho: observer.rho,
            seed: observer.seed,
            mu2,
            delta,
            leader: LeaderSpec { gamma, p, v, input },
            followers,
            graph,
            warnings: Vec::new(),
            hosts,
            vehicle,
            mavlink,
            crazyflie,
        })
    }
}

#[cfg(test)]
pub(super) mod testing {
    //! Runs one validator over a snippet of TOML, as its unit tests do.

    use std::path::Path;

    use serde::de::DeserializeOwned;

    use super::super::{Diagnostic, Source};
    use super::Validator;

    /// What a validator said about a snippet: its result, errors and warnings.
    pub(crate) struct Said<R> {
        pub(crate) out: R,
        pub(crate) errors: Vec<Diagnostic>,
        pub(crate) warnings: Vec<Diagnostic>,
    }

    impl<R> Said<R> {
        /// The error messages as `line:col: message`.
        pub(crate) fn errors(&self) -> Vec<String> {
            self.errors
                .iter()
                .map(|d| format!("{}:{}: {}", d.line, d.col, d.message))
                .collect()
        }
    }

    /// Parses `text` as `T` and runs `f` on it with a validator over the same text.
    pub(crate) fn check<T: DeserializeOwned, R>(
        text: &str,
        allow: bool,
        f: impl FnOnce(&mut Validator<'_>, &T) -> R,
    ) -> Said<R> {
        let raw: T = toml::from_str(text).unwrap_or_else(|e| panic!("snippet: {e}"));
        let mut v = Validator::new(
            Source {
                text,
                path: Path::new("t.toml"),
            },
            allow,
        );
        let out = f(&mut v, &raw);
        Said {
            out,
            errors: v.errors,
            warnings: v.warnings,
        }
    }
}
