//! Figures of a run directory, drawn with plotters into `RUN_DIR/figures/` as SVG and PNG:
//! the formation in the plane (the paper's trajectory plots), the consensus errors on a log
//! axis (Fig. 6, 11), gamma_hat (Fig. 4), the inputs with their bounds (Fig. 5, 10), alpha
//! (Fig. 12) and the graph. Everything comes from `trajectory.csv` and `summary.json`, so
//! any mode's run can be drawn, and re-drawn later. A quadrotor run (`vehicles.csv`) adds
//! the flown paths against their references (Fig. 7b, 13b) and each vehicle's tracking
//! error over time (Fig. 8, 14); under `feedback = "measured"`, where the vehicles have
//! no horizontal position reference, the paths are drawn against the ideal
//! double-integrator run, recomputed from the run's `graph.toml` as the plant computed it
//! beside the flight, and the deviation from it is a figure of its own.

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use thiserror::Error;

/// Why a run directory could not be drawn.
#[derive(Debug, Error)]
pub enum PlotError {
    /// A file of the run directory is missing or unreadable.
    #[error("{path}: {msg}")]
    Input {
        /// the file
        path: String,
        /// what is wrong
        msg: String,
    },
    /// plotters failed to draw or write a figure.
    #[error("drawing {figure}: {msg}")]
    Draw {
        /// the figure
        figure: String,
        /// plotters' error
        msg: String,
    },
}

const WIDTH: u32 = 800;
const HEIGHT: u32 = 520;
pub(crate) const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid; if registration failed, text would only be missing.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// One agent's recorded series.
#[derive(Debug, Default, Clone)]
struct Series {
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
    agents: Vec<Series>,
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

/// What the vehicle figures are drawn from.
struct Flight {
    /// index = agent id
    tracks: Vec<Track>,
    /// the ideal double-integrator run's position of every agent at every tick (index =
    /// agent id, then tick), lifted to the held height: computed only when the formation
    /// rows have no horizontal position reference to compare with, `None` when the run's
    /// `graph.toml` could not be flown again
    ideal: Option<Vec<Vec<[f64; 3]>>>,
    /// the control period, to find a row's tick in `ideal`
    dt: f64,
}

impl Flight {
    /// Whether the vehicles' formation rows have a horizontal position reference: the
    /// agents' states under `feedback = "reference"`, none under `"measured"`.
    fn has_xy_reference(&self) -> bool {
        self.tracks.iter().any(|tr| {
            tr.phase
                .iter()
                .zip(&tr.r)
                .any(|(ph, r)| *ph == Phase::Formation && r[0].is_some() && r[1].is_some())
        })
    }

