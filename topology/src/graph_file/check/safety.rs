//! `[safety]`: the vehicles' keep-out radius, for the conflicts every run records.

use toml::Spanned;

use super::super::raw::RawSafety;
use super::super::{Safety, MAX_SAFETY_RADIUS};
use super::Validator;

impl Validator<'_> {
    /// The keep-out radius: positive, finite, at most [`MAX_SAFETY_RADIUS`].
    pub(in crate::graph_file) fn safety(&mut self, raw: &Spanned<RawSafety>) -> Safety {
        let r = &raw.get_ref().radius;
        let radius = self.positive(r, "safety.radius");
        if radius.is_finite() && radius > MAX_SAFETY_RADIUS {
            self.err(
                r.span(),
                format!("safety.radius = {radius} m is larger than {MAX_SAFETY_RADIUS} m: give the vehicle's keep-out radius in metres, such as 0.15 for a Crazyflie"),
            );
        }
        Safety { radius }
    }
}

#[cfg(test)]
mod tests {
    use crate::Swarm;

    fn parse(extra: &str) -> Result<Swarm, String> {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/paper-adaptive.toml");
        let text = std::fs::read_to_string(&path).unwrap() + extra;
        Swarm::parse(&text, &path).map_err(|e| e.to_string())
    }

    #[test]
    fn a_radius_is_taken_and_none_is_no_safety() {
        assert_eq!(parse("").unwrap().safety, None);
        let s = parse("\n[safety]\nradius = 0.15\n").unwrap();
        assert_eq!(s.safety.map(|s| s.radius), Some(0.15));
    }

    #[test]
    fn a_bad_radius_names_its_line_and_what_to_write() {
        for (bad, says) in [
            (
                "radius = 0.0",
                "safety.radius = 0 must be a finite number greater than 0",
            ),
            ("radius = -1.0", "must be a finite number greater than 0"),
            ("radius = nan", "must be a finite number greater than 0"),
            ("radius = 15.0e1", "is larger than 50 m"),
            ("", "missing field `radius`"),
            ("radius = 0.1\nsensing = 1.0", "unknown field `sensing`"),
        ] {
            let e = parse(&format!("\n[safety]\n{bad}\n")).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
            // the line of the table or of the value
            assert!(e.contains("paper-adaptive.toml:"), "{bad}: {e}");
        }
    }
}
