//! The study of docs/beyond-the-paper.md: the paper's two simulation cases flown in
//! process under the settings beyond the paper's ideal law (`[laws]`, `[disturbance]`,
//! docs/spec.md "Beyond the paper"), one sweep per question, with the tables and figures the
//! document shows. `scripts/study.sh` runs it; every number in the document comes from here.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use figures::study::Sweep;
use figures::PlotError;
use serde::Serialize;
use topology::Swarm;

use crate::summary::Summary;

/// Why the study stopped.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A shipped graph file is missing or a variant of it does not validate.
    #[error("{0}")]
    Graph(String),
    /// A run failed.
    #[error("{0}")]
    Run(#[from] crate::RunError),
    /// A figure could not be drawn.
    #[error("{0}")]
    Plot(#[from] PlotError),
    /// The output could not be written.
    #[error("{path}: {source}")]
    Io {
        /// the file
        path: String,
        /// the OS error
        source: std::io::Error,
    },
}

/// The two cases of the study: the paper's simulation cases (no offsets, the sinusoid).
pub const CASES: [&str; 2] = ["paper-static", "paper-adaptive"];

/// Simulated seconds of every run: twice the paper's 60 s, so that "slower" and "never"
/// can be told apart.
pub const DURATION: f64 = 120.0;

/// Boundary layers swept (0 is the paper's law).
pub const DELTAS: [f64; 7] = [0.0, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0];
/// Plant periods of the boundary-layer sweep, s.
pub const DTS: [f64; 2] = [0.001, 0.01];
/// Control periods swept, s (plant at 1 ms).
pub const CONTROL_PERIODS: [f64; 8] = [0.001, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4];
/// Link delays swept, ms = ticks at 1 ms.
pub const DELAYS: [u64; 11] = [0, 2, 5, 10, 20, 50, 100, 200, 300, 500, 1000];
/// Position noise swept, m.
pub const NOISES: [f64; 6] = [0.0, 0.001, 0.005, 0.01, 0.05, 0.1];

/// One run of the study: what was set and what came out.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    /// the paper case
    pub case: String,
    /// the swept value (delta, control period in s, delay in ticks, noise in m)
    pub x: f64,
    /// the plant period, s
    pub dt: f64,
    /// `max_i |e_i|` at the end
    pub final_max_error: f64,
    /// the error floor: the largest `max_i |e_i|` recorded in the last quarter of the run
    /// (one instant of an oscillating error says little)
    pub steady_error: f64,
    /// first t after which `max_i |e_i| < 0.1` to the end
    pub settled_0_1_at: Option<f64>,
    /// mean over the followers of `input_sign_changes_per_s`
    pub chatter_hz: f64,
    /// largest commanded `|u|_inf` over the followers
    pub max_abs_input: f64,
    /// `alpha_i` at the end (adaptive)
    pub final_alpha: Vec<f64>,
    /// how much `sum_i alpha_i` grew in the second half of the run, when the formation is
    /// held: the creep that chatter feeds (`alpha_i' = |B^T P zeta_i|^2 > 0` at every
    /// tick on which `w` is not zero)
    pub alpha_creep: f64,
    /// `max_i |e_i|` at each recorded time, for the figures over time
    #[serde(skip)]
    pub errors: Vec<(f64, f64)>,
}

/// Every sweep's points.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Results {
    /// boundary layer, at both plant periods
    pub boundary_layer: Vec<Point>,
    /// control period
    pub control_period: Vec<Point>,
    /// link delay
    pub link_delay: Vec<Point>,
    /// position noise
    pub position_noise: Vec<Point>,
}

/// The text of a shipped case with `dt`, the study's duration, a recording every 10 ms
/// and the `extra` tables appended.
pub fn variant(text: &str, dt: f64, extra: &str) -> String {
    let record_every = ((0.01 / dt).round() as u64).max(1);
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("dt = ") {
            writeln!(out, "dt = {dt}").ok();
        } else if line.starts_with("duration = ") {
            writeln!(out, "duration = {DURATION}").ok();
        } else if line.starts_with("record_every = ") {
            writeln!(out, "record_every = {record_every}").ok();
        } else {
            writeln!(out, "{line}").ok();
        }
    }
    out.push_str(extra);
    out
}