    /// The axes (0 = x, 1 = y, 2 = z) that have a position reference in some formation row.
    fn reference_axes(&self) -> Vec<usize> {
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
    fn tracking(&self) -> Vec<Vec<(f64, f64)>> {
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
    fn deviation(&self) -> Vec<Vec<(f64, f64)>> {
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

/// Reads `dir/vehicles.csv`, `None` when the run has none (not a quadrotor run). A file
/// cut mid-write is read to its last whole tick.
fn load_flight(dir: &Path, n: usize, dt: f64) -> Result<Option<Flight>, PlotError> {
    let path = dir.join("vehicles.csv");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(input_err(&path, e)),
    };
    let text = text.rfind('\n').map_or("", |end| &text[..end]);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| input_err(&path, format!("header lacks {name}")))
    };
    let (tc, ac, phc) = (col("t")?, col("agent")?, col("phase")?);
    let pc = [col("px")?, col("py")?, col("pz")?];
    let rc = [col("ref_px")?, col("ref_py")?, col("ref_pz")?];
    let mut tracks = vec![Track::default(); n + 1];
    for (k, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = || input_err(&path, format!("line {}: not a vehicles row", k + 2));
        let f = |i: usize| cells.get(i).and_then(|c| c.parse::<f64>().ok());
        let agent = cells
            .get(ac)
            .and_then(|c| c.parse::<usize>().ok())
            .ok_or_else(bad)?;
        let tr = tracks.get_mut(agent).ok_or_else(bad)?;
        tr.t.push(f(tc).ok_or_else(bad)?);
        tr.phase.push(match cells.get(phc).copied() {
            Some("takeoff") => Phase::Takeoff,
            Some("formation") => Phase::Formation,
            Some("land") => Phase::Land,
            _ => return Err(bad()),
        });
        let mut p = [0.0; 3];
        for (a, &c) in pc.iter().enumerate() {
            p[a] = f(c).ok_or_else(bad)?;
        }
        tr.p.push(p);
        // an empty field is an absent setpoint term
        tr.r.push(rc.map(f));
    }
    let whole = tracks.iter().map(|tr| tr.t.len()).min().unwrap_or(0);
    for tr in &mut tracks {
        tr.t.truncate(whole);
        tr.phase.truncate(whole);
        tr.p.truncate(whole);
        tr.r.truncate(whole);
    }
    let mut flight = Flight {
        tracks,
        ideal: None,
        dt,
    };
    if !flight.has_xy_reference() {
        flight.ideal = ideal_run(dir);
    }
    Ok(Some(flight))
}

/// The ideal run the plant compares the vehicles with (crate::vehicles): the run's
/// `graph.toml` flown again as the double integrator, every agent's position at every
/// tick, at the held height for `dim = 2`. `None` when the file cannot be read or flown.
fn ideal_run(dir: &Path) -> Option<Vec<Vec<[f64; 3]>>> {
    let swarm = topology::Swarm::load(dir.join(crate::record::GRAPH_COPY)).ok()?;
    let altitude = swarm.vehicle.as_ref()?.altitude;
    let mut ideal = swarm;
    ideal.model = topology::Model::DoubleIntegrator;
    ideal.vehicle = None;
    topology::with_dims!(ideal.model, ideal.dim, |D, N| ideal_positions::<D, N>(
        &ideal, altitude
    ))
}

fn ideal_positions<const D: usize, const N: usize>(
    swarm: &topology::Swarm,
    altitude: Option<f64>,
) -> Option<Vec<Vec<[f64; 3]>>> {
    let mut run = crate::reference::InProcess::<D, N>::new(swarm).ok()?;
    let ticks = swarm.ticks();
    let mut out = vec![Vec::with_capacity(ticks as usize + 1); swarm.n() + 1];
    for k in 0..=ticks {
        run.compute(k);
        for (o, x) in out.iter_mut().zip(&run.plant.x) {
            let z = if D > 2 { x[2] } else { altitude.unwrap_or(0.0) };
            o.push([x[0], x[1], z]);
        }
        if k < ticks {
            run.advance(k).ok()?;
        }
    }
    Some(out)
}

fn input_err(path: &Path, msg: impl ToString) -> PlotError {
    PlotError::Input {
        path: path.display().to_string(),
        msg: msg.to_string(),
    }
}

fn load(dir: &Path) -> Result<Run, PlotError> {
    let sp = dir.join("summary.json");
    let s = crate::summary::Summary::load(dir).map_err(|e| input_err(&sp, e))?;
    let (n, dim) = (s.n, s.dim);
    let edges = s.edges.iter().map(|e| (e[0], e[1])).collect();
    let per_agent = |offsets: &[Vec<f64>]| -> Vec<Vec<f64>> {
        std::iter::once(Vec::new())
            .chain((0..n).map(|i| offsets.get(i).cloned().unwrap_or_else(|| vec![0.0; dim])))
            .collect()
    };
    let mut epoch_offsets = vec![per_agent(&s.initial_offsets)];
    let mut events = Vec::new();
    for e in &s.epochs {
        while epoch_offsets.len() < e.epoch as usize {
            let last = epoch_offsets.last().cloned().unwrap_or_default();
            epoch_offsets.push(last);
        }
        epoch_offsets.push(per_agent(&e.offsets));
        events.push((e.t, format!("epoch {}", e.epoch), false));
    }
    for f in &s.faults {
        events.push((f.t, format!("{} {}", f.who(), f.event.as_str()), true));
    }
    let tp = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&tp).map_err(|e| input_err(&tp, e))?;
    // a plant killed mid-write leaves half a line: draw the complete ones
    let text = text.rfind('\n').map_or("", |end| &text[..end]);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let pcols: Vec<usize> = ["px", "py", "pz"].iter().filter_map(|c| col(c)).collect();
    let vcols: Vec<usize> = ["vx", "vy", "vz"].iter().filter_map(|c| col(c)).collect();
    let ucols: Vec<usize> = ["ux", "uy", "uz"].iter().filter_map(|c| col(c)).collect();
    let (Some(gcol), Some(acol)) = (col("gamma_hat"), col("alpha")) else {
        return Err(input_err(&tp, "header lacks gamma_hat or alpha"));
    };
    let ecol = col("epoch");
    let mut agents = vec![Series::default(); n + 1];
    for (k, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = || input_err(&tp, format!("line {}: not a trajectory row", k + 2));
        let f = |i: usize| cells.get(i).and_then(|c| c.parse::<f64>().ok());
        let agent = cells
            .get(1)
            .and_then(|c| c.parse::<usize>().ok())
            .ok_or_else(bad)?;
        let a = agents.get_mut(agent).ok_or_else(bad)?;
        a.t.push(f(0).ok_or_else(bad)?);
        let p: Vec<f64> = pcols.iter().filter_map(|&c| f(c)).collect();
        let mut x = p.clone();
        x.extend(vcols.iter().filter_map(|&c| f(c)));
        a.p.push(p);
        a.x.push(x);
        a.u.push(ucols.iter().filter_map(|&c| f(c)).collect());
        a.gamma_hat.push(f(gcol).unwrap_or(f64::NAN));
        a.alpha.push(f(acol).unwrap_or(f64::NAN));
        a.epoch.push(
            ecol.and_then(|c| cells.get(c))
                .and_then(|c| c.parse().ok())
                .unwrap_or(0),
        );
    }
    // and whole ticks only: every agent up to the last tick all of them have
    let whole = agents.iter().map(|a| a.t.len()).min().unwrap_or(0);
    for a in &mut agents {
        a.t.truncate(whole);
        a.p.truncate(whole);
        a.x.truncate(whole);
        a.u.truncate(whole);
        a.gamma_hat.truncate(whole);
        a.alpha.truncate(whole);
        a.epoch.truncate(whole);
    }
    let flight = load_flight(dir, n, s.dt)?;
    Ok(Run {
        name: s.name,
        protocol: s.protocol,
        dim,
        gamma: s.gamma,
        delta: s.delta,
        edges,
        epoch_offsets,
        events,
        agents,
        flight,
    })
}

pub(crate) fn color(i: usize) -> RGBColor {
    if i == 0 {
        return RGBColor(0, 0, 0);
    }
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    palette[(i - 1) % palette.len()]
}

fn label(i: usize) -> String {
    if i == 0 {
        "leader".into()
    } else {
        format!("follower {i}")
    }
}

/// Draws on an SVG and a PNG of the same figure.
pub(crate) fn both(
    dir: &Path,
    stem: &str,
    mut draw: impl FnMut(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
    mut draw_png: impl FnMut(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<Vec<PathBuf>, PlotError> {
    let err = |msg: String| PlotError::Draw {
        figure: stem.to_string(),
        msg,
    };
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    {
        let root = SVGBackend::new(&svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        draw(&root).map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    {
        let root = BitMapBackend::new(&png, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        draw_png(&root).map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(vec![svg, png])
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

macro_rules! plot_fn {
    ($name:ident, $body:expr) => {
        fn $name<DB: DrawingBackend>(run: &Run, root: &DrawingArea<DB, Shift>) -> Result<(), String>
        where
            DB::ErrorType: 'static,
        {
            #[allow(clippy::redundant_closure_call)]
            ($body)(run, root).map_err(|e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string())
        }
    };
}

/// The instants, as fractions of the run, at which the figure joins the leader to each
/// follower.
const FORMATION_AT: [f64; 4] = [0.0, 0.25, 0.5, 1.0];

/// Positions in one plane (axes `a`, `b`), with grey lines from the leader to each
/// follower at a few instants: the formation's shape as it forms.
fn plane<DB: DrawingBackend>(
    run: &Run,
    area: &DrawingArea<DB, Shift>,
    a: usize,
    b: usize,
    title: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let axes = ["x", "y", "z"];
    let xr = range(run.agents.iter().flat_map(|s| s.p.iter().map(|p| p[a])));
    let yr = range(run.agents.iter().flat_map(|s| s.p.iter().map(|p| p[b])));
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 18))
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc(format!("p{} (m)", axes[a]))
        .y_desc(format!("p{} (m)", axes[b]))
        .label_style((FONT, 14))
        .draw()?;
    let rows = run.agents[0].t.len();
    let grey = RGBColor(170, 170, 170);
    for frac in FORMATION_AT {
        let k = ((rows.saturating_sub(1)) as f64 * frac) as usize;
        let Some(l) = run.agents[0].p.get(k) else {
            continue;
        };
        for s in &run.agents[1..] {
            if let Some(p) = s.p.get(k) {
                chart.draw_series(LineSeries::new(
                    [(l[a], l[b]), (p[a], p[b])],
                    grey.stroke_width(1),
                ))?;
            }
        }
    }
    // followers first, the leader last so that its path stays visible on top
    let order = (1..run.agents.len()).chain(std::iter::once(0));
    for i in order {
        let s = &run.agents[i];
        let c = color(i);
        chart.draw_series(LineSeries::new(
            s.p.iter().map(|p| (p[a], p[b])),
            c.stroke_width(2),
        ))?;
        if let (Some(first), Some(last)) = (s.p.first(), s.p.last()) {
            chart.draw_series(std::iter::once(Circle::new(
                (first[a], first[b]),
                5,
                c.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(Cross::new(
                (last[a], last[b]),
                6,
                c.stroke_width(2),
            )))?;
        }
    }
    Ok(())
}

/// The legend of the trajectory figure, in a strip of its own below the plot, where it
/// covers no data.
fn legend_strip<DB: DrawingBackend>(
    run: &Run,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut x = 20;
    let mut y = 6;
    let grey = RGBColor(170, 170, 170);
    let mut items: Vec<(String, RGBColor)> = (0..run.agents.len())
        .map(|i| (label(i), color(i)))
        .collect();
    items.push(("leader to followers at 0, 1/4, 1/2, end".into(), grey));
    for (text, c) in items {
        let w = 34 + 8 * text.len() as i32;
        if x + w > WIDTH as i32 - 10 {
            x = 20;
            y += 18;
        }
        area.draw(&PathElement::new(
            vec![(x, y + 7), (x + 22, y + 7)],
            c.stroke_width(3),
        ))?;
        area.draw(&Text::new(text, (x + 28, y), (FONT, 13).into_font()))?;
        x += w;
    }
    Ok(())
}

plot_fn!(trajectories, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let rows = 1 + (run.agents.len() as u32 + 1) / 6;
    let (plot, strip) = root.split_vertically(HEIGHT - 18 * rows - 10);
    if run.dim == 3 {
        let (l, r) = plot.split_horizontally(WIDTH / 2);
        plane(
            run,
            &l,
            0,
            1,
            &format!("{}: x-y (o start, x end)", run.name),
        )?;
        plane(run, &r, 0, 2, "x-z")?;
    } else {
        plane(
            run,
            &plot,
            0,
            1,
            &format!("{}: trajectories (o start, x end)", run.name),
        )?;
    }
    legend_strip(run, &strip)
});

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

/// Marks every graph epoch (blue, dashed) and every fault (red, dotted) on a time axis,
/// labelled at the top of the plot.
fn mark_events<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    run: &Run,
    (lo, hi): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (t, label, fault) in &run.events {
        let c = if *fault {
            RGBColor(200, 30, 30)
        } else {
            RGBColor(40, 90, 200)
        };
        let (dash, gap) = if *fault { (2, 3) } else { (6, 4) };
        chart.draw_series(DashedLineSeries::new(
            vec![(*t, lo), (*t, hi)],
            dash,
            gap,
            c.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            label.clone(),
            (*t, hi),
            (FONT, 11).into_font().color(&c),
        )))?;
    }
    Ok(())
}

plot_fn!(errors, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let per = errors_of(run);
    let t_end = run.agents[0].t.last().copied().unwrap_or(1.0);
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
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{}: consensus errors |e_i| = |xbar_i - x_0|", run.name),
            (FONT, 20),
        )
        .margin(10)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, (lo * 0.5..hi * 2.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("|e_i| (m, m/s)")
        .label_style((FONT, 14))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    mark_events(&mut chart, run, (lo * 0.5, hi * 2.0))?;
    for (i, p) in per.iter().enumerate() {
        let c = color(i + 1);
        chart
            .draw_series(LineSeries::new(p.iter().copied(), c.stroke_width(1)))?
            .label(label(i + 1))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .draw_series(LineSeries::new(max, BLACK.stroke_width(2)))?
        .label("max_i |e_i|")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
});

fn time_series<DB: DrawingBackend>(
    run: &Run,
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    value: impl Fn(&Series, usize) -> f64,
    guides: &[(f64, &str)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let t_end = run.agents[0].t.last().copied().unwrap_or(1.0);
    let yr = range(
        run.agents[1..]
            .iter()
            .flat_map(|s| (0..s.t.len()).map(|k| value(s, k)))
            .chain(guides.iter().map(|g| g.0)),
    );
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 20))
        .margin(10)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .draw()?;
    mark_events(&mut chart, run, yr)?;
    for (g, name) in guides {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, *g), (t_end, *g)],
                8,
                5,
                BLACK.stroke_width(1),
            ))?
            .label(*name)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    }
    for (i, s) in run.agents.iter().enumerate().skip(1) {
        let c = color(i);
        chart
            .draw_series(LineSeries::new(
                (0..s.t.len()).map(|k| (s.t[k], value(s, k))),
                c.stroke_width(2),
            ))?
            .label(label(i))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// What a line of the vehicle figures' legend strip shows.
#[derive(Clone, Copy)]
enum Key {
    /// an agent's colour
    Agent(RGBColor),
    /// the flown path: a wide pale line
    Flown,
    /// the reference or the ideal run: a dashed line
    Dashed,
    /// where a vehicle took off
    Takeoff,
    /// where it landed
    Landing,
}

/// A legend strip below a vehicle figure's plot, then `note` on a line of its own.
fn key_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[(String, Key)],
    note: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (mut x, mut y) = (20, 6);
    let grey = RGBColor(110, 110, 110);
    for (text, key) in items {
        let w = 34 + 8 * text.len() as i32;
        if x + w > WIDTH as i32 - 10 {
            x = 20;
            y += 18;
        }
        let (a, b, m) = ((x, y + 7), (x + 22, y + 7), (x + 11, y + 7));
        match key {
            Key::Agent(c) => area.draw(&PathElement::new(vec![a, b], c.stroke_width(3)))?,
            Key::Flown => area.draw(&PathElement::new(
                vec![a, b],
                grey.mix(0.45).stroke_width(5),
            ))?,
            Key::Dashed => area.draw(&plotters::element::DashedPathElement::new(
                vec![a, b],
                5,
                3,
                grey.stroke_width(2),
            ))?,
            Key::Takeoff => area.draw(&TriangleMarker::new(m, 6, grey.filled()))?,
            Key::Landing => area.draw(&Rectangle::new(
                [(m.0 - 5, m.1 - 5), (m.0 + 5, m.1 + 5)],
                grey.stroke_width(2),
            ))?,
        }
        area.draw(&Text::new(
            text.clone(),
            (x + 28, y),
            (FONT, 13).into_font(),
        ))?;
        x += w;
    }
    if !note.is_empty() {
        area.draw(&Text::new(
            note.to_string(),
            (20, y + 20),
            (FONT, 13).into_font(),
        ))?;
    }
    Ok(())
}

/// The rows a legend strip of `items` and a note take, in pixels.
fn strip_height(items: &[(String, Key)], note: &str) -> u32 {
    let mut lines = 1;
    let mut x = 20;
    for (text, _) in items {
        let w = 34 + 8 * text.len() as i32;
        if x + w > WIDTH as i32 - 10 {
            x = 20;
            lines += 1;
        }
        x += w;
    }
    18 * (lines + u32::from(!note.is_empty())) + 12
}

/// The agents' entries of a legend strip.
fn agent_keys(n: usize) -> Vec<(String, Key)> {
    (0..=n).map(|i| (label(i), Key::Agent(color(i)))).collect()
}

// The flown paths in the plane against what the vehicles were to fly (the paper's Fig. 7b
// and 13b): under feedback = "reference" the position references they were given, under
// "measured" (no horizontal reference) the ideal double-integrator run.
plot_fn!(flight_paths, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let Some(fl) = &run.flight else {
        return Ok(());
    };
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
    let mut items = agent_keys(fl.tracks.len() - 1);
    items.push(("flown".into(), Key::Flown));
    if !dashed_key.is_empty() {
        items.push((dashed_key.into(), Key::Dashed));
    }
    items.push(("take-off".into(), Key::Takeoff));
    items.push(("landing".into(), Key::Landing));
    let (plot, strip) = root.split_vertically(HEIGHT - strip_height(&items, note));
    let xs = fl.tracks.iter().flat_map(|tr| tr.p.iter().map(|p| p[0]));
    let ys = fl.tracks.iter().flat_map(|tr| tr.p.iter().map(|p| p[1]));
    let xr = range(xs.chain(dashed.iter().flatten().map(|p| p.0)));
    let yr = range(ys.chain(dashed.iter().flatten().map(|p| p.1)));
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, (FONT, 18))
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc("px (m)")
        .y_desc("py (m)")
        .label_style((FONT, 14))
        .draw()?;
    // followers first, the leader last so that its path stays visible on top
    let order = (1..fl.tracks.len()).chain(std::iter::once(0));
    for i in order {
        let (tr, c) = (&fl.tracks[i], color(i));
        chart.draw_series(LineSeries::new(
            tr.p.iter().map(|p| (p[0], p[1])),
            c.mix(0.45).stroke_width(5),
        ))?;
        chart.draw_series(DashedLineSeries::new(
            dashed[i].iter().copied(),
            6,
            4,
            c.stroke_width(2),
        ))?;
        if let (Some(first), Some(last)) = (tr.p.first(), tr.p.last()) {
            chart.draw_series(std::iter::once(TriangleMarker::new(
                (first[0], first[1]),
                7,
                c.filled(),
            )))?;
            chart.draw_series(std::iter::once(
                EmptyElement::at((last[0], last[1]))
                    + Rectangle::new([(-6, -6), (6, 6)], c.stroke_width(2)),
            ))?;
        }
    }
    key_strip(&strip, &items, note)
});

