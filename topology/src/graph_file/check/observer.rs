//! `[observer]`: the constants of the finite-time observer of the leader's bound (eq. 4).

use toml::Spanned;

use super::super::raw::RawObserver;
use super::super::OddRatio;
use super::Validator;

/// The validated observer constants.
pub(in crate::graph_file) struct Observer {
    pub(in crate::graph_file) mu1: f64,
    pub(in crate::graph_file) rho: OddRatio,
    pub(in crate::graph_file) seed: u64,
}

/// `"p/q"` as integers, or None when it is not of that form.
fn parse_odd_ratio(s: &str) -> Option<OddRatio> {
    let (a, b) = s.split_once('/')?;
    Some(OddRatio {
        num: a.trim().parse().ok()?,
        den: b.trim().parse().ok()?,
    })
}

impl Validator<'_> {
    /// mu1 > 0, rho a ratio of odd integers in (1/2, 1) (so that its power of a negative
    /// number stays real), a non-negative seed; the paper's values by default.
    pub(in crate::graph_file) fn observer(
        &mut self,
        raw: Option<&Spanned<RawObserver>>,
    ) -> Observer {
        let mut out = Observer {
            mu1: 1.0,
            rho: OddRatio { num: 5, den: 7 },
            seed: 0,
        };
        let Some(obs) = raw else {
            return out;
        };
        let obs = obs.get_ref();
        if let Some(m) = &obs.mu1 {
            out.mu1 = self.positive(m, "observer.mu1");
        }
        if let Some(r) = &obs.rho {
            match parse_odd_ratio(r.get_ref()) {
                Some(q)
                    if q.num % 2 == 1 && q.den % 2 == 1 && 2 * q.num > q.den && q.num < q.den =>
                {
                    out.rho = q
                }
                _ => self.err(
                    r.span(),
                    format!(
                        "observer.rho = {:?} must be a ratio of odd integers strictly between 1/2 and 1, written as a string such as \"5/7\" or \"3/5\"",
                        r.get_ref()
                    ),
                ),
            }
        }
        if let Some(s) = &obs.seed {
            if *s.get_ref() < 0 {
                self.err(s.span(), "observer.seed must be a non-negative integer");
            } else {
                out.seed = *s.get_ref() as u64;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::check;
    use super::*;

    #[derive(serde::Deserialize)]
    struct File {
        observer: Spanned<RawObserver>,
    }

    fn observer(text: &str) -> super::super::testing::Said<Observer> {
        check(&format!("[observer]\n{text}"), false, |v, f: &File| {
            v.observer(Some(&f.observer))
        })
    }

    #[test]
    fn the_paper_values_by_default() {
        let s = check("", false, |v, _: &toml::Table| v.observer(None));
        assert_eq!(
            (s.out.mu1, s.out.rho, s.out.seed),
            (1.0, OddRatio { num: 5, den: 7 }, 0)
        );
        let s = observer("mu1 = 2.0\nrho = \"3/5\"\nseed = 9\n");
        assert!(s.errors.is_empty());
        assert_eq!(
            (s.out.mu1, s.out.rho, s.out.seed),
            (2.0, OddRatio { num: 3, den: 5 }, 9)
        );
    }

    #[test]
    fn rho_must_be_an_odd_ratio_between_a_half_and_one() {
        for bad in ["4/7", "3/7", "7/5", "1/3", "x", "5/0"] {
            let s = observer(&format!("rho = \"{bad}\"\n"));
            assert_eq!(s.errors.len(), 1, "{bad}");
            assert!(
                s.errors()[0].starts_with("2:7: observer.rho"),
                "{:?}",
                s.errors()
            );
        }
        let s = observer("seed = -1\nmu1 = 0.0\n");
        assert_eq!(s.errors.len(), 2, "{:?}", s.errors());
    }
}
