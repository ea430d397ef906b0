//! Figures of a run directory, drawn with plotters into `RUN_DIR/figures/` as SVG and PNG:
//! the formation in the plane (the paper's trajectory plots), the consensus errors on a log
//! axis (Fig. 6, 11), gamma_hat (Fig. 4), the inputs with their bounds (Fig. 5, 10), alpha
//! (Fig. 12) and the graph. Everything comes from `trajectory.csv` and the facts of
//! `summary.json` ([`RunFacts`], which the plant reads), so any mode's run can be drawn,
//! and re-drawn later. A quadrotor run (`vehicles.csv`) adds
//! the flown paths against their references (Fig. 7b, 13b) and each vehicle's tracking
//! error over time (Fig. 8, 14); under `feedback = "measured"`, where the vehicles have
//! no horizontal position reference, the paths are drawn against the ideal
//! double-integrator run, recomputed from the run's `graph.toml` as the plant computed it
//! beside the flight (by the caller of [`plot_run`]: flying it is the plant's), and the
//! deviation from it is a figure of its own.

use std::path::{Path, PathBuf};

use crate::chart::{agent_label, color, Axis, Chart, Figure, Frame, Key, Legend, Mark, RGBColor};
use crate::chart::{Series, Shape, Ticks, HEIGHT, WIDTH};
use crate::PlotError;

mod read;

pub use read::load_flight;

/// What the figures need of a run's `summary.json`, as plain data: the summary's schema
/// is the plant's (plant-sim), which fills this from it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunFacts {
    /// swarm name, in every title
    pub name: String,
    /// "static" or "adaptive": the static protocol has no alpha figure
    pub protocol: String,
    /// number of followers
    pub n: usize,
    /// spatial dimension: a 3-D run draws the x-y and x-z planes
    pub dim: usize,
    /// the leader's input bound gamma
    pub gamma: f64,
    /// the followers' input bound Delta
    pub delta: f64,
    /// control period, s: finds a vehicle row's tick in the ideal run
    pub dt: f64,
    /// the directed edges `(from, to)` in force at the end
    pub edges: Vec<(usize, usize)>,
    /// every follower's offset at the start, index = id - 1
    pub initial_offsets: Vec<Vec<f64>>,
    /// the graph epochs that took effect during the run (live edits)
    pub epochs: Vec<Epoch>,
    /// the faults to mark on the time axes: `(t, "who what")`
    pub faults: Vec<(f64, String)>,
}

/// A graph epoch that took effect: the errors after it are taken against its offsets.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Epoch {
    /// epoch number (the initial graph is 0)
    pub epoch: u32,
    /// simulated time it took effect, s
    pub t: f64,
    /// every follower's offset from then on, index = id - 1
    pub offsets: Vec<Vec<f64>>,
}

/// The ideal double-integrator run's position of every agent at every tick (index =
/// agent id, then tick), lifted to the held height.
pub type Ideal = Vec<Vec<[f64; 3]>>;

/// One agent's recorded rows.
#[derive(Debug, Default, Clone)]
struct Recorded {
    t: Vec<f64>,
    p: Vec<Vec<f64>>,
    x: Vec<Vec<f64>>,
    u: Vec<Vec<f64>>,
    gamma_hat: Vec<f64>,
    alpha: Vec<f64>,
    /// the graph epoch in force at each row
    epoch: Vec<u32>,
}

/// What the figures are drawn from.
struct Run {
    name: String,
    protocol: String,
    dim: usize,
    gamma: f64,
    delta: f64,
    edges: Vec<(usize, usize)>,
    /// per graph epoch, each follower's offset (index = agent id; the leader's is empty)
    epoch_offsets: Vec<Vec<Vec<f64>>>,
    /// events to mark on the time axes: (t, label, is a fault)
    events: Vec<(f64, String, bool)>,
    agents: Vec<Recorded>,
    /// the vehicles of a quadrotor run (`vehicles.csv`), `None` for the other models
    flight: Option<Flight>,
}

/// A phase of `vehicles.csv`'s rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Takeoff,
    Formation,
    Land,
}

/// One vehicle's rows of `vehicles.csv`.
#[derive(Debug, Default, Clone)]
struct Track {
    t: Vec<f64>,
    phase: Vec<Phase>,
    /// the flown position
    p: Vec<[f64; 3]>,
    /// the position its controller was given, per axis (`None`: no position on that axis)
    r: Vec<[Option<f64>; 3]>,
}

/// What the vehicle figures are drawn from: a quadrotor run's `vehicles.csv`, read by
/// [`load_flight`]. Public so that the plant's tests can check what the figures draw
/// against what its summary folds (the two are computed apart and must agree).
pub struct Flight {
    /// index = agent id
    tracks: Vec<Track>,
    /// the ideal double-integrator run's position of every agent at every tick (index =
    /// agent id, then tick), lifted to the held height: computed only when the formation
    /// rows have no horizontal position reference to compare with, `None` when the run's
    /// `graph.toml` could not be flown again
    ideal: Option<Ideal>,
    /// the control period, to find a row's tick in `ideal`
    dt: f64,
}