/// A per-vehicle error over the protocol's time, on a linear axis from 0, with `note`
/// below the plot.
fn vehicle_errors<DB: DrawingBackend>(
    run: &Run,
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    per: &[Vec<(f64, f64)>],
    note: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let rows = 1 + u32::from(!note.is_empty());
    let (plot, strip) = root.split_vertically(HEIGHT - 18 * rows - 6);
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
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, (FONT, 18))
        .margin(10)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, 0.0..hi)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .draw()?;
    mark_events(&mut chart, run, (0.0, hi))?;
    // followers first, the leader last (on top, black)
    let order = (1..per.len()).chain(std::iter::once(0));
    for i in order {
        let c = color(i);
        chart
            .draw_series(LineSeries::new(per[i].iter().copied(), c.stroke_width(2)))?
            .label(label(i))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    if !note.is_empty() {
        strip.draw(&Text::new(
            note.to_string(),
            (20, 4),
            (FONT, 13).into_font(),
        ))?;
    }
    Ok(())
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

// |p - p_ref| per vehicle over the protocol's time (the paper's Fig. 8 and 14), over the
// axes that have a position reference: under feedback = "reference" that is also the
// deviation from the ideal run; under "measured" the height alone.
plot_fn!(
    tracking_error,
    |run: &Run, root: &DrawingArea<DB, Shift>| {
        let Some(fl) = &run.flight else {
            return Ok(());
        };
        let (title, y_desc, note) = tracking_labels(run, fl);
        vehicle_errors(run, root, &title, &y_desc, &fl.tracking(), &note)
    }
);

/// What the deviation figure's `p_ideal` is.
const IDEAL_NOTE: &str = "p_ideal: graph.toml flown as the double integrator (the summary's \
    deviation_from_ideal), at the held height";

// The deviation from the ideal double-integrator run per vehicle, when the vehicles had no
// horizontal position reference (feedback = "measured"; under "reference" it is the
// tracking error).
plot_fn!(
    deviation_from_ideal,
    |run: &Run, root: &DrawingArea<DB, Shift>| {
        let Some(fl) = &run.flight else {
            return Ok(());
        };
        let title = format!("{}: deviation |p - p_ideal| from the ideal run", run.name);
        let y_desc = "|p - p_ideal| (m)";
        vehicle_errors(run, root, &title, y_desc, &fl.deviation(), IDEAL_NOTE)
    }
);

plot_fn!(gamma_hat, |run: &Run, root: &DrawingArea<DB, Shift>| {
    time_series(
        run,
        root,
        &format!("{}: observer of the leader's input bound (eq. 4)", run.name),
        "gamma_hat_i",
        |s, k| s.gamma_hat[k],
        &[(run.gamma, "gamma")],
    )
});

plot_fn!(alpha, |run: &Run, root: &DrawingArea<DB, Shift>| {
    time_series(
        run,
        root,
        &format!("{}: adaptive gains alpha_i (eq. 16)", run.name),
        "alpha_i",
        |s, k| s.alpha[k],
        &[],
    )
});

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

plot_fn!(inputs, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let (top, bottom) = root.split_vertically(HEIGHT * 2 / 5);
    let t_end = run.agents[0].t.last().copied().unwrap_or(1.0);
    let axes = ["x", "y", "z"];
    // leader, with +-gamma
    let g = run.gamma;
    let mut chart = ChartBuilder::on(&top)
        .caption(
            format!("{}: leader input u_0 (bound gamma = {g})", run.name),
            (FONT, 18),
        )
        .margin(8)
        .margin_right(28)
        .x_label_area_size(30)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, -g * 1.2..g * 1.2)?;
    chart
        .configure_mesh()
        .y_desc("u_0 (m/s^2)")
        .label_style((FONT, 13))
        .draw()?;
    for b in [g, -g] {
        chart.draw_series(DashedLineSeries::new(
            vec![(0.0, b), (t_end, b)],
            8,
            5,
            BLACK.stroke_width(1),
        ))?;
    }
    let l = &run.agents[0];
    for (k, axis) in axes.iter().enumerate().take(run.dim) {
        let c = color(k + 1);
        chart
            .draw_series(LineSeries::new(
                (0..l.t.len()).map(|r| (l.t[r], l.u[r][k])),
                c.stroke_width(2),
            ))?
            .label(format!("u_0{axis}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    // followers: the largest component |u_i|_inf after saturation, against Delta and
    // gamma; a moving band (min to max) with its mean
    let d = run.delta;
    let half = (t_end / 200.0).max(1e-3);
    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            format!(
                "followers |u_i|_inf after saturation: mean and min-max over {:.2} s (Delta = {d})",
                2.0 * half
            ),
            (FONT, 16),
        )
        .margin(8)
        .margin_right(28)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, 0.0..d * 1.1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("|u_i|_inf (m/s^2)")
        .label_style((FONT, 13))
        .draw()?;
    for (b, name) in [(d, "Delta"), (g, "gamma")] {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, b), (t_end, b)],
                8,
                5,
                RGBColor(120, 120, 120).stroke_width(1),
            ))?
            .label(name)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
    }
    mark_events(&mut chart, run, (0.0, d * 1.1))?;
    for (i, s) in run.agents.iter().enumerate().skip(1) {
        let c = color(i);
        let norm: Vec<f64> =
            s.u.iter()
                .map(|u| u.iter().fold(0.0f64, |m, v| m.max(v.abs())))
                .collect();
        let w = moving(&s.t, &norm, half);
        let mut band: Vec<(f64, f64)> = w.iter().map(|r| (r.0, r.3)).collect();
        band.extend(w.iter().rev().map(|r| (r.0, r.1)));
        chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled())))?;
        chart
            .draw_series(LineSeries::new(
                w.iter().map(|r| (r.0, r.2)),
                c.stroke_width(2),
            ))?
            .label(label(i))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
});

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

