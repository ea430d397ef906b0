//! Figures of a run directory, drawn with plotters into `RUN_DIR/figures/` as SVG and PNG:
//! the formation in the plane (the paper's trajectory plots), the consensus errors on a log
//! axis (Fig. 6, 11), gamma_hat (Fig. 4), the inputs with their bounds (Fig. 5, 10), alpha
//! (Fig. 12) and the graph. Everything comes from `trajectory.csv` and `summary.json`, so
//! any mode's run can be drawn, and re-drawn later.

use std::path::{Path, PathBuf};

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
const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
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
}

/// What the figures are drawn from.
struct Run {
    name: String,
    protocol: String,
    dim: usize,
    gamma: f64,
    delta: f64,
    edges: Vec<(usize, usize)>,
    offsets: Vec<Vec<f64>>,
    agents: Vec<Series>,
}

fn input_err(path: &Path, msg: impl ToString) -> PlotError {
    PlotError::Input {
        path: path.display().to_string(),
        msg: msg.to_string(),
    }
}

fn load(dir: &Path) -> Result<Run, PlotError> {
    let sp = dir.join("summary.json");
    let s = crate::record::Summary::load(dir).map_err(|e| input_err(&sp, e))?;
    let (n, dim) = (s.n, s.dim);
    let edges = s.edges.iter().map(|e| (e[0], e[1])).collect();
    let mut offsets = vec![vec![0.0; dim]; n + 1];
    for f in &s.followers {
        if let Some(o) = offsets.get_mut(f.id) {
            *o = f.offset.clone();
        }
    }
    let tp = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&tp).map_err(|e| input_err(&tp, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let pcols: Vec<usize> = ["px", "py", "pz"].iter().filter_map(|c| col(c)).collect();
    let vcols: Vec<usize> = ["vx", "vy", "vz"].iter().filter_map(|c| col(c)).collect();
    let ucols: Vec<usize> = ["ux", "uy", "uz"].iter().filter_map(|c| col(c)).collect();
    let (Some(gcol), Some(acol)) = (col("gamma_hat"), col("alpha")) else {
        return Err(input_err(&tp, "header lacks gamma_hat or alpha"));
    };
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
    }
    Ok(Run {
        name: s.name,
        protocol: s.protocol,
        dim,
        gamma: s.gamma,
        delta: s.delta,
        edges,
        offsets,
        agents,
    })
}