impl Flight {
    /// Whether the vehicles' formation rows have a horizontal position reference: the
    /// agents' states under `feedback = "reference"`, none under `"measured"`.
    pub fn has_xy_reference(&self) -> bool {
        self.tracks.iter().any(|tr| {
            tr.phase
                .iter()
                .zip(&tr.r)
                .any(|(ph, r)| *ph == Phase::Formation && r[0].is_some() && r[1].is_some())
        })
    }

    /// The axes (0 = x, 1 = y, 2 = z) that have a position reference in some formation row.
    pub fn reference_axes(&self) -> Vec<usize> {
        (0..3)
            .filter(|&a| {
                self.tracks.iter().any(|tr| {
                    tr.phase
                        .iter()
                        .zip(&tr.r)
                        .any(|(ph, r)| *ph == Phase::Formation && r[a].is_some())
                })
            })
            .collect()
    }

    /// Per vehicle, `(t, |p - p_ref|)` over the axes with a position reference, at every
    /// formation row: what the summary's `tracking_error_*` fold over every tick.
    pub fn tracking(&self) -> Vec<Vec<(f64, f64)>> {
        self.tracks
            .iter()
            .map(|tr| {
                (0..tr.t.len())
                    .filter(|&k| tr.phase[k] == Phase::Formation)
                    .map(|k| {
                        let e2: f64 = (0..3)
                            .filter_map(|a| tr.r[k][a].map(|r| (tr.p[k][a] - r).powi(2)))
                            .sum();
                        (tr.t[k], e2.sqrt())
                    })
                    .collect()
            })
            .collect()
    }

    /// The ideal double-integrator run [`load_flight`] was given, `None` where it was not
    /// asked for (the formation rows have a horizontal position reference) or could not be
    /// flown: whether the deviation figure can be drawn.
    pub fn ideal(&self) -> Option<&Ideal> {
        self.ideal.as_ref()
    }

    /// The ideal run's position of agent `i` at the tick of time `t`, when there is one.
    fn ideal_at(&self, i: usize, t: f64) -> Option<[f64; 3]> {
        let k = (t / self.dt).round();
        if k < 0.0 {
            return None;
        }
        self.ideal.as_ref()?.get(i)?.get(k as usize).copied()
    }

    /// Per vehicle, `(t, |p - p_ideal|)` at every formation row: what the summary's
    /// `deviation_from_ideal_max` folds over every tick. Empty without the ideal run.
    pub fn deviation(&self) -> Vec<Vec<(f64, f64)>> {
        self.tracks
            .iter()
            .enumerate()
            .map(|(i, tr)| {
                (0..tr.t.len())
                    .filter(|&k| tr.phase[k] == Phase::Formation)
                    .filter_map(|k| {
                        let q = self.ideal_at(i, tr.t[k])?;
                        let d2: f64 = (0..3).map(|a| (tr.p[k][a] - q[a]).powi(2)).sum();
                        Some((tr.t[k], d2.sqrt()))
                    })
                    .collect()
            })
            .collect()
    }
}

/// Expands `[lo, hi]` a little so that lines do not sit on the frame.
fn pad(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let span = (hi - lo).abs().max(1e-9);
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    pad(lo, hi)
}

/// The frame of a chart in the plane (positions against positions).
const PLANE: Frame = Frame {
    margin: 10,
    right: 20,
    x_area: 40,
    y_area: 55,
};

/// The grey of the lines from the leader to each follower.
const GREY: RGBColor = RGBColor(170, 170, 170);
const BLACK: RGBColor = RGBColor(0, 0, 0);

/// The instants, as fractions of the run, at which the figure joins the leader to each
/// follower.
const FORMATION_AT: [f64; 4] = [0.0, 0.25, 0.5, 1.0];

/// Positions in one plane (axes `a`, `b`), with grey lines from the leader to each
/// follower at a few instants: the formation's shape as it forms.
fn plane(run: &Run, a: usize, b: usize, title: &str) -> Chart {
    let axes = ["x", "y", "z"];
    let xr = range(run.agents.iter().flat_map(|s| s.p.iter().map(|p| p[a])));
    let yr = range(run.agents.iter().flat_map(|s| s.p.iter().map(|p| p[b])));
    let mut chart = Chart::new(
        title,
        Axis::linear(xr).desc(format!("p{} (m)", axes[a])),
        Axis::linear(yr).desc(format!("p{} (m)", axes[b])),
    )
    .frame(PLANE);
    let rows = run.agents[0].t.len();
    for frac in FORMATION_AT {
        let k = ((rows.saturating_sub(1)) as f64 * frac) as usize;
        let Some(l) = run.agents[0].p.get(k) else {
            continue;
        };
        for s in &run.agents[1..] {
            if let Some(p) = s.p.get(k) {
                chart = chart.series(Series::line(vec![(l[a], l[b]), (p[a], p[b])], GREY, 1));
            }
        }
    }
    // followers first, the leader last so that its path stays visible on top
    let order = (1..run.agents.len()).chain(std::iter::once(0));
    for i in order {
        let s = &run.agents[i];
        let c = color(i);
        chart = chart.series(Series::line(
            s.p.iter().map(|p| (p[a], p[b])).collect(),
            c,
            2,
        ));
        if let (Some(first), Some(last)) = (s.p.first(), s.p.last()) {
            chart = chart
                .series(Series::new(vec![(first[a], first[b])], Mark::Ring(5), c))
                .series(Series::new(vec![(last[a], last[b])], Mark::Cross(6), c));
        }
    }
    chart
}

