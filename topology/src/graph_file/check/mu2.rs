//! `[static] mu2`: the coupling gain of eq. 5, `"auto"` or a number at least the bound of
//! Theorem 1, `1 / (2 lambda_min(L1))`. Only the static protocol has it.

use toml::Spanned;

use super::super::raw::{RawMu2, RawStatic};
use super::super::{Mu2, Protocol};
use super::Validator;
use crate::math::graph::Graph;

impl Validator<'_> {
    /// mu2 of the static protocol (Auto when not given).
    pub(in crate::graph_file) fn mu2(
        &mut self,
        raw: Option<&Spanned<RawStatic>>,
        protocol: Protocol,
        graph: &Graph,
    ) -> Mu2 {
        let Some(s) = raw else {
            return Mu2::Auto;
        };
        if protocol == Protocol::Adaptive {
            self.err(
                s.span(),
                "section [static] applies to protocol = \"static\" only: remove it for the adaptive protocol, which needs no global mu2",
            );
            return Mu2::Auto;
        }
        let Some(m) = &s.get_ref().mu2 else {
            return Mu2::Auto;
        };
        match m.get_ref() {
            RawMu2::Text(t) if t == "auto" => Mu2::Auto,
            RawMu2::Text(t) => {
                self.err(
                    m.span(),
                    format!("static.mu2 = {t:?} is not understood: write \"auto\" or a number"),
                );
                Mu2::Auto
            }
            RawMu2::Number(x) => {
                let x = *x;
                if !(x.is_finite() && x > 0.0) {
                    self.err(
                        m.span(),
                        format!(
                            "static.mu2 = {x} must be a finite number greater than 0, or \"auto\""
                        ),
                    );
                    return Mu2::Auto;
                }
                if let Some(min) = graph.mu2_auto() {
                    if x < min {
                        self.violation(
                            m.span(),
                            format!("static.mu2 = {x} is below 1 / (2 lambda_min(L1)) = {min:.6} (Theorem 1): use a number >= {min:.6}, or \"auto\""),
                        );
                    }
                }
                Mu2::Value(x)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{check, Said};
    use super::*;
    use crate::math::graph::Edge;

    #[derive(serde::Deserialize)]
    struct File {
        #[serde(rename = "static")]
        section: Spanned<RawStatic>,
    }

    /// 0 -> 1 -- 2: L1 = [[2, -1], [-1, 1]], lambda_min = (3 - sqrt 5) / 2, mu2 >= 1.309.
    fn mu2(value: &str, protocol: Protocol) -> Said<Mu2> {
        let g = Graph::new(
            2,
            [(0, 1), (1, 2), (2, 1)].map(|(from, to)| Edge { from, to }),
        );
        check(
            &format!("[static]\nmu2 = {value}\n"),
            false,
            |v, f: &File| v.mu2(Some(&f.section), protocol, &g),
        )
    }

    #[test]
    fn auto_or_a_number_above_the_bound() {
        assert_eq!(mu2("\"auto\"", Protocol::Static).out, Mu2::Auto);
        let s = mu2("2.0", Protocol::Static);
        assert!(s.errors.is_empty());
        assert_eq!(s.out, Mu2::Value(2.0));
        let s = mu2("1.0", Protocol::Static);
        assert!(
            s.errors()[0]
                .starts_with("2:7: static.mu2 = 1 is below 1 / (2 lambda_min(L1)) = 1.309017"),
            "{:?}",
            s.errors()
        );
        assert!(mu2("\"big\"", Protocol::Static).errors()[0].contains("write \"auto\" or a number"));
        assert!(mu2("-3.0", Protocol::Static).errors()[0].contains("greater than 0"));
    }

    #[test]
    fn the_adaptive_protocol_has_no_static_section() {
        let s = mu2("2.0", Protocol::Adaptive);
        assert_eq!(s.errors.len(), 1);
        assert!(s.errors()[0]
            .starts_with("1:1: section [static] applies to protocol = \"static\" only"));
    }
}
