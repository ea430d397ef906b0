//! The one chart helper every figure is drawn with: a [`Figure`] is one or two [`Chart`]s
//! (or a [`Shape`] sketch, for the graph) and an optional key strip below them, and
//! [`Figure::write`] draws it into an SVG and a PNG of the same size. A chart is a title,
//! two [`Axis`], its [`Series`] in the order they are drawn and a legend of the labelled
//! ones: the code that every figure repeated (caption, mesh, series, legend, both
//! backends) is here once, and a figure is the data it shows.

use std::path::{Path, PathBuf};

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

pub use plotters::style::RGBColor;

use crate::PlotError;

/// Width of every figure, px.
pub const WIDTH: u32 = 800;
/// Height of every figure, px.
pub const HEIGHT: u32 = 520;

/// The family the embedded font is registered under.
const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font once: no system font library is needed to draw a PNG.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid; if registration failed, text would only be missing.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// The colour of agent `i` (0 = the leader, black) or of the `i`-th line of a chart, so
/// that an agent has the same colour in every figure.
pub fn color(i: usize) -> RGBColor {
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

/// The legend name of agent `i`.
pub fn agent_label(i: usize) -> String {
    if i == 0 {
        "leader".into()
    } else {
        format!("follower {i}")
    }
}

/// How the tick labels of an axis are written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ticks {
    /// plotters' own
    Plain,
    /// one significant digit in scientific notation (`1e-3`), for log axes
    Sci,
    /// as [`Ticks::Sci`], but the tick at the given value reads `0`: where a sweep draws
    /// its zero on a log axis
    SciZeroAt(f64),
}

impl Ticks {
    fn format(self, v: f64) -> String {
        match self {
            Ticks::SciZeroAt(z) if (v - z).abs() < z * 1e-6 => "0".to_string(),
            Ticks::Plain => format!("{v}"),
            Ticks::Sci | Ticks::SciZeroAt(_) => format!("{v:.0e}"),
        }
    }
}

/// One axis of a chart: its range, whether it is logarithmic, its description and its
/// tick labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    range: (f64, f64),
    log: bool,
    desc: Option<String>,
    ticks: Ticks,
}

impl Axis {
    /// A linear axis over `lo..hi`.
    pub fn linear((lo, hi): (f64, f64)) -> Self {
        Axis {
            range: (lo, hi),
            log: false,
            desc: None,
            ticks: Ticks::Plain,
        }
    }

    /// A logarithmic axis over `lo..hi` (both positive).
    pub fn log((lo, hi): (f64, f64)) -> Self {
        Axis {
            log: true,
            ..Axis::linear((lo, hi))
        }
    }

    /// With a description (the quantity and its unit).
    pub fn desc(mut self, desc: impl Into<String>) -> Self {
        self.desc = Some(desc.into());
        self
    }

    /// With tick labels written as `ticks` says.
    pub fn ticks(mut self, ticks: Ticks) -> Self {
        self.ticks = ticks;
        self
    }
}

/// How a [`Series`]' points are drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Mark {
    /// a line of this width
    Line(u32),
    /// a dashed line: dash and gap lengths, width
    Dashed(u32, u32, u32),
    /// the points are a polygon, filled
    Band,
    /// an open circle of this radius at each point
    Ring(i32),
    /// a filled circle of this radius at each point
    Dot(i32),
    /// a cross of this size at each point
    Cross(i32),
    /// a filled triangle of this size at each point
    Triangle(i32),
    /// an open square of this half-side at each point
    Square(i32),
    /// this text, of this size, at each point
    Text(String, u32),
}

/// One thing drawn on a chart, in data coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    points: Vec<(f64, f64)>,
    mark: Mark,
    color: RGBColor,
    alpha: f64,
    label: Option<String>,
}

impl Series {
    /// `points` drawn as `mark` in `color`, unlabelled.
    pub fn new(points: Vec<(f64, f64)>, mark: Mark, color: RGBColor) -> Self {
        Series {
            points,
            mark,
            color,
            alpha: 1.0,
            label: None,
        }
    }