/// The agents' entries of a key strip.
fn agent_keys(n: usize) -> Vec<(String, Key)> {
    (0..=n)
        .map(|i| (agent_label(i), Key::Line(color(i))))
        .collect()
}

/// The formation in the plane (both planes of a 3-D run), its legend in a strip of its
/// own below the plot, where it covers no data.
fn trajectories(run: &Run) -> Figure {
    let plot = if run.dim == 3 {
        Figure::beside(vec![
            plane(run, 0, 1, &format!("{}: x-y (o start, x end)", run.name)),
            plane(run, 0, 2, "x-z"),
        ])
    } else {
        Figure::new(plane(
            run,
            0,
            1,
            &format!("{}: trajectories (o start, x end)", run.name),
        ))
    };
    let mut keys = agent_keys(run.agents.len() - 1);
    keys.push((
        "leader to followers at 0, 1/4, 1/2, end".into(),
        Key::Line(GREY),
    ));
    plot.key(keys, "")
}

/// `|e_i| = |xbar_i - x_0|` per follower, each row against the offsets of the graph epoch
/// in force at that row (a live edit may change the formation's shape).
fn errors_of(run: &Run) -> Vec<Vec<(f64, f64)>> {
    let leader = &run.agents[0];
    let d = run.dim;
    run.agents
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, s)| {
            s.t.iter()
                .zip(&s.x)
                .zip(&leader.x)
                .zip(&s.epoch)
                .map(|(((t, x), x0), &ep)| {
                    let offsets = run
                        .epoch_offsets
                        .get(ep as usize)
                        .or(run.epoch_offsets.last());
                    let e: f64 = x
                        .iter()
                        .zip(x0)
                        .enumerate()
                        .map(|(k, (xi, x0k))| {
                            let off = if k < d {
                                offsets
                                    .and_then(|o| o.get(i))
                                    .and_then(|o| o.get(k))
                                    .copied()
                                    .unwrap_or(0.0)
                            } else {
                                0.0
                            };
                            (xi - off - x0k).powi(2)
                        })
                        .sum::<f64>()
                        .sqrt();
                    (*t, e.max(1e-12))
                })
                .collect()
        })
        .collect()
}

/// Every graph epoch (blue, dashed) and every fault (red, dotted) as vertical lines over
/// `lo..hi` of a time axis, labelled at the top of the plot.
fn events(run: &Run, (lo, hi): (f64, f64)) -> Vec<Series> {
    let mut out = Vec::new();
    for (t, label, fault) in &run.events {
        let (c, dash) = if *fault {
            (RGBColor(200, 30, 30), (2, 3))
        } else {
            (RGBColor(40, 90, 200), (6, 4))
        };
        out.push(Series::dashed(vec![(*t, lo), (*t, hi)], c, dash, 1));
        out.push(Series::text((*t, hi), label.clone(), 11, c));
    }
    out
}

/// The end of the run's time axis.
fn t_end(run: &Run) -> f64 {
    run.agents[0].t.last().copied().unwrap_or(1.0)
}

/// |e_i| on a log axis with their maximum, Fig. 6 and 11.
fn errors(run: &Run) -> Figure {
    let per = errors_of(run);
    let max: Vec<(f64, f64)> = (0..per.first().map_or(0, |p| p.len()))
        .map(|k| (per[0][k].0, per.iter().map(|p| p[k].1).fold(0.0, f64::max)))
        .collect();
    let lo = per
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min)
        .max(1e-9);
    let hi = max.iter().map(|p| p.1).fold(1e-9, f64::max);
    let y = (lo * 0.5, hi * 2.0);
    let chart = Chart::new(
        format!("{}: consensus errors |e_i| = |xbar_i - x_0|", run.name),
        Axis::linear((0.0, t_end(run))).desc("t (s)"),
        Axis::log(y).desc("|e_i| (m, m/s)").ticks(Ticks::Sci),
    )
    .title_size(20)
    .extend(events(run, y))
    .extend(
        per.into_iter()
            .enumerate()
            .map(|(i, p)| Series::line(p, color(i + 1), 1).labelled(agent_label(i + 1))),
    )
    .series(Series::line(max, BLACK, 2).labelled("max_i |e_i|"));
    Figure::new(chart)
}

