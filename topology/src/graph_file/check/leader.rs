//! `[leader]` and `[followers]`: the input bounds (Assumption 2), the leader's initial state
//! and its input profile (checked against the Euclidean gamma ball of the proofs,
//! docs/spec.md "A gap in the paper's proofs").

use std::ops::Range;
use std::path::Path;

use toml::Spanned;

use super::super::raw::{RawFile, RawInput};
use super::super::LeaderInput;
use super::top::Top;
use super::Validator;

impl Validator<'_> {
    /// `(gamma, Delta)`: both positive, and gamma < Delta (Assumption 2).
    pub(in crate::graph_file) fn bounds(&mut self, raw: &RawFile) -> (f64, f64) {
        let gamma = self.positive(&raw.leader.get_ref().input_bound, "leader.input_bound");
        let delta = self.positive(
            &raw.followers.get_ref().input_bound,
            "followers.input_bound",
        );
        if gamma.is_finite() && delta.is_finite() && gamma >= delta {
            self.violation(
                raw.followers.get_ref().input_bound.span(),
                format!("followers.input_bound (Delta = {delta}) must exceed leader.input_bound (gamma = {gamma}), or the followers cannot catch a leader at full input (Assumption 2): raise Delta or lower gamma"),
            );
        }
        (gamma, delta)
    }

    /// An agent's initial `(p, v)`, named `{who}p` and `{who}v` in messages (`who` is
    /// `"leader."` or `"follower 3 "`): `p` of `dim` numbers, `v` of as many velocity
    /// components as the model has (none for a single integrator; zero when left out).
    pub(in crate::graph_file) fn initial_state(
        &mut self,
        p: &Spanned<Vec<f64>>,
        v: &Option<Spanned<Vec<f64>>>,
        top: &Top,
        who: &str,
    ) -> (Vec<f64>, Vec<f64>) {
        let p = self.vector(p, top.dim, &format!("{who}p"));
        let v = match (v, top.vel_dim()) {
            (Some(v), 0) => {
                self.err(
                    v.span(),
                    format!("{who}v is given but model = \"single-integrator\" has no velocity state: remove it"),
                );
                vec![]
            }
            (v, vel_dim) => self.optional_vector(v, vel_dim, &format!("{who}v")),
        };
        (p, v)
    }

    /// The points and speed of a path profile (zigzag, waypoints).
    fn path(
        &mut self,
        span: &Range<usize>,
        kind: &str,
        points: &[Vec<f64>],
        speed: f64,
        dim: usize,
    ) {
        if points.is_empty() {
            self.err(
                span.clone(),
                format!("leader.input {kind} needs at least one point in points"),
            );
        }
        for p in points {
            self.input_vector(span, p, dim, "points[..]");
        }
        if !(speed.is_finite() && speed > 0.0) {
            self.err(
                span.clone(),
                format!("leader.input.speed = {speed} must be a finite number greater than 0"),
            );
        }
    }

    /// One vector of a profile: `dim` finite numbers.
    fn input_vector(&mut self, span: &Range<usize>, x: &[f64], dim: usize, what: &str) {
        if x.len() != dim {
            self.err(
                span.clone(),
                format!("leader.input.{what} has {} component(s) but dim = {dim}: give exactly {dim} numbers", x.len()),
            );
        } else if x.iter().any(|c| !c.is_finite()) {
            self.err(
                span.clone(),
                format!("leader.input.{what} must contain finite numbers only"),
            );
        }
    }

    pub(in crate::graph_file) fn leader_input(
        &mut self,
        raw: &Spanned<RawInput>,
        dim: usize,
        gamma: f64,
    ) -> LeaderInput {
        let span = raw.span();
        let ball_warning = format!(
            "can leave the Euclidean ball of radius gamma = {gamma}; the proofs need |sat(u_0)|_2 <= gamma (docs/spec.md \"A gap in the paper's proofs\") and the formation may lag"
        );
        match raw.get_ref() {
            RawInput::Zero {} => LeaderInput::Zero,
            RawInput::Sine {
                amplitude,
                omega,
                phase,
            } => {
                let phase = phase.clone().unwrap_or_else(|| vec![0.0; dim]);
                self.input_vector(&span, amplitude, dim, "amplitude");
                self.input_vector(&span, omega, dim, "omega");
                self.input_vector(&span, &phase, dim, "phase");
                let norm = amplitude.iter().map(|a| a * a).sum::<f64>().sqrt();
                if norm > gamma {
                    self.warn(
                        span.clone(),
                        format!("leader.input sine with |amplitude|_2 = {norm:.4} {ball_warning}: scale the amplitudes down"),
                    );
                }
                LeaderInput::Sine {
                    amplitude: amplitude.clone(),
                    omega: omega.clone(),
                    phase,
                }
            }
            RawInput::Zigzag {
                points,
                speed,
                accel,
            } => {
                self.path(&span, "zigzag", points, *speed, dim);
                let accel = accel.unwrap_or(0.5 * gamma);
                if !(accel.is_finite() && accel > 0.0 && accel <= gamma) {
                    self.err(
                        span.clone(),
                        format!("leader.input.accel = {accel} must be in (0, gamma = {gamma}]: the leader's input is bounded by gamma"),
                    );
                }
                LeaderInput::Zigzag {
                    points: points.clone(),
                    speed: *speed,
                    accel,
                }
            }
            RawInput::Waypoints { points, speed } => {
                self.path(&span, "waypoints", points, *speed, dim);
                LeaderInput::Waypoints {
                    points: points.clone(),
                    speed: *speed,
                }
            }
            RawInput::Csv { path } => {
                let base = self.src.path.parent().unwrap_or(Path::new("."));
                let full = base.join(path);
                match read_input_csv(&full, dim) {
                    Ok(rows) => {
                        if rows
                            .iter()
                            .any(|(_, u)| u.iter().map(|a| a * a).sum::<f64>().sqrt() > gamma)
                        {
                            self.warn(
                                span.clone(),
                                format!("leader.input csv {} {ball_warning}", full.display()),
                            );
                        }
                        LeaderInput::Csv { path: full, rows }
                    }
                    Err(msg) => {
                        self.err(span.clone(), format!("leader.input csv: {msg}"));
                        LeaderInput::Zero
                    }
                }
            }
        }
    }
}

