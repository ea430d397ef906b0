//! The figures of the study of docs/beyond-the-paper.md: each sweep's result against the
//! swept value on log axes ([`sweep`]), and the error over time under a few link delays
//! ([`errors_under_delay`]). The study (plant-sim) flies the runs and hands over their
//! numbers as plain series.

use crate::chart::{color, Axis, Chart, Corner, Figure, Frame, Legend, Mark, Series, Ticks};

/// The frame of the study's charts: wider tick labels (`1e-3`) than a run's.
const FRAME: Frame = Frame {
    margin: 12,
    right: 30,
    x_area: 42,
    y_area: 70,
};

/// One figure of a sweep: one line per (case, plant period) of `(swept value, result)`
/// points, on a log x axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep<'a> {
    /// the chart's title
    pub title: &'a str,
    /// what was swept, and its unit
    pub x_desc: &'a str,
    /// what came out
    pub y_desc: &'a str,
    /// each line's legend and points
    pub lines: Vec<(String, Vec<(f64, f64)>)>,
    /// where a swept value of 0 is drawn on the log axis (its tick reads 0)
    pub zero_at: f64,
    /// whether the result is on a log axis too (non-positive results are then left out)
    pub log_y: bool,
}

/// The figure of a sweep: a line with a dot at each point.
pub fn sweep(s: &Sweep<'_>) -> Figure {
    let zero_at = s.zero_at;
    let at = |x: f64| if x == 0.0 { zero_at } else { x };
    let xs = s.lines.iter().flat_map(|l| l.1.iter().map(|p| p.0));
    let (x_lo, x_hi) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| {
        let x = at(x);
        (a.min(x), b.max(x))
    });
    let shown = |y: f64| y.is_finite() && (!s.log_y || y > 0.0);
    let ys = s.lines.iter().flat_map(|l| l.1.iter().map(|p| p.1));
    let (y_lo, y_hi) = ys
        .filter(|y| shown(*y))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
    let y = if s.log_y {
        Axis::log((y_lo / 2.0, y_hi * 2.0)).ticks(Ticks::Sci)
    } else {
        Axis::linear((0.0, y_hi * 1.1 + 1e-9))
    };
    let mut chart = Chart::new(
        s.title,
        Axis::log((x_lo / 1.5, x_hi * 1.5))
            .desc(s.x_desc)
            .ticks(Ticks::SciZeroAt(zero_at)),
        y.desc(s.y_desc),
    )
    .frame(FRAME)
    .label_size(13)
    .legend(Legend {
        corner: Corner::UpperLeft,
        font: 13,
        opacity: 0.85,
    });
    for (i, (label, pts)) in s.lines.iter().enumerate() {
        let c = color(i + 1);
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .map(|&(x, y)| (at(x), y))
            .filter(|p| shown(p.1))
            .collect();
        chart = chart
            .series(Series::line(pts.clone(), c, 2).labelled(label.clone()))
            .series(Series::new(pts, Mark::Dot(3), c));
    }
    Figure::new(chart)
}

/// `max_i |e_i|` over time of the adaptive case under a few link delays: `runs` are each
/// `(delay in ms, (t, max_i |e_i|) per recorded time)`, over `duration` seconds.
pub fn errors_under_delay(runs: &[(f64, &[(f64, f64)])], duration: f64) -> Figure {
    let (lo, hi) = (1e-4, 1e3);
    let chart = Chart::new(
        "paper-adaptive: max_i |e_i| under link delay",
        Axis::linear((0.0, duration)).desc("t (s)"),
        Axis::log((lo, hi)).desc("max_i |e_i|").ticks(Ticks::Sci),
    )
    .frame(FRAME)
    .label_size(13)
    .legend(Legend {
        corner: Corner::UpperRight,
        font: 13,
        opacity: 0.85,
    })
    .extend(runs.iter().enumerate().map(|(i, (delay, errors))| {
        // the largest of every ten samples (100 ms): the envelope, at a tenth of the size
        let pts: Vec<(f64, f64)> = errors
            .chunks(10)
            .map(|c| {
                let y = c.iter().map(|e| e.1).fold(0.0, f64::max);
                (c[0].0, y.clamp(lo, hi))
            })
            .collect();
        Series::line(pts, color(i + 1), 2).labelled(format!("delay {delay} ms"))
    }));
    Figure::new(chart)
}