/// A value of every follower over time, with dashed guides at the `guides` values.
fn time_series(
    run: &Run,
    title: String,
    y_desc: &str,
    value: impl Fn(&Recorded, usize) -> f64,
    guides: &[(f64, &str)],
) -> Figure {
    let t_end = t_end(run);
    let yr = range(
        run.agents[1..]
            .iter()
            .flat_map(|s| (0..s.t.len()).map(|k| value(s, k)))
            .chain(guides.iter().map(|g| g.0)),
    );
    let chart = Chart::new(
        title,
        Axis::linear((0.0, t_end)).desc("t (s)"),
        Axis::linear(yr).desc(y_desc),
    )
    .title_size(20)
    .extend(events(run, yr))
    .extend(guides.iter().map(|&(g, name)| {
        Series::dashed(vec![(0.0, g), (t_end, g)], BLACK, (8, 5), 1).labelled(name)
    }))
    .extend(run.agents.iter().enumerate().skip(1).map(|(i, s)| {
        Series::line(
            (0..s.t.len()).map(|k| (s.t[k], value(s, k))).collect(),
            color(i),
            2,
        )
        .labelled(agent_label(i))
    }));
    Figure::new(chart)
}

/// The observer of the leader's input bound, Fig. 4.
fn gamma_hat(run: &Run) -> Figure {
    time_series(
        run,
        format!("{}: observer of the leader's input bound (eq. 4)", run.name),
        "gamma_hat_i",
        |s, k| s.gamma_hat[k],
        &[(run.gamma, "gamma")],
    )
}

/// The adaptive gains, Fig. 12.
fn alpha(run: &Run) -> Figure {
    time_series(
        run,
        format!("{}: adaptive gains alpha_i (eq. 16)", run.name),
        "alpha_i",
        |s, k| s.alpha[k],
        &[],
    )
}

/// A moving window over a series: for each row, the min, mean and max of the rows within
/// `half` seconds either side. Sampled chatter (the adaptive `gamma_i g_i` term flips sign
/// every few ticks) draws as a solid band; the band shows its envelope and the mean line
/// what the follower does on average.
fn moving(t: &[f64], v: &[f64], half: f64) -> Vec<(f64, f64, f64, f64)> {
    let mut out = Vec::with_capacity(t.len());
    let (mut lo, mut hi) = (0usize, 0usize);
    for (k, &tk) in t.iter().enumerate() {
        while t[lo] < tk - half {
            lo += 1;
        }
        while hi + 1 < t.len() && t[hi + 1] <= tk + half {
            hi += 1;
        }
        let w = &v[lo..=hi.max(k)];
        let mean = w.iter().sum::<f64>() / w.len() as f64;
        let min = w.iter().copied().fold(f64::INFINITY, f64::min);
        let max = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        out.push((tk, min, mean, max));
    }
    out
}

/// The inputs against their bounds, Fig. 5 and 10: the leader's above, the followers'
/// below.
fn inputs(run: &Run) -> Figure {
    let t_end = t_end(run);
    let axes = ["x", "y", "z"];
    let legend = Legend {
        font: 12,
        ..Legend::default()
    };
    // leader, with +-gamma
    let g = run.gamma;
    let l = &run.agents[0];
    let top = Chart::new(
        format!("{}: leader input u_0 (bound gamma = {g})", run.name),
        Axis::linear((0.0, t_end)),
        Axis::linear((-g * 1.2, g * 1.2)).desc("u_0 (m/s^2)"),
    )
    .frame(Frame {
        margin: 8,
        x_area: 30,
        ..Frame::TIME
    })
    .label_size(13)
    .legend(legend)
    .extend([g, -g].map(|b| Series::dashed(vec![(0.0, b), (t_end, b)], BLACK, (8, 5), 1)))
    .extend(axes.iter().enumerate().take(run.dim).map(|(k, axis)| {
        Series::line(
            (0..l.t.len()).map(|r| (l.t[r], l.u[r][k])).collect(),
            color(k + 1),
            2,
        )
        .labelled(format!("u_0{axis}"))
    }));
    // followers: the largest component |u_i|_inf after saturation, against Delta and
    // gamma; a moving band (min to max) with its mean
    let d = run.delta;
    let half = (t_end / 200.0).max(1e-3);
    let guide = RGBColor(120, 120, 120);
    let mut bottom = Chart::new(
        format!(
            "followers |u_i|_inf after saturation: mean and min-max over {:.2} s (Delta = {d})",
            2.0 * half
        ),
        Axis::linear((0.0, t_end)).desc("t (s)"),
        Axis::linear((0.0, d * 1.1)).desc("|u_i|_inf (m/s^2)"),
    )
    .title_size(16)
    .frame(Frame {
        margin: 8,
        ..Frame::TIME
    })
    .label_size(13)
    .legend(legend)
    .extend([(d, "Delta"), (g, "gamma")].map(|(b, name)| {
        Series::dashed(vec![(0.0, b), (t_end, b)], guide, (8, 5), 1).labelled(name)
    }))
    .extend(events(run, (0.0, d * 1.1)));
    for (i, s) in run.agents.iter().enumerate().skip(1) {
        let c = color(i);
        let norm: Vec<f64> =
            s.u.iter()
                .map(|u| u.iter().fold(0.0f64, |m, v| m.max(v.abs())))
                .collect();
        let w = moving(&s.t, &norm, half);
        let mut band: Vec<(f64, f64)> = w.iter().map(|r| (r.0, r.3)).collect();
        band.extend(w.iter().rev().map(|r| (r.0, r.1)));
        bottom = bottom
            .series(Series::new(band, Mark::Band, c).faded(0.18))
            .series(
                Series::line(w.iter().map(|r| (r.0, r.2)).collect(), c, 2).labelled(agent_label(i)),
            );
    }
    Figure::stacked(top, bottom, HEIGHT * 2 / 5)
}