/// Reads a leader-input table `t,u0,u1[,u2]` (a header line is allowed).
fn read_input_csv(path: &Path, dim: usize) -> Result<Vec<(f64, Vec<f64>)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        format!(
            "cannot read {}: {e}; give a path relative to the graph file",
            path.display()
        )
    })?;
    let mut rows: Vec<(f64, Vec<f64>)> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let nums: Result<Vec<f64>, _> = cells.iter().map(|c| c.parse::<f64>()).collect();
        let Ok(nums) = nums else {
            if rows.is_empty() && k == 0 {
                continue; // header
            }
            return Err(format!(
                "{}:{}: not a row of numbers: {line:?}",
                path.display(),
                k + 1
            ));
        };
        if nums.len() != dim + 1 || nums.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "{}:{}: expected {} finite numbers (t and {dim} input components), found {:?}",
                path.display(),
                k + 1,
                dim + 1,
                line
            ));
        }
        if let Some((t_last, _)) = rows.last() {
            if nums[0] <= *t_last {
                return Err(format!(
                    "{}:{}: t = {} does not increase: sort the rows by time",
                    path.display(),
                    k + 1,
                    nums[0]
                ));
            }
        }
        rows.push((nums[0], nums[1..].to_vec()));
    }
    if rows.is_empty() {
        return Err(format!("{}: no rows", path.display()));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::super::testing::check;
    use super::*;

    #[derive(serde::Deserialize)]
    struct Input {
        input: Spanned<RawInput>,
    }

    fn input(text: &str, dim: usize) -> super::super::testing::Said<LeaderInput> {
        check(text, false, |v, f: &Input| {
            v.leader_input(&f.input, dim, 1.0)
        })
    }

    #[test]
    fn a_sine_outside_the_gamma_ball_is_a_warning_not_an_error() {
        let s = input(
            "input = { kind = \"sine\", amplitude = [0.9, 0.9], omega = [1.0, 1.0] }",
            2,
        );
        assert!(s.errors.is_empty());
        assert_eq!(s.warnings.len(), 1);
        assert!(s.warnings[0].message.contains("|amplitude|_2 = 1.2728"));
        assert_eq!(
            s.out,
            LeaderInput::Sine {
                amplitude: vec![0.9, 0.9],
                omega: vec![1.0, 1.0],
                phase: vec![0.0, 0.0]
            }
        );
    }

    #[test]
    fn profiles_are_checked_against_dim_and_gamma() {
        let s = input(
            "input = { kind = \"zigzag\", points = [[1.0]], speed = 0.3, accel = 2.0 }",
            2,
        );
        let e = s.errors();
        assert_eq!(e.len(), 2, "{e:?}");
        assert!(e[0].contains("points[..] has 1 component(s) but dim = 2"));
        assert!(e[1].contains("accel = 2 must be in (0, gamma = 1]"));
        let s = input(
            "input = { kind = \"waypoints\", points = [], speed = -1.0 }",
            3,
        );
        assert_eq!(s.errors.len(), 2, "{:?}", s.errors());
        let s = input("input = { kind = \"csv\", path = \"no-such.csv\" }", 2);
        assert!(s.errors()[0].contains("cannot read"), "{:?}", s.errors());
        assert_eq!(s.out, LeaderInput::Zero);
    }

    #[test]
    fn a_csv_table_is_read_sorted_with_a_header() {
        let dir = std::env::temp_dir().join(format!("csv-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("u.csv");
        std::fs::write(&good, "t,ux,uy\n0,0.1,0.2\n1.5,0.0,-0.3\n").unwrap();
        assert_eq!(
            read_input_csv(&good, 2).unwrap(),
            vec![(0.0, vec![0.1, 0.2]), (1.5, vec![0.0, -0.3])]
        );
        std::fs::write(&good, "0,0.1,0.2\n0,0.0,-0.3\n").unwrap();
        assert!(read_input_csv(&good, 2)
            .unwrap_err()
            .contains(":2: t = 0 does not increase"));
        std::fs::write(&good, "0,0.1\n").unwrap();
        assert!(read_input_csv(&good, 2)
            .unwrap_err()
            .contains("expected 3 finite numbers"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn assumption_2_needs_gamma_below_delta_unless_allowed() {
        let text = "name = \"x\"\nprotocol = \"static\"\ndim = 2\nepsilon = 0.1\ndt = 0.1\nduration = 1.0\n[leader]\ninput_bound = 3.0\np = [0.0, 0.0]\n[followers]\ninput_bound = 2.0\n[graph]\nedges = []\n";
        let s = check(text, false, |v, raw: &RawFile| v.bounds(raw));
        assert_eq!(s.out, (3.0, 2.0));
        assert!(s.errors()[0].starts_with("11:15: followers.input_bound (Delta = 2)"));
        let s = check(text, true, |v, raw: &RawFile| v.bounds(raw));
        assert!(s.errors.is_empty() && s.warnings.len() == 1);
    }
}