    /// A line of `width` through `points`.
    pub fn line(points: Vec<(f64, f64)>, color: RGBColor, width: u32) -> Self {
        Series::new(points, Mark::Line(width), color)
    }

    /// A dashed line through `points`: `(dash, gap)` lengths, `width`.
    pub fn dashed(
        points: Vec<(f64, f64)>,
        color: RGBColor,
        (dash, gap): (u32, u32),
        width: u32,
    ) -> Self {
        Series::new(points, Mark::Dashed(dash, gap, width), color)
    }

    /// `text` of `size` at `at`.
    pub fn text(at: (f64, f64), text: impl Into<String>, size: u32, color: RGBColor) -> Self {
        Series::new(vec![at], Mark::Text(text.into(), size), color)
    }

    /// In the legend as `label` (a line of its colour; as wide as a dashed line, 3 px
    /// otherwise).
    pub fn labelled(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }

    /// Drawn with opacity `alpha`.
    pub fn faded(mut self, alpha: f64) -> Self {
        self.alpha = alpha;
        self
    }

    /// Draws it on `chart` and adds its legend entry.
    fn draw<'a, DB, X, Y>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
    where
        DB: DrawingBackend + 'a,
        X: Ranged<ValueType = f64>,
        Y: Ranged<ValueType = f64>,
    {
        let c = self.color.mix(self.alpha);
        let pts = self.points.iter().copied();
        let anno = match &self.mark {
            Mark::Line(w) => chart.draw_series(LineSeries::new(pts, c.stroke_width(*w)))?,
            Mark::Dashed(dash, gap, w) => {
                chart.draw_series(DashedLineSeries::new(pts, *dash, *gap, c.stroke_width(*w)))?
            }
            Mark::Band => chart.draw_series(std::iter::once(Polygon::new(
                self.points.clone(),
                c.filled(),
            )))?,
            Mark::Ring(r) => {
                chart.draw_series(pts.map(|p| Circle::new(p, *r, c.stroke_width(2))))?
            }
            Mark::Dot(r) => chart.draw_series(pts.map(|p| Circle::new(p, *r, c.filled())))?,
            Mark::Cross(s) => {
                chart.draw_series(pts.map(|p| Cross::new(p, *s, c.stroke_width(2))))?
            }
            Mark::Triangle(s) => {
                chart.draw_series(pts.map(|p| TriangleMarker::new(p, *s, c.filled())))?
            }
            Mark::Square(s) => chart.draw_series(pts.map(|p| {
                EmptyElement::at(p) + Rectangle::new([(-*s, -*s), (*s, *s)], c.stroke_width(2))
            }))?,
            Mark::Text(text, size) => chart.draw_series(
                pts.map(|p| Text::new(text.clone(), p, (FONT, *size).into_font().color(&c))),
            )?,
        };
        if let Some(label) = &self.label {
            let width = match self.mark {
                Mark::Dashed(_, _, w) => w,
                _ => 3,
            };
            anno.label(label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(width))
            });
        }
        Ok(())
    }
}

/// Where a chart's legend box sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    /// the middle of the right edge
    MiddleRight,
    /// the upper left corner
    UpperLeft,
    /// the upper right corner
    UpperRight,
}

/// The legend box of a chart's labelled series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Legend {
    /// where it sits
    pub corner: Corner,
    /// its text size
    pub font: u32,
    /// the opacity of its white background
    pub opacity: f64,
}

impl Default for Legend {
    fn default() -> Self {
        Legend {
            corner: Corner::MiddleRight,
            font: 13,
            opacity: 0.8,
        }
    }
}

/// The space around a chart's plot, px: outer margin, right margin, and the areas of the
/// x and y tick labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    /// the margin on every side but the right
    pub margin: u32,
    /// the right margin
    pub right: u32,
    /// the height of the x tick labels' area
    pub x_area: u32,
    /// the width of the y tick labels' area
    pub y_area: u32,
}