/// The flown paths in the plane against what the vehicles were to fly (the paper's Fig. 7b
/// and 13b): under feedback = "reference" the position references they were given, under
/// "measured" (no horizontal reference) the ideal double-integrator run.
fn flight_paths(run: &Run, fl: &Flight) -> Figure {
    let by_ref = fl.has_xy_reference();
    let dashed: Vec<Vec<(f64, f64)>> = fl
        .tracks
        .iter()
        .enumerate()
        .map(|(i, tr)| {
            (0..tr.t.len())
                .filter(|&k| tr.phase[k] == Phase::Formation)
                .filter_map(|k| {
                    if by_ref {
                        Some((tr.r[k][0]?, tr.r[k][1]?))
                    } else {
                        fl.ideal_at(i, tr.t[k]).map(|q| (q[0], q[1]))
                    }
                })
                .collect()
        })
        .collect();
    let (title, dashed_key, note) = if by_ref {
        (
            format!("{}: flown x-y paths and their references", run.name),
            "reference x_i (= the ideal run)",
            "",
        )
    } else if fl.ideal.is_some() {
        (
            format!("{}: flown x-y paths and the ideal run", run.name),
            "ideal double-integrator run",
            "feedback = measured: no x-y position reference; dashed: graph.toml flown as the \
             double integrator",
        )
    } else {
        (
            format!("{}: flown x-y paths", run.name),
            "",
            "feedback = measured and no ideal run to compare with (graph.toml missing or not \
             flyable)",
        )
    };
    let mut keys = agent_keys(fl.tracks.len() - 1);
    keys.push(("flown".into(), Key::Pale));
    if !dashed_key.is_empty() {
        keys.push((dashed_key.into(), Key::Dashed));
    }
    keys.push(("take-off".into(), Key::Triangle));
    keys.push(("landing".into(), Key::Square));
    let xs = fl.tracks.iter().flat_map(|tr| tr.p.iter().map(|p| p[0]));
    let ys = fl.tracks.iter().flat_map(|tr| tr.p.iter().map(|p| p[1]));
    let xr = range(xs.chain(dashed.iter().flatten().map(|p| p.0)));
    let yr = range(ys.chain(dashed.iter().flatten().map(|p| p.1)));
    let mut chart = Chart::new(
        title,
        Axis::linear(xr).desc("px (m)"),
        Axis::linear(yr).desc("py (m)"),
    )
    .frame(PLANE);
    // followers first, the leader last so that its path stays visible on top
    let order = (1..fl.tracks.len()).chain(std::iter::once(0));
    for i in order {
        let (tr, c) = (&fl.tracks[i], color(i));
        chart = chart
            .series(Series::line(tr.p.iter().map(|p| (p[0], p[1])).collect(), c, 5).faded(0.45))
            .series(Series::dashed(dashed[i].clone(), c, (6, 4), 2));
        if let (Some(first), Some(last)) = (tr.p.first(), tr.p.last()) {
            chart = chart
                .series(Series::new(
                    vec![(first[0], first[1])],
                    Mark::Triangle(7),
                    c,
                ))
                .series(Series::new(vec![(last[0], last[1])], Mark::Square(6), c));
        }
    }
    Figure::new(chart).key(keys, note)
}

/// A per-vehicle error over the protocol's time, on a linear axis from 0, with `note`
/// below the plot.
fn vehicle_errors(
    run: &Run,
    title: String,
    y_desc: &str,
    per: &[Vec<(f64, f64)>],
    note: &str,
) -> Figure {
    let t_end = per
        .iter()
        .flatten()
        .map(|p| p.0)
        .fold(0.0, f64::max)
        .max(1e-9);
    let hi = per
        .iter()
        .flatten()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.1;
    // followers first, the leader last (on top, black)
    let order = (1..per.len()).chain(std::iter::once(0));
    let chart = Chart::new(
        title,
        Axis::linear((0.0, t_end)).desc("t (s)"),
        Axis::linear((0.0, hi)).desc(y_desc),
    )
    .frame(Frame {
        y_area: 70,
        ..Frame::TIME
    })
    .extend(events(run, (0.0, hi)))
    .extend(order.map(|i| Series::line(per[i].clone(), color(i), 2).labelled(agent_label(i))));
    Figure::new(chart).key(Vec::new(), note)
}