/// `max_i |e_i|` per recorded time from a run directory's trajectory (no offsets in the
/// study's cases), and `sum_i alpha_i` at half-time.
fn errors_over_time(dir: &Path, n: usize) -> (Vec<(f64, f64)>, f64) {
    let Ok(text) = std::fs::read_to_string(dir.join("trajectory.csv")) else {
        return (Vec::new(), 0.0);
    };
    let mut out = Vec::new();
    let mut alpha_half = 0.0;
    let mut x0: Vec<f64> = Vec::new();
    let mut worst = 0.0f64;
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let (Some(t), Some(agent)) = (
            cols.first().and_then(|c| c.parse::<f64>().ok()),
            cols.get(1).and_then(|c| c.parse::<usize>().ok()),
        ) else {
            continue;
        };
        // t, agent, px, py, vx, vy, ux, uy, gamma_hat, alpha, epoch
        let x: Vec<f64> = cols[2..6].iter().filter_map(|c| c.parse().ok()).collect();
        if agent > 0 && (t - DURATION / 2.0).abs() < 1e-9 {
            alpha_half += cols
                .get(9)
                .and_then(|c| c.parse::<f64>().ok())
                .unwrap_or(0.0);
        }
        if agent == 0 {
            x0 = x;
            worst = 0.0;
        } else if x.len() == x0.len() {
            let e = x
                .iter()
                .zip(&x0)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
            worst = worst.max(e.sqrt());
            if agent == n {
                out.push((t, worst));
            }
        }
    }
    (out, alpha_half)
}

/// Runs one variant in process into a scratch directory under `scratch`.
fn fly(
    graphs: &Path,
    scratch: &Path,
    case: &str,
    dt: f64,
    x: f64,
    extra: &str,
) -> Result<Point, StudyError> {
    let path = graphs.join(format!("{case}.toml"));
    let text = std::fs::read_to_string(&path)
        .map_err(|e| StudyError::Graph(format!("{}: {e}", path.display())))?;
    let swarm = Swarm::parse(&variant(&text, dt, extra), &path)
        .map_err(|e| StudyError::Graph(format!("{case} with {extra:?}: {e}")))?;
    let dir = scratch.join(format!("{case}-{dt}-{x}-{}", extra.len()));
    let s: Summary = crate::run_in_process(&swarm, &dir)?;
    let (errors, alpha_half) = errors_over_time(&dir, swarm.n());
    let _ = std::fs::remove_dir_all(&dir);
    let f = &s.followers;
    Ok(Point {
        case: case.to_string(),
        x,
        dt,
        final_max_error: s.final_max_error,
        steady_error: errors
            .iter()
            .filter(|(t, _)| *t >= 0.75 * DURATION)
            .map(|e| e.1)
            .fold(0.0, f64::max),
        settled_0_1_at: s.settled_0_1_at,
        chatter_hz: f.iter().map(|f| f.input_sign_changes_per_s).sum::<f64>() / f.len() as f64,
        max_abs_input: f.iter().map(|f| f.max_abs_input).fold(0.0, f64::max),
        final_alpha: f.iter().filter_map(|f| f.final_alpha).collect(),
        alpha_creep: f.iter().filter_map(|f| f.final_alpha).sum::<f64>() - alpha_half,
        errors,
    })
}

/// Every sweep, over the shipped graphs in `graphs`.
pub fn run(graphs: &Path, scratch: &Path) -> Result<Results, StudyError> {
    let mut r = Results::default();
    for case in CASES {
        for dt in DTS {
            for delta in DELTAS {
                let extra = format!("\n[laws]\nboundary_layer = {delta}\n");
                r.boundary_layer
                    .push(fly(graphs, scratch, case, dt, delta, &extra)?);
            }
        }
        for cp in CONTROL_PERIODS {
            let extra = format!("\n[laws]\ncontrol_period = {cp}\n");
            r.control_period
                .push(fly(graphs, scratch, case, 0.001, cp, &extra)?);
        }
        for d in DELAYS {
            let extra = format!("\n[disturbance]\nlink_delay = {d}\n");
            r.link_delay
                .push(fly(graphs, scratch, case, 0.001, d as f64, &extra)?);
        }
        for noise in NOISES {
            let extra = format!("\n[disturbance]\nposition_noise = {noise}\nseed = 1\n");
            r.position_noise
                .push(fly(graphs, scratch, case, 0.001, noise, &extra)?);
        }
    }
    Ok(r)
}

fn points<'a>(v: &'a [Point], case: &'a str, dt: f64) -> impl Iterator<Item = &'a Point> + 'a {
    v.iter().filter(move |p| p.case == case && p.dt == dt)
}

fn sci(x: f64) -> String {
    format!("{x:.1e}")
}

fn settled(p: &Point) -> String {
    p.settled_0_1_at
        .map_or("never".to_string(), |t| format!("{t:.1} s"))
}