impl Frame {
    /// A chart over time.
    pub const TIME: Frame = Frame {
        margin: 10,
        right: 28,
        x_area: 40,
        y_area: 65,
    };
}

/// One chart: title, axes, series (drawn in order), legend of the labelled ones.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    title: String,
    title_size: u32,
    frame: Frame,
    label_size: u32,
    x: Axis,
    y: Axis,
    series: Vec<Series>,
    legend: Legend,
}

impl Chart {
    /// A chart titled `title` over `x` and `y`, with nothing drawn yet.
    pub fn new(title: impl Into<String>, x: Axis, y: Axis) -> Self {
        Chart {
            title: title.into(),
            title_size: 18,
            frame: Frame::TIME,
            label_size: 14,
            x,
            y,
            series: Vec::new(),
            legend: Legend::default(),
        }
    }

    /// With the title at `size` (18 unless told).
    pub fn title_size(mut self, size: u32) -> Self {
        self.title_size = size;
        self
    }

    /// With the tick labels and axis descriptions at `size` (14 unless told).
    pub fn label_size(mut self, size: u32) -> Self {
        self.label_size = size;
        self
    }

    /// With `frame` around the plot ([`Frame::TIME`] unless told).
    pub fn frame(mut self, frame: Frame) -> Self {
        self.frame = frame;
        self
    }

    /// With the legend box as `legend` says.
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }

    /// Draws `series` next, on top of what is drawn before it.
    pub fn series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// Draws every one of `series` next, in order.
    pub fn extend(mut self, series: impl IntoIterator<Item = Series>) -> Self {
        self.series.extend(series);
        self
    }

    /// Draws it on `area`.
    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let f = self.frame;
        let mut b = ChartBuilder::on(area);
        b.caption(&self.title, (FONT, self.title_size))
            .margin(f.margin)
            .margin_right(f.right)
            .x_label_area_size(f.x_area)
            .y_label_area_size(f.y_area);
        let x = self.x.range.0..self.x.range.1;
        let y = self.y.range.0..self.y.range.1;
        // plotters types a log axis apart from a linear one: one arm per pair
        match (self.x.log, self.y.log) {
            (false, false) => self.fill(b.build_cartesian_2d(x, y)?),
            (false, true) => self.fill(b.build_cartesian_2d(x, y.log_scale())?),
            (true, false) => self.fill(b.build_cartesian_2d(x.log_scale(), y)?),
            (true, true) => self.fill(b.build_cartesian_2d(x.log_scale(), y.log_scale())?),
        }
    }

    /// The mesh, the series and the legend, whatever the axes' types.
    fn fill<'a, DB, X, Y>(
        &self,
        mut chart: ChartContext<'a, DB, Cartesian2d<X, Y>>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
    where
        DB: DrawingBackend + 'a,
        X: Ranged<ValueType = f64> + ValueFormatter<f64>,
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let (tx, ty) = (self.x.ticks, self.y.ticks);
        let fx = move |v: &f64| tx.format(*v);
        let fy = move |v: &f64| ty.format(*v);
        let mut mesh = chart.configure_mesh();
        if let Some(d) = &self.x.desc {
            mesh.x_desc(d.as_str());
        }
        if let Some(d) = &self.y.desc {
            mesh.y_desc(d.as_str());
        }
        if tx != Ticks::Plain {
            mesh.x_label_formatter(&fx);
        }
        if ty != Ticks::Plain {
            mesh.y_label_formatter(&fy);
        }
        mesh.label_style((FONT, self.label_size)).draw()?;
        for s in &self.series {
            s.draw(&mut chart)?;
        }
        if self.series.iter().any(|s| s.label.is_some()) {
            let l = self.legend;
            let corner = match l.corner {
                Corner::MiddleRight => SeriesLabelPosition::MiddleRight,
                Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
                Corner::UpperRight => SeriesLabelPosition::UpperRight,
            };
            chart
                .configure_series_labels()
                .position(corner)
                .label_font((FONT, l.font))
                .background_style(WHITE.mix(l.opacity))
                .border_style(BLACK)
                .draw()?;
        }
        Ok(())
    }
}