/// The title, y-axis label and note of the tracking-error figure: what `|p - p_ref|` is
/// taken over, and what it then means.
fn tracking_labels(run: &Run, fl: &Flight) -> (String, String, String) {
    let names = ["x", "y", "z"];
    let axes: Vec<&str> = fl.reference_axes().iter().map(|&a| names[a]).collect();
    let over = axes.join(", ");
    if fl.has_xy_reference() {
        return (
            format!("{}: tracking error |p - p_ref| over {over}", run.name),
            "|p - p_ref| (m)".into(),
            "feedback = reference: p_ref is the agent's state, the ideal double-integrator \
             run, so this is also the deviation from it"
                .into(),
        );
    }
    let what = if axes == ["z"] {
        "height error |z - z_ref|".to_string()
    } else {
        format!("tracking error |p - p_ref| over {over} only")
    };
    (
        format!("{}: {what}", run.name),
        format!("|p - p_ref| over {over} (m)"),
        "feedback = measured: no horizontal position reference (the setpoint is the \
         acceleration); see deviation_from_ideal"
            .into(),
    )
}

/// |p - p_ref| per vehicle over the protocol's time (the paper's Fig. 8 and 14), over the
/// axes that have a position reference: under feedback = "reference" that is also the
/// deviation from the ideal run; under "measured" the height alone.
fn tracking_error(run: &Run, fl: &Flight) -> Figure {
    let (title, y_desc, note) = tracking_labels(run, fl);
    vehicle_errors(run, title, &y_desc, &fl.tracking(), &note)
}

/// What the deviation figure's `p_ideal` is.
const IDEAL_NOTE: &str = "p_ideal: graph.toml flown as the double integrator (the summary's \
    deviation_from_ideal), at the held height";

/// The deviation from the ideal double-integrator run per vehicle, when the vehicles had
/// no horizontal position reference (feedback = "measured"; under "reference" it is the
/// tracking error).
fn deviation_from_ideal(run: &Run, fl: &Flight) -> Figure {
    let title = format!("{}: deviation |p - p_ideal| from the ideal run", run.name);
    vehicle_errors(run, title, "|p - p_ideal| (m)", &fl.deviation(), IDEAL_NOTE)
}

/// Radius of a node of the graph figure, px.
const NODE_R: f64 = 16.0;

