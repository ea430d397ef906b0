//! `[[formation]]`: the changes of the formation while it flies, each at its own time,
//! one after another.

use toml::Spanned;

use super::super::raw::RawFormation;
use super::super::FollowerSpec;
use super::top::Top;
use super::Validator;
use crate::math::formation::{OffsetChange, PEAK_ACCEL, PEAK_SPEED};

impl Validator<'_> {
    /// Every change: `at` within the run, a positive `duration`, in time order and not
    /// overlapping the one before, offsets of known followers with `dim` components. Each
    /// follower named gets its change; a change whose feedforward (the offset's
    /// acceleration, a single integrator's speed) would take more than `Delta - gamma` of
    /// the input bound is a warning, with the duration that fits.
    pub(in crate::graph_file) fn formation(
        &mut self,
        raw: &[Spanned<RawFormation>],
        followers: &mut [FollowerSpec],
        top: &Top,
        gamma: f64,
        delta: f64,
    ) {
        let mut previous: Option<(usize, f64, f64)> = None;
        for (k, c) in raw.iter().enumerate() {
            let c = c.get_ref();
            let what = format!("formation change {}", k + 1);
            let at = *c.at.get_ref();
            if !(at.is_finite() && at >= 0.0) {
                self.err(
                    c.at.span(),
                    format!("{what}: at = {at} must be a time in seconds from 0, such as 20.0"),
                );
                continue;
            }
            let duration = self.positive(&c.duration, &format!("{what}: duration"));
            if !(duration.is_finite() && duration > 0.0) {
                continue;
            }
            if at + duration > top.duration {
                self.err(
                    c.at.span(),
                    format!(
                        "{what} runs from {at} s to {} s, past the run's end at duration = {} s: start it earlier, shorten it or lengthen the run",
                        at + duration,
                        top.duration
                    ),
                );
            }
            if let Some((j, pat, pdur)) = previous {
                if at < pat + pdur {
                    self.err(
                        c.at.span(),
                        format!(
                            "{what} starts at {at} s, before change {j} (at {pat} s for {pdur} s) ends at {} s: the changes go in time order, one after the other",
                            pat + pdur
                        ),
                    );
                }
            }
            previous = Some((k + 1, at, duration));
            if c.offsets.get_ref().is_empty() {
                self.err(
                    c.offsets.span(),
                    format!("{what} moves no follower: give offsets = {{ 1 = [...] }}"),
                );
            }
            let mut named: Vec<usize> = Vec::new();
            for (key, off) in c.offsets.get_ref() {
                let ids: Vec<usize> = followers.iter().map(|f| f.id).collect();
                let id = key.parse::<usize>().ok();
                // "1" and "01" are two keys to TOML and one follower here
                if let Some(id) = id.filter(|id| named.contains(id)) {
                    self.err(
                        off.span(),
                        format!("{what}: offsets names follower {id} twice ({key:?}): give each follower once"),
                    );
                    continue;
                }
                named.extend(id);
                let Some(f) = id.and_then(|id| followers.iter_mut().find(|f| f.id == id)) else {
                    self.err(
                        off.span(),
                        format!(
                            "{what}: offsets names follower {key:?}, which the file has not (its followers are {})",
                            ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
                        ),
                    );
                    continue;
                };
                let to = self.vector(off, top.dim, &format!("{what}: offsets.{key}"));
                if to.len() != top.dim || to.iter().any(|x| !x.is_finite()) {
                    continue;
                }
                let from = f.offset_motion(at).p;
                let step = (0..top.dim)
                    .map(|r| (to[r] - from[r]).abs())
                    .fold(0.0, f64::max);
                let (need, unit, fits) = if top.model.has_velocity() {
                    let a = PEAK_ACCEL * step / (duration * duration);
                    (a, "m/s^2", (PEAK_ACCEL * step / (delta - gamma)).sqrt())
                } else {
                    let v = PEAK_SPEED * step / duration;
                    (v, "m/s", PEAK_SPEED * step / (delta - gamma))
                };
                if delta > gamma && need > delta - gamma {
                    self.warn(
                        off.span(),
                        format!(
                            "{what}: follower {}'s offset moves {step} m in {duration} s, a feedforward of up to {need:.3} {unit}, more than Delta - gamma = {} left by the law's switching term: the follower saturates and lags the formation; a duration of {fits:.2} s or more fits",
                            f.id,
                            delta - gamma
                        ),
                    );
                }
                f.changes.push(OffsetChange { at, duration, to });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::Swarm;

    fn parse(extra: &str) -> Result<Swarm, String> {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("graphs/paper-adaptive-flight.toml");
        let text = std::fs::read_to_string(&path).unwrap() + extra;
        Swarm::parse(&text, &path).map_err(|e| e.to_string())
    }

    #[test]
    fn each_follower_named_gets_its_changes_in_order() {
        let s = parse(
            "\n[[formation]]\nat = 20.0\nduration = 4.0\noffsets = { 1 = [1.0, 0.0], 2 = [-1.0, 0.0] }\n\
             \n[[formation]]\nat = 30.0\nduration = 5.0\noffsets = { 1 = [0.0, 1.0] }\n",
        )
        .unwrap();
        let one = &s.followers[0].changes;
        assert_eq!(one.len(), 2);
        assert_eq!(
            (one[0].at, one[0].duration, one[0].to.clone()),
            (20.0, 4.0, vec![1.0, 0.0])
        );
        assert_eq!(one[1].to, vec![0.0, 1.0]);
        assert_eq!(s.followers[1].changes.len(), 1);
        assert!(s.followers[2].changes.is_empty());
        // the offset follows: the file's, then the first change's, then the second's
        assert_eq!(s.followers[0].offset_motion(0.0).p, [-0.5, 0.6, 0.0]);
        assert_eq!(s.followers[0].offset_motion(25.0).p, [1.0, 0.0, 0.0]);
        assert_eq!(s.followers[0].offset_motion(40.0).p, [0.0, 1.0, 0.0]);
    }

    #[test]
    fn a_bad_change_names_its_line_and_what_to_write() {
        let change = |at: &str, dur: &str, offsets: &str| {
            format!("\n[[formation]]\nat = {at}\nduration = {dur}\noffsets = {offsets}\n")
        };
        for (text, says) in [
            (
                change("-1.0", "4.0", "{ 1 = [1.0, 0.0] }"),
                "at = -1 must be a time",
            ),
            (
                change("20.0", "0.0", "{ 1 = [1.0, 0.0] }"),
                "duration = 0 must be a finite number greater than 0",
            ),
            (
                change("58.0", "4.0", "{ 1 = [1.0, 0.0] }"),
                "past the run's end",
            ),
            (
                change("20.0", "4.0", "{ 7 = [1.0, 0.0] }"),
                "names follower \"7\", which the file has not (its followers are 1, 2, 3, 4)",
            ),
            (
                change("20.0", "4.0", "{ one = [1.0, 0.0] }"),
                "names follower \"one\"",
            ),
            (
                change("20.0", "4.0", "{ 1 = [1.0] }"),
                "offsets.1 has 1 component(s) but dim = 2",
            ),
            (change("20.0", "4.0", "{}"), "moves no follower"),
            (
                change("20.0", "4.0", "{ 1 = [1.0, 0.0], 01 = [2.0, 0.0] }"),
                "names follower 1 twice (\"1\")",
            ),
            (
                change("20.0", "4.0", "{ 1 = [1.0, 0.0] }")
                    + &change("22.0", "4.0", "{ 2 = [1.0, 0.0] }"),
                "formation change 2 starts at 22 s, before change 1 (at 20 s for 4 s) ends at 24 s",
            ),
            (
                change("30.0", "4.0", "{ 1 = [1.0, 0.0] }")
                    + &change("20.0", "4.0", "{ 2 = [1.0, 0.0] }"),
                "the changes go in time order",
            ),
            (
                change("20.0", "4.0", "{ 1 = [1.0, 0.0], x = 2 }"),
                "invalid type",
            ),
        ] {
            let e = parse(&text).unwrap_err();
            assert!(e.contains(says), "{text}: {e}");
            assert!(e.contains("paper-adaptive-flight.toml:"), "{text}: {e}");
        }
    }

    #[test]
    fn a_change_too_fast_for_the_bound_is_a_warning_with_the_duration_that_fits() {
        // 1.5 m in 0.5 s: 5.77 * 1.5 / 0.25 = 34.6 m/s^2 against Delta - gamma = 2
        let s = parse("\n[[formation]]\nat = 20.0\nduration = 0.5\noffsets = { 1 = [1.0, 0.6] }\n")
            .unwrap();
        let w: Vec<String> = s.warnings.iter().map(|d| d.to_string()).collect();
        let said = w.join("\n");
        assert!(
            said.contains("a feedforward of up to 34.641 m/s^2"),
            "{said}"
        );
        assert!(said.contains("a duration of 2.08 s or more fits"), "{said}");
        let calm =
            parse("\n[[formation]]\nat = 20.0\nduration = 2.1\noffsets = { 1 = [1.0, 0.6] }\n")
                .unwrap();
        assert!(
            !calm
                .warnings
                .iter()
                .any(|d| d.to_string().contains("feedforward")),
            "{:?}",
            calm.warnings
        );
    }
}