plot_fn!(graph, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let n = run.agents.len() - 1;
    let title = format!(
        "{}: communication graph ({} protocol)",
        run.name, run.protocol
    );
    root.draw(&Text::new(title, (20, 15), (FONT, 20).into_font()))?;
    let pos = graph_layout(n);
    let px = |p: (f64, f64)| (p.0.round() as i32, p.1.round() as i32);
    for seg in graph_segments(&run.edges, &pos) {
        let (start, end) = (px(seg.start), px(seg.end));
        if seg.both_ways {
            root.draw(&PathElement::new(vec![start, end], TWO_WAY.stroke_width(3)))?;
            continue;
        }
        root.draw(&PathElement::new(vec![start, end], BLACK.stroke_width(2)))?;
        // arrow head at the receiver
        let (dx, dy) = (seg.end.0 - seg.start.0, seg.end.1 - seg.start.1);
        let len = (dx * dx + dy * dy).sqrt().max(1.0);
        let (ux, uy) = (dx / len, dy / len);
        let (hx, hy) = seg.end;
        let (l, w) = (12.0, 5.0);
        let p1 = px((hx - ux * l - uy * w, hy - uy * l + ux * w));
        let p2 = px((hx - ux * l + uy * w, hy - uy * l - ux * w));
        root.draw(&Polygon::new(vec![end, p1, p2], BLACK.filled()))?;
    }
    for (i, &p) in pos.iter().enumerate() {
        let c = color(i);
        let p = px(p);
        root.draw(&Circle::new(p, NODE_R as i32, WHITE.filled()))?;
        root.draw(&Circle::new(p, NODE_R as i32, c.stroke_width(3)))?;
        let text = i.to_string();
        let off = 4 * text.len() as i32;
        root.draw(&Text::new(
            text,
            (p.0 - off, p.1 - 8),
            (FONT, 16).into_font(),
        ))?;
    }
    root.draw(&Text::new(
        "black arrow j -> i: i receives j; purple line: both ways; 0 = leader".to_string(),
        (20, HEIGHT as i32 - 25),
        (FONT, 14).into_font(),
    ))?;
    Ok(())
});