/// Node centres of the graph figure: every agent on one circle, the leader at the top. A
/// chord meets a circle only at its two ends, so no straight edge can pass through a node
/// it does not join (with the leader in the middle, an edge between opposite followers
/// ran straight through it).
fn graph_layout(n: usize) -> Vec<(f64, f64)> {
    let (cx, cy, r) = (
        WIDTH as f64 / 2.0,
        HEIGHT as f64 / 2.0 + 10.0,
        HEIGHT as f64 * 0.36,
    );
    (0..=n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / (n + 1) as f64 - std::f64::consts::FRAC_PI_2;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// One line of the graph figure: a one-way edge (drawn with an arrow head at the
/// receiver) or a two-way pair (one line, no arrow), from node edge to node edge.
#[derive(Debug, Clone, PartialEq)]
struct Segment {
    from: usize,
    to: usize,
    both_ways: bool,
    start: (f64, f64),
    end: (f64, f64),
}

fn graph_segments(edges: &[(usize, usize)], pos: &[(f64, f64)]) -> Vec<Segment> {
    let mut out = Vec::new();
    for &(from, to) in edges {
        let both_ways = edges.contains(&(to, from));
        if both_ways && from > to {
            continue;
        }
        let (a, b) = (pos[from], pos[to]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = (dx * dx + dy * dy).sqrt().max(1.0);
        let (ux, uy) = (dx / len, dy / len);
        out.push(Segment {
            from,
            to,
            both_ways,
            start: (a.0 + ux * NODE_R, a.1 + uy * NODE_R),
            end: (b.0 - ux * NODE_R, b.1 - uy * NODE_R),
        });
    }
    out
}

/// The colour of two-way lines, apart from every node's.
const TWO_WAY: RGBColor = RGBColor(120, 60, 170);

/// The communication graph: every agent on a circle, a black arrow per one-way edge, a
/// purple line per two-way pair.
fn graph(run: &Run) -> Figure {
    let n = run.agents.len() - 1;
    let title = format!(
        "{}: communication graph ({} protocol)",
        run.name, run.protocol
    );
    let mut shapes = vec![Shape::Text((20, 15), title, 20)];
    let pos = graph_layout(n);
    let px = |p: (f64, f64)| (p.0.round() as i32, p.1.round() as i32);
    for seg in graph_segments(&run.edges, &pos) {
        let (start, end) = (px(seg.start), px(seg.end));
        if seg.both_ways {
            shapes.push(Shape::Path(vec![start, end], TWO_WAY, 3));
            continue;
        }
        shapes.push(Shape::Path(vec![start, end], BLACK, 2));
        // arrow head at the receiver
        let (dx, dy) = (seg.end.0 - seg.start.0, seg.end.1 - seg.start.1);
        let len = (dx * dx + dy * dy).sqrt().max(1.0);
        let (ux, uy) = (dx / len, dy / len);
        let (hx, hy) = seg.end;
        let (l, w) = (12.0, 5.0);
        let p1 = px((hx - ux * l - uy * w, hy - uy * l + ux * w));
        let p2 = px((hx - ux * l + uy * w, hy - uy * l - ux * w));
        shapes.push(Shape::Polygon(vec![end, p1, p2], BLACK));
    }
    for (i, &p) in pos.iter().enumerate() {
        let p = px(p);
        let text = i.to_string();
        let off = 4 * text.len() as i32;
        shapes.extend([
            Shape::Disc(p, NODE_R as i32, RGBColor(255, 255, 255)),
            Shape::Ring(p, NODE_R as i32, color(i), 3),
            Shape::Text((p.0 - off, p.1 - 8), text, 16),
        ]);
    }
    shapes.push(Shape::Text(
        (20, HEIGHT as i32 - 25),
        "black arrow j -> i: i receives j; purple line: both ways; 0 = leader".to_string(),
        14,
    ));
    Figure::sketch(shapes)
}

/// A vehicle figure of a run, blank where the run has no vehicles (its row in
/// [`FIGURES`] draws it only where it has).
fn with_flight(run: &Run, draw: fn(&Run, &Flight) -> Figure) -> Figure {
    run.flight
        .as_ref()
        .map_or_else(|| Figure::sketch(Vec::new()), |fl| draw(run, fl))
}

/// One figure of a run directory.
struct Plot {
    /// its file name in `figures/`, without the extension
    stem: &'static str,
    /// whether this run has it
    drawn_for: fn(&Run) -> bool,
    /// what it shows
    figure: fn(&Run) -> Figure,
}

/// Every figure of a run, in the order they are written, one row each (its comment says
/// what it draws): a new figure is its function and a row here.
const FIGURES: &[Plot] = &[
    // the formation in the plane, the paper's trajectory plots
    Plot {
        stem: "trajectories",
        drawn_for: |_| true,
        figure: trajectories,
    },
    // |e_i| on a log axis, Fig. 6 and 11
    Plot {
        stem: "errors",
        drawn_for: |_| true,
        figure: errors,
    },
    // the observer of the leader's input bound, Fig. 4
    Plot {
        stem: "gamma_hat",
        drawn_for: |_| true,
        figure: gamma_hat,
    },
    // the inputs against their bounds, Fig. 5 and 10
    Plot {
        stem: "inputs",
        drawn_for: |_| true,
        figure: inputs,
    },
    // the adaptive gains, Fig. 12: the static protocol has none
    Plot {
        stem: "alpha",
        drawn_for: |run| run.protocol == "adaptive",
        figure: alpha,
    },
    // the communication graph
    Plot {
        stem: "graph",
        drawn_for: |_| true,
        figure: graph,
    },
    // a quadrotor run: the flown paths against their references or the ideal run, Fig.
    // 7b and 13b
    Plot {
        stem: "flight_paths",
        drawn_for: |run| run.flight.is_some(),
        figure: |run| with_flight(run, flight_paths),
    },
    // |p - p_ref| per vehicle over time, Fig. 8 and 14, over the axes with a position
    // reference (none under feedback = "measured" in 3-D)
    Plot {
        stem: "tracking_error",
        drawn_for: |run| {
            run.flight
                .as_ref()
                .is_some_and(|f| !f.reference_axes().is_empty())
        },
        figure: |run| with_flight(run, tracking_error),
    },
    // |p - p_ideal| per vehicle over time, where it is not the tracking error: feedback =
    // "measured", with the ideal run recomputed
    Plot {
        stem: "deviation_from_ideal",
        drawn_for: |run| {
            run.flight
                .as_ref()
                .is_some_and(|f| !f.has_xy_reference() && f.ideal.is_some())
        },
        figure: |run| with_flight(run, deviation_from_ideal),
    },
];

/// Draws every figure of `run_dir` into `run_dir/figures/` and returns the files written.
/// `facts` are its summary's; `ideal` computes the ideal double-integrator run (the run's
/// `graph.toml` flown again), asked for only by a quadrotor run without a horizontal
/// position reference (`feedback = "measured"`), `None` when it cannot be flown.
pub fn plot_run(
    run_dir: &Path,
    facts: RunFacts,
    ideal: impl FnOnce() -> Option<Ideal>,
) -> Result<Vec<PathBuf>, PlotError> {
    let run = read::load(run_dir, facts, ideal)?;
    if run.agents.iter().any(|s| s.t.is_empty()) {
        return Err(PlotError::input(
            &run_dir.join("trajectory.csv"),
            "an agent has no rows",
        ));
    }
    let dir = run_dir.join("figures");
    std::fs::create_dir_all(&dir).map_err(|e| PlotError::input(&dir, e))?;
    let mut out = Vec::new();
    for fig in FIGURES.iter().filter(|f| (f.drawn_for)(&run)) {
        out.extend((fig.figure)(&run).write(&dir, fig.stem)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges_of(graph: &str) -> (usize, Vec<(usize, usize)>) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../graphs")
            .join(graph);
        let swarm = topology::Swarm::load(&path).unwrap();
        let edges = swarm.graph.edges().iter().map(|e| (e.from, e.to)).collect();
        (swarm.n(), edges)
    }

    /// Distance from `p` to the segment `a`-`b`.
    fn dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let t = (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
    }

    #[test]
    fn each_drawn_segment_joins_exactly_the_nodes_of_one_edge() {
        for g in [
            "paper-static.toml",
            "paper-static-flight.toml",
            "paper-adaptive.toml",
            "paper-adaptive-flight.toml",
        ] {
            let (n, edges) = edges_of(g);
            let pos = graph_layout(n);
            let segs = graph_segments(&edges, &pos);
            let pairs: usize = edges
                .iter()
                .filter(|&&(a, b)| !edges.contains(&(b, a)) || a < b)
                .count();
            assert_eq!(segs.len(), pairs, "{g}: one line per edge or two-way pair");
            for s in &segs {
                // its ends sit on the rims of exactly its two nodes
                for (end, node) in [(s.start, s.from), (s.end, s.to)] {
                    let near: Vec<usize> = (0..=n)
                        .filter(|&i| {
                            let d =
                                ((pos[i].0 - end.0).powi(2) + (pos[i].1 - end.1).powi(2)).sqrt();
                            d <= NODE_R + 1.0
                        })
                        .collect();
                    assert_eq!(near, vec![node], "{g}: {s:?}");
                }
                // and it passes no other node
                for (i, &p) in pos.iter().enumerate() {
                    if i != s.from && i != s.to {
                        assert!(
                            dist(p, s.start, s.end) > 2.0 * NODE_R,
                            "{g}: {s:?} passes node {i}"
                        );
                    }
                }
                // a two-way line stands for both directions, a one-way one for its own
                assert!(edges.contains(&(s.from, s.to)));
                assert_eq!(s.both_ways, edges.contains(&(s.to, s.from)), "{g}: {s:?}");
            }
        }
    }

    #[test]
    fn the_paper_graphs_draw_as_the_text_says() {
        // paper-adaptive: 2 -> 4 is one-way from 2 to 4, and no edge touches 0 but 0 -> 1
        let (n, edges) = edges_of("paper-adaptive.toml");
        let segs = graph_segments(&edges, &graph_layout(n));
        assert!(segs
            .iter()
            .any(|s| (s.from, s.to, s.both_ways) == (2, 4, false)));
        let at_leader: Vec<(usize, usize)> = segs
            .iter()
            .filter(|s| s.from == 0 || s.to == 0)
            .map(|s| (s.from, s.to))
            .collect();
        assert_eq!(at_leader, vec![(0, 1)]);
        // paper-static: 1 -- 3 and 2 -- 4 are two-way lines between followers
        let (n, edges) = edges_of("paper-static.toml");
        let segs = graph_segments(&edges, &graph_layout(n));
        for (a, b) in [(1, 3), (2, 4), (1, 2)] {
            assert!(segs
                .iter()
                .any(|s| (s.from, s.to, s.both_ways) == (a, b, true)));
        }
    }

    #[test]
    fn errors_use_the_offsets_of_the_epoch_in_force_at_each_row() {
        // a leader at rest at the origin, one follower sitting at (1, 0) throughout; its
        // offset is (1, 0) in epoch 0 and (0, 1) from the second row on (a live edit)
        let at_rest = |p: Vec<f64>, epoch: Vec<u32>| Recorded {
            t: vec![0.0, 1.0, 2.0],
            p: vec![p.clone(); 3],
            x: vec![[p, vec![0.0, 0.0]].concat(); 3],
            u: vec![vec![0.0, 0.0]; 3],
            gamma_hat: vec![1.0; 3],
            alpha: vec![f64::NAN; 3],
            epoch,
        };
        let run = Run {
            name: "t".into(),
            protocol: "adaptive".into(),
            dim: 2,
            gamma: 1.0,
            delta: 3.0,
            edges: vec![(0, 1)],
            epoch_offsets: vec![vec![vec![], vec![1.0, 0.0]], vec![vec![], vec![0.0, 1.0]]],
            events: vec![(1.0, "epoch 1".into(), false)],
            agents: vec![
                at_rest(vec![0.0, 0.0], vec![0, 1, 1]),
                at_rest(vec![1.0, 0.0], vec![0, 1, 1]),
            ],
            flight: None,
        };
        let e = errors_of(&run);
        assert_eq!(e[0][0], (0.0, 1e-12), "in formation under epoch 0");
        assert!(
            (e[0][1].1 - 2f64.sqrt()).abs() < 1e-12,
            "off the new shape by sqrt 2"
        );
        assert!((e[0][2].1 - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_moving_window_brackets_the_series() {
        let t: Vec<f64> = (0..10).map(f64::from).collect();
        let v: Vec<f64> = (0..10)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let w = moving(&t, &v, 1.0);
        assert_eq!(w[5], (5.0, -1.0, 1.0 / 3.0, 1.0));
        assert_eq!(w[0], (0.0, -1.0, 0.0, 1.0));
    }
}
