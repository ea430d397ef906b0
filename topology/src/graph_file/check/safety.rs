//! `[safety]`: the vehicles' keep-out radius, for the conflicts every run records, and
//! what the agents sense and filter.

use toml::Spanned;

use super::super::raw::RawSafety;
use super::super::{
    FollowerSpec, Laws, Model, Safety, SafetyFilter, DEFAULT_BARRIER_GAIN, MAX_SAFETY_RADIUS,
    MAX_SENSING_RADIUS,
};
use super::Validator;
use crate::math::formation::PEAK_SPEED;

impl Validator<'_> {
    /// Each key on its own: the keep-out radius positive, finite, at most
    /// [`MAX_SAFETY_RADIUS`]; a sensing radius likewise up to [`MAX_SENSING_RADIUS`]; a
    /// positive barrier gain.
    pub(in crate::graph_file) fn safety(&mut self, raw: &Spanned<RawSafety>) -> Safety {
        let s = raw.get_ref();
        let r = &s.radius;
        let radius = self.positive(r, "safety.radius");
        if radius.is_finite() && radius > MAX_SAFETY_RADIUS {
            self.err(
                r.span(),
                format!("safety.radius = {radius} m is larger than {MAX_SAFETY_RADIUS} m: give the vehicle's keep-out radius in metres, such as 0.15 for a Crazyflie"),
            );
        }
        let sensing_radius = s.sensing_radius.as_ref().map(|v| {
            let x = self.positive(v, "safety.sensing_radius");
            if x.is_finite() && x > MAX_SENSING_RADIUS {
                self.err(
                    v.span(),
                    format!("safety.sensing_radius = {x} m is larger than {MAX_SENSING_RADIUS} m: give how far a vehicle senses the others, in metres"),
                );
            } else if x > 0.0 && radius > 0.0 && x <= 2.0 * radius {
                self.err(
                    v.span(),
                    format!("safety.sensing_radius = {x} m does not reach past the keep-out distance 2 * radius = {} m: a vehicle would sense another only once they are in conflict; give more than that", 2.0 * radius),
                );
            }
            x
        });
        let barrier_gain = s.barrier_gain.as_ref().map_or(DEFAULT_BARRIER_GAIN, |g| {
            self.positive(g, "safety.barrier_gain")
        });
        let filter = s
            .filter
            .as_ref()
            .map_or(SafetyFilter::None, |f| *f.get_ref());
        if filter == SafetyFilter::Cbf && sensing_radius.is_none() {
            self.err(
                raw.span(),
                "[safety] filter = \"cbf\" keeps a follower away from the vehicles it senses, and it senses none: add sensing_radius = R (m), such as 1.5",
            );
        }
        Safety {
            radius,
            sensing_radius,
            filter,
            barrier_gain,
        }
    }

    /// What the filter needs of the rest of the file: a double-integrator law (the
    /// barrier is for bounded accelerations), room to brake from the leader (`Delta >
    /// gamma`: the leader never yields and may accelerate at gamma), and a sensing radius
    /// that sees a vehicle before it is too close to stop from (a warning with the
    /// radius needed: the closing speed is an estimate, from the file's initial
    /// velocities and its formation changes).
    #[allow(clippy::too_many_arguments)]
    pub(in crate::graph_file) fn safety_fits(
        &mut self,
        raw: &Spanned<RawSafety>,
        safety: &Safety,
        model: Model,
        (delta, gamma): (f64, f64),
        laws: &Laws,
        leader_v: &[f64],
        followers: &[FollowerSpec],
    ) {
        let span = raw
            .get_ref()
            .filter
            .as_ref()
            .map_or(raw.span(), |f| f.span());
        if safety.filter == SafetyFilter::Cbf {
            if model == Model::SingleIntegrator {
                self.err(
                    span,
                    "filter = \"cbf\" is the barrier of double integrators with bounded acceleration; a single integrator commands velocity: use model = \"double-integrator\" or \"quadrotor\", or filter = \"none\"",
                );
                return;
            }
            if delta <= gamma {
                self.err(
                    span,
                    format!("filter = \"cbf\" needs Delta > gamma (here {delta} <= {gamma}): the leader never yields and may accelerate at gamma, so a follower must be able to brake harder than that"),
                );
                return;
            }
            // a follower away from the leader brakes against it with Delta - gamma_hat_i
            if let Some(f) = followers
                .iter()
                .find(|f| f.gamma0.is_nan() || f.gamma0 < 0.0 || f.gamma0 >= delta)
            {
                self.err(
                    span.clone(),
                    format!("filter = \"cbf\" needs every follower's gamma0 in [0, Delta = {delta}): follower {} starts its estimate of the leader's bound at {}, which leaves it no braking against the leader (or a row too loose) until the estimate converges; give gamma0 between 0 and {delta}", f.id, f.gamma0),
                );
            }
            if laws.control_ticks > 1 {
                self.warn(
                    span,
                    format!("filter = \"cbf\" with [laws] control_period = {} s: a follower filters at its compute ticks only, and its input is held for {} ticks without a new check of the barriers", laws.control_period, laws.control_ticks),
                );
            }
        } else if let Some(g) = &raw.get_ref().barrier_gain {
            self.warn(
                g.span(),
                "safety.barrier_gain has no effect without filter = \"cbf\"",
            );
        }
        let (Some(sensing), Some(v)) = (&raw.get_ref().sensing_radius, safety.sensing_radius)
        else {
            return;
        };
        if model == Model::SingleIntegrator || delta.is_nan() || delta <= 0.0 {
            return;
        }
        // the fastest two vehicles can close: any two initial velocities against each
        // other, plus the formation changes' peak offset speeds
        let speed = |x: &[f64]| x.iter().map(|c| c * c).sum::<f64>().sqrt();
        let mut fastest = speed(leader_v);
        let mut offset_speed: f64 = 0.0;
        for f in followers {
            fastest = fastest.max(speed(&f.v));
            let mut from = f.offset.clone();
            for c in &f.changes {
                let step: Vec<f64> = c.to.iter().zip(&from).map(|(a, b)| a - b).collect();
                offset_speed = offset_speed.max(PEAK_SPEED * speed(&step) / c.duration);
                from.clone_from(&c.to);
            }
        }
        let leader_speed = speed(leader_v);
        let closing = 2.0 * fastest + 2.0 * offset_speed;
        // two followers both brake at Delta: h = 0 at d = 2 r + closing^2 / (2 * 2 Delta)
        let pair = 2.0 * safety.radius + closing * closing / (4.0 * delta);
        // a follower alone brakes against the leader, with Delta - gamma to spare
        let to_leader = fastest + leader_speed + offset_speed;
        let leader = (delta > gamma)
            .then(|| 2.0 * safety.radius + to_leader * to_leader / (2.0 * (delta - gamma)));
        let (needed, why) = match leader {
            Some(l) if l > pair => (
                l,
                format!("a follower closing on the leader at {to_leader:.3} m/s needs to brake away with Delta - gamma = {} (2 * radius + v^2 / (2 (Delta - gamma)); v is the fastest initial speeds of the two plus the fastest formation change)", delta - gamma),
            ),
            _ => (
                pair,
                format!("two vehicles closing at {closing:.3} m/s need to brake apart at Delta = {delta} (2 * radius + v^2 / (4 Delta); v is twice the fastest initial speed plus twice the fastest formation change)"),
            ),
        };
        if v < needed {
            self.warn(
                sensing.span(),
                format!("safety.sensing_radius = {v} m is less than the {needed:.3} m {why}; the barrier may bind sooner; give sensing_radius = {:.2} or more", (needed * 100.0).ceil() / 100.0),
            );
        }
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
            (
                "radius = 0.1\nsensing_radius = 0.0",
                "safety.sensing_radius = 0 must be a finite number greater than 0",
            ),
            (
                "radius = 0.1\nsensing_radius = -2.0",
                "must be a finite number greater than 0",
            ),
            ("radius = 0.1\nsensing_radius = 500.0", "larger than 100 m"),
            (
                "radius = 0.4\nsensing_radius = 0.7",
                "does not reach past the keep-out distance 2 * radius = 0.8 m",
            ),
            (
                "radius = 0.1\nfilter = \"cbf\"",
                "it senses none: add sensing_radius",
            ),
            (
                "radius = 0.1\nsensing_radius = 1.0\nfilter = \"qp\"",
                "unknown variant `qp`, expected `none` or `cbf`",
            ),
            (
                "radius = 0.1\nsensing_radius = 1.0\nbarrier_gain = 0.0",
                "safety.barrier_gain = 0 must be a finite number greater than 0",
            ),
        ] {
            let e = parse(&format!("\n[safety]\n{bad}\n")).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
            // the line of the table or of the value
            assert!(e.contains("paper-adaptive.toml:"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_filter_needs_a_double_integrator_and_room_to_brake_from_the_leader() {
        let cbf = "\n[safety]\nradius = 0.15\nsensing_radius = 1.5\nfilter = \"cbf\"\n";
        let s = parse(cbf).unwrap();
        let safety = s.safety.unwrap();
        assert_eq!(safety.filter, crate::SafetyFilter::Cbf);
        assert_eq!(safety.sensing_radius, Some(1.5));
        assert_eq!(safety.barrier_gain, crate::graph_file::DEFAULT_BARRIER_GAIN);
        // the paper's Delta = 3 against a leader bound of 3: nothing left to brake with
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/paper-adaptive.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let tight = text.replacen("input_bound = 1.0", "input_bound = 3.0", 1) + cbf;
        let e = crate::Swarm::parse(&tight, &path).unwrap_err().to_string();
        assert!(e.contains("needs Delta > gamma (here 3 <= 3)"), "{e}");
        assert!(e.contains("paper-adaptive.toml:"), "{e}");
        let single = text
            .replace(
                "model = \"double-integrator\"",
                "model = \"single-integrator\"",
            )
            .lines()
            .filter(|l| !l.starts_with("v = "))
            .collect::<Vec<_>>()
            .join("\n")
            + cbf;
        let e = crate::Swarm::parse(&single, &path).unwrap_err().to_string();
        assert!(e.contains("a single integrator commands velocity"), "{e}");
        // an estimate that starts at the box leaves no braking against the leader
        let high = text.replacen("gamma0 = 0.42", "gamma0 = 3.5", 1) + cbf;
        let e = crate::Swarm::parse(&high, &path).unwrap_err().to_string();
        assert!(e.contains("follower 1 starts its estimate"), "{e}");
        // held inputs are not checked again: a warning
        let held = parse(&format!("{cbf}\n[laws]\ncontrol_period = 0.005\n")).unwrap();
        assert!(
            held.warnings
                .iter()
                .any(|d| d.to_string().contains("held for 5 ticks")),
            "{:?}",
            held.warnings
        );
        let idle = parse("\n[safety]\nradius = 0.15\nbarrier_gain = 2.0\n").unwrap();
        assert!(
            idle.warnings
                .iter()
                .any(|d| d.to_string().contains("no effect without filter")),
            "{:?}",
            idle.warnings
        );
    }

    #[test]
    fn a_sensing_radius_too_short_to_brake_from_is_a_warning_with_the_radius_needed() {
        // paper-adaptive's fastest follower starts at 1.2 m/s: two closing at 2.4 m/s
        // brake apart from 2 r + 2.4^2 / (4 * 3) = 0.3 + 0.48 = 0.78 m
        let s = parse("\n[safety]\nradius = 0.15\nsensing_radius = 0.5\n").unwrap();
        let w: Vec<String> = s.warnings.iter().map(|d| d.to_string()).collect();
        assert!(
            w.iter().any(|w| w.contains("less than the 0.780 m")
                && w.contains("give sensing_radius = 0.78 or more")
                && w.contains("paper-adaptive.toml:")),
            "{w:?}"
        );
        let s = parse("\n[safety]\nradius = 0.15\nsensing_radius = 0.8\n").unwrap();
        assert!(
            !s.warnings
                .iter()
                .any(|d| d.to_string().contains("sensing_radius")),
            "{:?}",
            s.warnings
        );
    }
}