/// A figure's drawing function, instantiated for both backends: the same code draws the
/// SVG and the PNG.
struct Painter {
    svg: fn(&Run, &DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), String>,
    png: fn(&Run, &DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
}

/// The [`Painter`] of a function made by `plot_fn!`.
macro_rules! painter {
    ($f:ident) => {
        Painter {
            svg: |run, area| $f(run, area),
            png: |run, area| $f(run, area),
        }
    };
}

/// One figure of a run directory.
struct Figure {
    /// its file name in `figures/`, without the extension
    stem: &'static str,
    /// whether this run has it
    drawn_for: fn(&Run) -> bool,
    /// how it is drawn
    painter: Painter,
}

/// Every figure of a run, in the order they are written, one row each (its comment says
/// what it draws): a new figure is its drawing function and a row here.
const FIGURES: &[Figure] = &[
    // the formation in the plane, the paper's trajectory plots
    Figure {
        stem: "trajectories",
        drawn_for: |_| true,
        painter: painter!(trajectories),
    },
    // |e_i| on a log axis, Fig. 6 and 11
    Figure {
        stem: "errors",
        drawn_for: |_| true,
        painter: painter!(errors),
    },
    // the observer of the leader's input bound, Fig. 4
    Figure {
        stem: "gamma_hat",
        drawn_for: |_| true,
        painter: painter!(gamma_hat),
    },
    // the inputs against their bounds, Fig. 5 and 10
    Figure {
        stem: "inputs",
        drawn_for: |_| true,
        painter: painter!(inputs),
    },
    // the adaptive gains, Fig. 12: the static protocol has none
    Figure {
        stem: "alpha",
        drawn_for: |run| run.protocol == "adaptive",
        painter: painter!(alpha),
    },
    // the communication graph
    Figure {
        stem: "graph",
        drawn_for: |_| true,
        painter: painter!(graph),
    },
    // a quadrotor run: the flown paths against their references or the ideal run, Fig.
    // 7b and 13b
    Figure {
        stem: "flight_paths",
        drawn_for: |run| run.flight.is_some(),
        painter: painter!(flight_paths),
    },
    // |p - p_ref| per vehicle over time, Fig. 8 and 14, over the axes with a position
    // reference (none under feedback = "measured" in 3-D)
    Figure {
        stem: "tracking_error",
        drawn_for: |run| {
            run.flight
                .as_ref()
                .is_some_and(|f| !f.reference_axes().is_empty())
        },
        painter: painter!(tracking_error),
    },
    // |p - p_ideal| per vehicle over time, where it is not the tracking error: feedback =
    // "measured", with the ideal run recomputed
    Figure {
        stem: "deviation_from_ideal",
        drawn_for: |run| {
            run.flight
                .as_ref()
                .is_some_and(|f| !f.has_xy_reference() && f.ideal.is_some())
        },
        painter: painter!(deviation_from_ideal),
    },
];

/// Draws every figure of `run_dir` into `run_dir/figures/` and returns the files written.
pub fn plot_run(run_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    register_font();
    let run = load(run_dir)?;
    if run.agents.iter().any(|s| s.t.is_empty()) {
        return Err(input_err(
            &run_dir.join("trajectory.csv"),
            "an agent has no rows",
        ));
    }
    let dir = run_dir.join("figures");
    std::fs::create_dir_all(&dir).map_err(|e| input_err(&dir, e))?;
    let mut out = Vec::new();
    for fig in FIGURES.iter().filter(|f| (f.drawn_for)(&run)) {
        let p = &fig.painter;
        out.extend(both(
            &dir,
            fig.stem,
            |a| (p.svg)(&run, a),
            |a| (p.png)(&run, a),
        )?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges_of(graph: &str) -> (usize, Vec<(usize, usize)>) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../graphs")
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
        let at_rest = |p: Vec<f64>, epoch: Vec<u32>| Series {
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

    /// The vehicle figures draw what the summary folds: at every tick recorded, the
    /// largest tracking error and deviation drawn are the summary's, under both feedback
    /// modes (the ideal run recomputed from graph.toml is the plant's to the last bit).
    #[test]
    fn the_vehicle_figures_draw_the_summarys_errors() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/paper-static-flight-cf.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        for feedback in ["reference", "measured"] {
            let text = text
                .replace("duration = 60.0", "duration = 4.0")
                .replace("record_every = 10", "record_every = 1")
                .replace(
                    "feedback = \"reference\"",
                    &format!("feedback = \"{feedback}\""),
                );
            let swarm = topology::Swarm::parse(&text, &path).unwrap();
            let dir =
                std::env::temp_dir().join(format!("plot-unit-{}-{feedback}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            let summary = crate::run_in_process(&swarm, &dir).unwrap();
            let per = summary.vehicles.unwrap().per_agent;
            let fl = load_flight(&dir, swarm.n(), swarm.dt).unwrap().unwrap();
            let by_ref = feedback == "reference";
            assert_eq!(fl.has_xy_reference(), by_ref);
            assert_eq!(
                fl.ideal.is_some(),
                !by_ref,
                "the ideal run only where it is needed"
            );
            assert_eq!(
                fl.reference_axes(),
                if by_ref { vec![0, 1, 2] } else { vec![2] }
            );
            let max = |s: &[(f64, f64)]| s.iter().map(|p| p.1).fold(0.0, f64::max);
            let tracking = fl.tracking();
            for (i, v) in per.iter().enumerate() {
                assert_eq!(tracking[i].len() as u64, swarm.ticks() + 1);
                assert!(
                    (max(&tracking[i]) - v.tracking_error_max).abs() < 1e-12,
                    "{feedback} {i}"
                );
            }
            if by_ref {
                for (i, v) in per.iter().enumerate() {
                    assert_eq!(v.tracking_error_max, v.deviation_from_ideal_max, "{i}");
                }
            } else {
                let deviation = fl.deviation();
                for (i, v) in per.iter().enumerate() {
                    assert_eq!(deviation[i].len() as u64, swarm.ticks() + 1);
                    let d = max(&deviation[i]);
                    assert!(
                        (d - v.deviation_from_ideal_max).abs() < 1e-12,
                        "{i}: {d} {v:?}"
                    );
                }
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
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