/// The sample drawn before an entry of a key strip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// a line of this colour
    Line(RGBColor),
    /// a wide pale grey line (a flown path)
    Pale,
    /// a dashed grey line (a reference)
    Dashed,
    /// a grey triangle (a take-off)
    Triangle,
    /// a grey square (a landing)
    Square,
}

/// A shape in pixels, for a figure that is no chart (the graph).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// a polyline: points, colour, width
    Path(Vec<(i32, i32)>, RGBColor, u32),
    /// a filled polygon
    Polygon(Vec<(i32, i32)>, RGBColor),
    /// a filled circle: centre, radius
    Disc((i32, i32), i32, RGBColor),
    /// a circle's outline: centre, radius, colour, width
    Ring((i32, i32), i32, RGBColor, u32),
    /// text of a size, its top left corner at the point
    Text((i32, i32), String, u32),
}

impl Shape {
    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        match self {
            Shape::Path(pts, c, w) => area.draw(&PathElement::new(pts.clone(), c.stroke_width(*w))),
            Shape::Polygon(pts, c) => area.draw(&Polygon::new(pts.clone(), c.filled())),
            Shape::Disc(p, r, c) => area.draw(&Circle::new(*p, *r, c.filled())),
            Shape::Ring(p, r, c, w) => area.draw(&Circle::new(*p, *r, c.stroke_width(*w))),
            Shape::Text(p, text, size) => {
                area.draw(&Text::new(text.clone(), *p, (FONT, *size).into_font()))
            }
        }
    }
}

/// What a figure draws above its key strip.
#[derive(Debug, Clone, PartialEq)]
enum Panels {
    /// one chart
    One(Chart),
    /// charts side by side, of equal width
    Beside(Vec<Chart>),
    /// a chart of this height above another
    Stacked(Box<Chart>, Box<Chart>, u32),
    /// shapes in pixels
    Sketch(Vec<Shape>),
}

/// A figure: its panels and, below them, a strip of legend entries and a note, where
/// they cover no data.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    panels: Panels,
    keys: Vec<(String, Key)>,
    note: String,
}

/// Left edge of a key strip's first entry, px.
const STRIP_X: i32 = 20;
/// Top of a key strip's first line, px.
const STRIP_Y: i32 = 6;
/// Height of a line of a key strip, px.
const STRIP_LINE: i32 = 18;

impl Figure {
    fn with(panels: Panels) -> Self {
        Figure {
            panels,
            keys: Vec::new(),
            note: String::new(),
        }
    }

    /// One chart.
    pub fn new(chart: Chart) -> Self {
        Figure::with(Panels::One(chart))
    }

    /// Charts side by side.
    pub fn beside(charts: Vec<Chart>) -> Self {
        Figure::with(Panels::Beside(charts))
    }

    /// `top`, `top_height` px high, above `bottom`.
    pub fn stacked(top: Chart, bottom: Chart, top_height: u32) -> Self {
        Figure::with(Panels::Stacked(Box::new(top), Box::new(bottom), top_height))
    }

    /// A figure of shapes in pixels.
    pub fn sketch(shapes: Vec<Shape>) -> Self {
        Figure::with(Panels::Sketch(shapes))
    }

    /// With a key strip below the panels: `keys` in rows, then `note` on a line of its own
    /// (none when empty).
    pub fn key(mut self, keys: Vec<(String, Key)>, note: impl Into<String>) -> Self {
        self.keys = keys;
        self.note = note.into();
        self
    }