/// The generated part of the document: one table per question.
pub fn markdown(r: &Results) -> String {
    let mut s = String::new();
    writeln!(
        s,
        "### 1. Boundary layer: error floor and chatter against delta\n"
    )
    .ok();
    writeln!(s, "`floor` is the largest `max_i |e_i|` over the last quarter of the {DURATION} s run (t from {} s); `chatter` the sign changes per second of the followers' input components in the second half of the run (mean over followers); `alpha creep` how much `sum_i alpha_i` grew in that second half (adaptive).\n", 0.75 * DURATION).ok();
    for case in CASES {
        writeln!(s, "**{case}**\n").ok();
        let mut head = String::from("| delta |");
        let mut rule = String::from("|---|");
        for dt in DTS {
            write!(
                head,
                " floor, dt = {} ms | chatter (1/s), dt = {} ms |",
                dt * 1e3,
                dt * 1e3
            )
            .ok();
            rule.push_str("---|---|");
        }
        if case == "paper-adaptive" {
            head.push_str(" alpha creep, dt = 1 ms | alpha at the end, dt = 1 ms |");
            rule.push_str("---|---|");
        }
        writeln!(s, "{head}\n{rule}").ok();
        for (row, delta) in DELTAS.iter().enumerate() {
            let mut line = format!(
                "| {} |",
                if *delta == 0.0 {
                    "0 (paper)".to_string()
                } else {
                    format!("{delta:e}")
                }
            );
            for dt in DTS {
                let p = points(&r.boundary_layer, case, dt).nth(row).expect("swept");
                write!(line, " {} | {:.0} |", sci(p.steady_error), p.chatter_hz).ok();
            }
            if case == "paper-adaptive" {
                let p = points(&r.boundary_layer, case, 0.001)
                    .nth(row)
                    .expect("swept");
                let a: Vec<String> = p.final_alpha.iter().map(|a| format!("{a:.4}")).collect();
                write!(line, " {} | {} |", sci(p.alpha_creep), a.join(", ")).ok();
            }
            writeln!(s, "{line}").ok();
        }
        writeln!(s).ok();
    }
    writeln!(
        s,
        "![error floor against delta](beyond-the-paper/floor.png)\n"
    )
    .ok();
    writeln!(
        s,
        "![chatter against delta](beyond-the-paper/chatter.png)\n"
    )
    .ok();

    let sweep = |s: &mut String,
                 title: &str,
                 unit: &str,
                 v: &[Point],
                 fmt: &dyn Fn(f64) -> String| {
        writeln!(s, "### {title}\n").ok();
        writeln!(s, "| {unit} | static: max error < 0.1 from | static: floor | adaptive: max error < 0.1 from | adaptive: floor | adaptive: largest commanded \\|u\\| |").ok();
        writeln!(s, "|---|---|---|---|---|---|").ok();
        let st: Vec<&Point> = points(v, "paper-static", 0.001).collect();
        let ad: Vec<&Point> = points(v, "paper-adaptive", 0.001).collect();
        for (a, b) in st.iter().zip(&ad) {
            writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.2} |",
                fmt(a.x),
                settled(a),
                sci(a.steady_error),
                settled(b),
                sci(b.steady_error),
                b.max_abs_input
            )
            .ok();
        }
        writeln!(s).ok();
    };
    sweep(
        &mut s,
        "2. Control period (plant at 1 ms)",
        "control period",
        &r.control_period,
        &|x| format!("{} ms", x * 1e3),
    );
    writeln!(
        s,
        "![convergence against the control period](beyond-the-paper/control_period.png)\n"
    )
    .ok();
    sweep(&mut s, "3. Link delay", "delay", &r.link_delay, &|x| {
        format!("{x} ms")
    });
    writeln!(
        s,
        "![convergence against the link delay](beyond-the-paper/link_delay.png)\n"
    )
    .ok();
    writeln!(
        s,
        "![the error over time under link delay](beyond-the-paper/delay_over_time.png)\n"
    )
    .ok();
    sweep(
        &mut s,
        "4. Position noise",
        "noise std",
        &r.position_noise,
        &|x| format!("{x} m"),
    );
    writeln!(
        s,
        "![the error floor against position noise](beyond-the-paper/noise.png)\n"
    )
    .ok();
    s
}

fn series(v: &[Point], case: &str, dt: f64, y: impl Fn(&Point) -> Option<f64>) -> Vec<(f64, f64)> {
    points(v, case, dt)
        .filter_map(|p| y(p).map(|y| (p.x, y)))
        .collect()
}