fn color(i: usize) -> RGBColor {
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
fn both(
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

/// Positions in one plane (axes `a`, `b`), with the formation polygon at a few instants.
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
        .caption(title, (FONT, 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc(format!("p{} (m)", axes[a]))
        .y_desc(format!("p{} (m)", axes[b]))
        .label_style((FONT, 14))
        .draw()?;
    // formation polygon (followers in id order, closed) at 4 instants
    let rows = run.agents[0].t.len();
    for frac in [0.0, 0.25, 0.5, 1.0] {
        let k = ((rows.saturating_sub(1)) as f64 * frac) as usize;
        let mut poly: Vec<(f64, f64)> = run.agents[1..]
            .iter()
            .filter_map(|s| s.p.get(k).map(|p| (p[a], p[b])))
            .collect();
        if poly.len() > 2 {
            poly.push(poly[0]);
        }
        chart.draw_series(LineSeries::new(
            poly,
            RGBColor(170, 170, 170).stroke_width(1),
        ))?;
    }
    // followers first, the leader last so that its path stays visible on top
    let order = (1..run.agents.len()).chain(std::iter::once(0));
    for i in order {
        let s = &run.agents[i];
        let c = color(i);
        chart
            .draw_series(LineSeries::new(
                s.p.iter().map(|p| (p[a], p[b])),
                c.stroke_width(2),
            ))?
            .label(label(i))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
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
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

plot_fn!(trajectories, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let title = format!(
        "{}: trajectories (o start, x end, grey: formation)",
        run.name
    );
    if run.dim == 3 {
        let (l, r) = root.split_horizontally(WIDTH / 2);
        plane(run, &l, 0, 1, &format!("{} - x-y", run.name))?;
        plane(run, &r, 0, 2, "x-z")
    } else {
        plane(run, root, 0, 1, &title)
    }
});

/// `|e_i| = |xbar_i - x_0|` per follower and their max, on a log axis.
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
                .map(|((t, x), x0)| {
                    let e: f64 = x
                        .iter()
                        .zip(x0)
                        .enumerate()
                        .map(|(k, (xi, x0k))| {
                            let off = if k < d {
                                run.offsets[i].get(k).copied().unwrap_or(0.0)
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
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .draw()?;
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
    // followers, with +-Delta
    let d = run.delta;
    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            format!("follower inputs after saturation (bound Delta = {d})"),
            (FONT, 18),
        )
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_end, -d * 1.1..d * 1.1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("u_i (m/s^2)")
        .label_style((FONT, 13))
        .draw()?;
    for b in [d, -d, g, -g] {
        chart.draw_series(DashedLineSeries::new(
            vec![(0.0, b), (t_end, b)],
            8,
            5,
            RGBColor(120, 120, 120).stroke_width(1),
        ))?;
    }
    for (i, s) in run.agents.iter().enumerate().skip(1) {
        let c = color(i);
        for k in 0..run.dim {
            let series = chart.draw_series(LineSeries::new(
                (0..s.t.len()).map(|r| (s.t[r], s.u[r][k])),
                c.stroke_width(1),
            ))?;
            if k == 0 {
                series.label(label(i)).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                });
            }
        }
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
});

plot_fn!(graph, |run: &Run, root: &DrawingArea<DB, Shift>| {
    let n = run.agents.len() - 1;
    let title = format!(
        "{}: communication graph ({} protocol)",
        run.name, run.protocol
    );
    root.draw(&Text::new(title, (20, 15), (FONT, 20).into_font()))?;
    let (cx, cy, r) = (
        WIDTH as f64 / 2.0,
        HEIGHT as f64 / 2.0 + 15.0,
        HEIGHT as f64 * 0.36,
    );
    let pos = |i: usize| -> (i32, i32) {
        if i == 0 {
            (cx as i32, cy as i32)
        } else {
            let a = std::f64::consts::TAU * (i - 1) as f64 / n as f64 - std::f64::consts::FRAC_PI_2;
            ((cx + r * a.cos()) as i32, (cy + r * a.sin()) as i32)
        }
    };
    let node_r = 16.0;
    for &(from, to) in &run.edges {
        let two_way = run.edges.contains(&(to, from));
        if two_way && from > to {
            continue;
        }
        let (a, b) = (pos(from), pos(to));
        let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
        let len = (dx * dx + dy * dy).sqrt().max(1.0);
        let (ux, uy) = (dx / len, dy / len);
        let start = (
            (a.0 as f64 + ux * node_r) as i32,
            (a.1 as f64 + uy * node_r) as i32,
        );
        let end = (
            (b.0 as f64 - ux * node_r) as i32,
            (b.1 as f64 - uy * node_r) as i32,
        );
        root.draw(&PathElement::new(vec![start, end], BLACK.stroke_width(2)))?;
        if !two_way {
            // arrow head at the receiver
            let (hx, hy) = (end.0 as f64, end.1 as f64);
            let l = 12.0;
            let w = 5.0;
            let p1 = ((hx - ux * l - uy * w) as i32, (hy - uy * l + ux * w) as i32);
            let p2 = ((hx - ux * l + uy * w) as i32, (hy - uy * l - ux * w) as i32);
            root.draw(&Polygon::new(vec![end, p1, p2], BLACK.filled()))?;
        }
    }
    for i in 0..=n {
        let p = pos(i);
        let c = color(i);
        root.draw(&Circle::new(p, node_r as i32, WHITE.filled()))?;
        root.draw(&Circle::new(p, node_r as i32, c.stroke_width(3)))?;
        let text = i.to_string();
        let off = 4 * text.len() as i32;
        root.draw(&Text::new(
            text,
            (p.0 - off, p.1 - 8),
            (FONT, 16).into_font(),
        ))?;
    }
    root.draw(&Text::new(
        "arrows j -> i: i receives j; plain lines: both ways; 0 = leader".to_string(),
        (20, HEIGHT as i32 - 25),
        (FONT, 14).into_font(),
    ))?;
    Ok(())
});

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
    out.extend(both(
        &dir,
        "trajectories",
        |a| trajectories(&run, a),
        |a| trajectories(&run, a),
    )?);
    out.extend(both(
        &dir,
        "errors",
        |a| errors(&run, a),
        |a| errors(&run, a),
    )?);
    out.extend(both(
        &dir,
        "gamma_hat",
        |a| gamma_hat(&run, a),
        |a| gamma_hat(&run, a),
    )?);
    out.extend(both(
        &dir,
        "inputs",
        |a| inputs(&run, a),
        |a| inputs(&run, a),
    )?);
    if run.protocol == "adaptive" {
        out.extend(both(&dir, "alpha", |a| alpha(&run, a), |a| alpha(&run, a))?);
    }
    out.extend(both(&dir, "graph", |a| graph(&run, a), |a| graph(&run, a))?);
    Ok(out)
}