    /// The top left corner of each key entry in the strip, and the top of the note's line.
    fn strip_layout(&self) -> (Vec<(i32, i32)>, i32) {
        let (mut x, mut y) = (STRIP_X, STRIP_Y);
        let mut at = Vec::new();
        for (text, _) in &self.keys {
            let w = 34 + 8 * text.len() as i32;
            if x + w > WIDTH as i32 - 10 {
                x = STRIP_X;
                y += STRIP_LINE;
            }
            at.push((x, y));
            x += w;
        }
        let note_y = if self.keys.is_empty() {
            STRIP_Y
        } else {
            y + STRIP_LINE + 2
        };
        (at, note_y)
    }

    /// The strip's height, px: 0 without keys and note.
    fn strip_height(&self) -> u32 {
        if self.keys.is_empty() && self.note.is_empty() {
            return 0;
        }
        let (at, _) = self.strip_layout();
        let key_lines = at
            .last()
            .map_or(0, |&(_, y)| (y - STRIP_Y) / STRIP_LINE + 1);
        let lines = key_lines + i32::from(!self.note.is_empty());
        (STRIP_LINE * lines + 12) as u32
    }

    fn draw_strip<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let grey = RGBColor(110, 110, 110);
        let (at, note_y) = self.strip_layout();
        for ((text, key), &(x, y)) in self.keys.iter().zip(&at) {
            let (a, b, m) = ((x, y + 7), (x + 22, y + 7), (x + 11, y + 7));
            match key {
                Key::Line(c) => area.draw(&PathElement::new(vec![a, b], c.stroke_width(3)))?,
                Key::Pale => area.draw(&PathElement::new(
                    vec![a, b],
                    grey.mix(0.45).stroke_width(5),
                ))?,
                Key::Dashed => area.draw(&plotters::element::DashedPathElement::new(
                    vec![a, b],
                    5,
                    3,
                    grey.stroke_width(2),
                ))?,
                Key::Triangle => area.draw(&TriangleMarker::new(m, 6, grey.filled()))?,
                Key::Square => area.draw(&Rectangle::new(
                    [(m.0 - 5, m.1 - 5), (m.0 + 5, m.1 + 5)],
                    grey.stroke_width(2),
                ))?,
            }
            area.draw(&Text::new(
                text.clone(),
                (x + 28, y),
                (FONT, 13).into_font(),
            ))?;
        }
        if !self.note.is_empty() {
            area.draw(&Text::new(
                self.note.clone(),
                (STRIP_X, note_y),
                (FONT, 13).into_font(),
            ))?;
        }
        Ok(())
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (plot, strip) = root.split_vertically(HEIGHT - self.strip_height());
        match &self.panels {
            Panels::One(c) => c.draw(&plot)?,
            Panels::Beside(charts) => {
                let cols = plot.split_evenly((1, charts.len().max(1)));
                for (c, area) in charts.iter().zip(&cols) {
                    c.draw(area)?;
                }
            }
            Panels::Stacked(top, bottom, h) => {
                let (t, b) = plot.split_vertically(*h);
                top.draw(&t)?;
                bottom.draw(&b)?;
            }
            Panels::Sketch(shapes) => {
                for s in shapes {
                    s.draw(&plot)?;
                }
            }
        }
        self.draw_strip(&strip)
    }

    /// Draws it into `dir/stem.svg` and `dir/stem.png` and returns the two paths.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, PlotError> {
        register_font();
        let err = |msg: String| PlotError::Draw {
            figure: stem.to_string(),
            msg,
        };
        let svg = dir.join(format!("{stem}.svg"));
        let png = dir.join(format!("{stem}.png"));
        {
            let root = SVGBackend::new(&svg, (WIDTH, HEIGHT)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
            self.draw(&root).map_err(|e| err(e.to_string()))?;
            root.present().map_err(|e| err(e.to_string()))?;
        }
        {
            let root = BitMapBackend::new(&png, (WIDTH, HEIGHT)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
            self.draw(&root).map_err(|e| err(e.to_string()))?;
            root.present().map_err(|e| err(e.to_string()))?;
        }
        Ok(vec![svg, png])
    }
}