/// Draws every figure of the document into `dir`.
pub fn figures(r: &Results, dir: &Path) -> Result<Vec<PathBuf>, StudyError> {
    std::fs::create_dir_all(dir).map_err(|source| StudyError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let mut out = Vec::new();
    let by_case_dt =
        |v: &[Point], y: &dyn Fn(&Point) -> Option<f64>| -> Vec<(String, Vec<(f64, f64)>)> {
            let mut lines = Vec::new();
            for case in CASES {
                for dt in DTS {
                    let s = series(v, case, dt, y);
                    if !s.is_empty() {
                        lines.push((format!("{case}, dt = {} ms", dt * 1e3), s));
                    }
                }
            }
            lines
        };
    let sweep = |title, x_desc, y_desc, lines, zero_at, log_y| Sweep {
        title,
        x_desc,
        y_desc,
        lines,
        zero_at,
        log_y,
    };
    let sweeps = [
        (
            "floor",
            sweep(
                "error floor (max_i |e_i|, last quarter) against the boundary layer delta",
                "delta (0: the paper's law)",
                "error floor",
                by_case_dt(&r.boundary_layer, &|p| Some(p.steady_error)),
                1e-6,
                true,
            ),
        ),
        (
            "chatter",
            sweep(
                "input sign changes per second against delta",
                "delta (0: the paper's law)",
                "sign changes / s",
                by_case_dt(&r.boundary_layer, &|p| Some(p.chatter_hz)),
                1e-6,
                false,
            ),
        ),
        (
            "control_period",
            sweep(
                "error floor (max_i |e_i|, last quarter) against the control period",
                "control period (s)",
                "error floor",
                by_case_dt(&r.control_period, &|p| Some(p.steady_error)),
                1e-4,
                true,
            ),
        ),
        (
            "link_delay",
            sweep(
                "error floor (max_i |e_i|, last quarter) against the link delay",
                "link delay (ms; 0 drawn at 1)",
                "error floor",
                by_case_dt(&r.link_delay, &|p| Some(p.steady_error)),
                1.0,
                true,
            ),
        ),
        (
            "noise",
            sweep(
                "error floor (max_i |e_i|, last quarter) against position noise",
                "noise std (m; 0 drawn at 1e-4)",
                "error floor",
                by_case_dt(&r.position_noise, &|p| Some(p.steady_error)),
                1e-4,
                true,
            ),
        ),
    ];
    for (stem, s) in &sweeps {
        out.extend(figures::study::sweep(s).write(dir, stem)?);
    }
    // max_i |e_i| over time for a few delays of the adaptive case
    let shown: Vec<(f64, &[(f64, f64)])> = points(&r.link_delay, "paper-adaptive", 0.001)
        .filter(|p| [0.0, 50.0, 200.0, 500.0, 1000.0].contains(&p.x))
        .map(|p| (p.x, p.errors.as_slice()))
        .collect();
    out.extend(figures::study::errors_under_delay(&shown, DURATION).write(dir, "delay_over_time")?);
    Ok(out)
}

/// Markers around the generated part of docs/beyond-the-paper.md: the study replaces
/// what is between them and keeps the hand-written analysis around them.
pub const BEGIN: &str = "<!-- generated by scripts/study.sh: begin -->";
/// See [`BEGIN`].
pub const END: &str = "<!-- generated by scripts/study.sh: end -->";

/// `doc` with the generated part replaced by `generated` (appended, with markers, when
/// the document has none yet).
pub fn splice(doc: &str, generated: &str) -> String {
    match (doc.find(BEGIN), doc.find(END)) {
        (Some(a), Some(b)) if a < b => format!("{}{BEGIN}\n{generated}{}", &doc[..a], &doc[b..]),
        _ => format!("{doc}\n{BEGIN}\n{generated}{END}\n"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_variant_keeps_the_case_and_sets_what_the_sweep_asks() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/paper-adaptive.toml");
        let text = std::fs::read_to_string(&root).unwrap();
        let v = variant(&text, 0.01, "\n[laws]\ncontrol_period = 0.05\n");
        let s = Swarm::parse(&v, &root).unwrap();
        assert_eq!(s.dt, 0.01);
        assert_eq!(s.duration, DURATION);
        assert_eq!(s.record_every, 1);
        assert_eq!(s.laws.control_ticks, 5);
        assert_eq!(s.n(), 4);
    }

    #[test]
    fn splicing_keeps_the_hand_written_text() {
        let doc = format!("intro\n{BEGIN}\nold\n{END}\nanalysis\n");
        let out = splice(&doc, "new\n");
        assert_eq!(out, format!("intro\n{BEGIN}\nnew\n{END}\nanalysis\n"));
        assert!(splice("intro\n", "new\n").contains(&format!("{BEGIN}\nnew\n{END}")));
    }
}
