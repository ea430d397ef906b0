//! The run in Rerun: what the live view shows and `run.rrd` keeps, on the timeline `t`
//! (simulated seconds). Entity paths (a public contract: the reader test looks for each):
//!
//! - `world/agents`: the agents as labelled 3-D points (z = 0 for a 2-D swarm), grey while
//!   dead or silent
//! - `world/desired`: each follower's desired position (leader position plus offset)
//! - `world/errors`: a segment from each follower to its desired position
//! - `world/edges`: the graph's edges, parent to child (arrows for directed graphs)
//! - `world/trails`: each agent's last [`TRAIL_SECONDS`], fading
//! - under `model = "quadrotor"` (frames with [`FRAME_VEHICLES`]):
//!   `world/vehicles/agent-<i>`, each vehicle's pose as a `Transform3D` (its position and
//!   attitude `q`, body to world), with its body drawn in that frame
//!   (`world/vehicles/agent-<i>/body`: the four arms and a nose along body x, enlarged to
//!   [`ARM`]; `.../thrust`: an arrow along body z, the thrust axis), grey while dead or
//!   silent; and `world/references`, each vehicle's position reference as a translucent
//!   ghost point (where it has one on every axis)
//! - `relative/...`: the same, positions minus the leader's: the formation itself,
//!   which stands still once it holds (the world view travels with the leader's drift)
//! - `error_log10/agent-<i>`: `log10 |e_i|` (the viewer's plots are linear; this is the
//!   log scale the paper's figures use)
//! - `gamma_hat/agent-<i>` and `gamma_hat/gamma`
//! - `alpha/agent-<i>` (adaptive protocol)
//! - `input/agent-<i>` (`|u_i|_inf` as commanded), `input/gamma`, `input/Delta`
//! - `events`: faults, epochs and refused edits as text log entries

use std::collections::VecDeque;

use rerun::{RecordingStream, RecordingStreamError};
use wire::telemetry::{
    EventRecord, Frame, FRAME_ADAPTIVE, FRAME_UNDIRECTED, FRAME_VEHICLES, HEALTH_ALIVE,
    LEVEL_ERROR, LEVEL_WARN,
};

use bag::color;

/// Seconds of trail behind each agent.
pub const TRAIL_SECONDS: f64 = 3.0;
/// Segments of a trail, each fainter than the one before.
const TRAIL_SEGMENTS: usize = 6;
/// Trails are redrawn every this many frames (a trail of a few hundred points every frame
/// would make the recording ten times larger for no visible gain).
const TRAIL_EVERY: u64 = 5;
/// Length of a drawn vehicle's arm, centre to rotor (m): about twice a Crazyflie's 43 mm,
/// so that its attitude shows at the scale of a formation metres across.
pub const ARM: f32 = 0.1;
/// Length of the thrust axis drawn along body z (m).
const THRUST_AXIS: f32 = 0.15;

/// What is logged of a run.
pub struct Scene {
    rec: RecordingStream,
    /// per space (world, relative), per agent
    trails: [Vec<VecDeque<[f32; 3]>>; 2],
    trail_len: usize,
    frames: u64,
    statics_done: bool,
    /// per space, per agent: the health its vehicle's body was last drawn with
    bodies: [Vec<Option<u8>>; 2],
}

fn p3(p: &[f64]) -> [f32; 3] {
    [
        p.first().copied().unwrap_or(0.0) as f32,
        p.get(1).copied().unwrap_or(0.0) as f32,
        p.get(2).copied().unwrap_or(0.0) as f32,
    ]
}

/// A size on screen, whatever the zoom: the formation is a few metres across while the
/// leader travels tens of metres, and both views must show it.
fn ui(points: f32) -> rerun::Radius {
    rerun::Radius::new_ui_points(points)
}

fn rgb(c: [u8; 3], alpha: u8) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], alpha)
}

impl Scene {
    /// Logs into `rec`; `frame_dt` is the simulated time between frames (`record_every
    /// dt`), from which the trail's length in points follows.
    pub fn new(rec: RecordingStream, frame_dt: f64) -> Self {
        let trail_len = ((TRAIL_SECONDS / frame_dt) / TRAIL_EVERY as f64).ceil() as usize;
        Self {
            rec,
            trails: [Vec::new(), Vec::new()],
            trail_len: trail_len.max(2),
            frames: 0,
            statics_done: false,
            bodies: [Vec::new(), Vec::new()],
        }
    }

    /// The stream (to flush it).
    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// The layout, sent with the data (into `run.rrd` too, so that `rerun run.rrd` opens
    /// the same): the formation in 3-D on the left, the time series and the events on the
    /// right, the timeline `t` following the newest frame.
    fn blueprint(&self, adaptive: bool) -> Result<(), RecordingStreamError> {
        use rerun::blueprint::{
            Blueprint, BlueprintActivation, ContainerLike, Horizontal, Spatial3DView, TextLogView,
            TimePanel, TimeSeriesView, Vertical,
        };
        let series = |name: &str, origin: &str| -> ContainerLike {
            TimeSeriesView::new(name).with_origin(origin).into()
        };
        let mut right = vec![
            series("log10 |e_i|: formation error", "/error_log10"),
            series("gamma_hat_i and gamma", "/gamma_hat"),
        ];
        if adaptive {
            right.push(series("alpha_i", "/alpha"));
        }
        right.push(series("|u_i|_inf commanded, gamma and Delta", "/input"));
        right.push(TextLogView::new("events").with_origin("/events").into());
        let spaces = Vertical::new([
            Spatial3DView::new("the formation, seen from the leader")
                .with_origin("/relative")
                .into(),
            Spatial3DView::new("world").with_origin("/world").into(),
        ])
        .with_row_shares([3.0, 2.0]);
        let root = Horizontal::new([spaces.into(), Vertical::new(right).into()])
            .with_column_shares([3.0, 2.0]);
        Blueprint::new(root)
            .with_time_panel(
                TimePanel::new()
                    .with_timeline("t")
                    .with_play_state(rerun::blueprint::components::PlayState::Following),
            )
            .send(
                &self.rec,
                BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )
    }

    fn statics(&mut self, f: &Frame) -> Result<(), RecordingStreamError> {
        self.blueprint(f.header.flags & FRAME_ADAPTIVE != 0)?;
        let rec = &self.rec;
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        rec.log_static("relative", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let n = f.agents.len();
        for i in 0..n {
            let name = wire::member_name(i);
            let style = rerun::SeriesLines::new()
                .with_names([name.clone()])
                .with_colors([rgb(color(i), 255)]);
            if i > 0 {
                rec.log_static(format!("error_log10/{name}"), &style)?;
                rec.log_static(format!("gamma_hat/{name}"), &style)?;
                rec.log_static(format!("input/{name}"), &style)?;
                if f.header.flags & FRAME_ADAPTIVE != 0 {
                    rec.log_static(format!("alpha/{name}"), &style)?;
                }
            }
        }
        let bound = |name: &str, c: [u8; 3]| {
            rerun::SeriesLines::new()
                .with_names([name.to_string()])
                .with_colors([rgb(c, 255)])
                .with_widths([2.0])
        };
        rec.log_static("gamma_hat/gamma", &bound("gamma", [0, 0, 0]))?;
        rec.log_static("input/gamma", &bound("gamma", [0, 0, 0]))?;
        rec.log_static("input/Delta", &bound("Delta", [214, 39, 40]))?;
        rec.set_duration_secs("t", f.header.t);
        let protocol = if f.header.flags & FRAME_ADAPTIVE != 0 {
            "adaptive"
        } else {
            "static"
        };
        rec.log(
            "events",
            &rerun::TextLog::new(format!(
                "t = {:.3} s: observing {} followers, {protocol} protocol, gamma = {}, Delta = {}",
                f.header.t, f.header.n, f.header.gamma, f.header.delta
            ))
            .with_level(rerun::TextLogLevel::INFO),
        )?;
        Ok(())
    }

    /// Logs a frame and the events first seen with it.
    pub fn frame(&mut self, f: &Frame, events: &[EventRecord]) -> Result<(), RecordingStreamError> {
        if !self.statics_done {
            self.statics(f)?;
            self.statics_done = true;
        }
        self.rec.set_duration_secs("t", f.header.t);
        let n = f.agents.len();
        let pos: Vec<[f32; 3]> = (0..n).map(|i| p3(f.position(i))).collect();
        let desired: Vec<[f32; 3]> = (1..n).map(|i| p3(&f.desired(i))).collect();
        self.space(f, "world", &pos, &desired, 0)?;
        self.vehicles(f, "world", [0.0; 3], 0)?;
        // the same seen from the leader: the formation itself, still while it holds
        let l = pos[0];
        let rel = |p: &[f32; 3]| [p[0] - l[0], p[1] - l[1], p[2] - l[2]];
        let pos_rel: Vec<[f32; 3]> = pos.iter().map(rel).collect();
        let desired_rel: Vec<[f32; 3]> = desired.iter().map(rel).collect();
        self.space(f, "relative", &pos_rel, &desired_rel, 1)?;
        let leader = f.position(0);
        let shift = std::array::from_fn(|r| leader.get(r).copied().unwrap_or(0.0));
        self.vehicles(f, "relative", shift, 1)?;
        let rec = &self.rec;
        for (i, a) in f.agents.iter().enumerate().skip(1) {
            let name = wire::member_name(i);
            // log10 of 0 (a follower exactly in place) would be -inf: clamp at 1e-12
            rec.log(
                format!("error_log10/{name}"),
                &rerun::Scalars::single(a.error.max(1e-12).log10()),
            )?;
            rec.log(
                format!("gamma_hat/{name}"),
                &rerun::Scalars::single(a.gamma_hat),
            )?;
            if let Some(alpha) = a.alpha() {
                rec.log(format!("alpha/{name}"), &rerun::Scalars::single(alpha))?;
            }
            let dim = usize::from(f.header.dim);
            let u = a.u_cmd[..dim].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            rec.log(format!("input/{name}"), &rerun::Scalars::single(u))?;
        }
        rec.log("gamma_hat/gamma", &rerun::Scalars::single(f.header.gamma))?;
        rec.log("input/gamma", &rerun::Scalars::single(f.header.gamma))?;
        rec.log("input/Delta", &rerun::Scalars::single(f.header.delta))?;
        for e in events {
            let level = match e.level {
                l if l >= LEVEL_ERROR => rerun::TextLogLevel::ERROR,
                l if l >= LEVEL_WARN => rerun::TextLogLevel::WARN,
                _ => rerun::TextLogLevel::INFO,
            };
            rec.set_duration_secs("t", e.t);
            rec.log(
                "events",
                &rerun::TextLog::new(format!("t = {:.3} s: {}", e.t, e.text())).with_level(level),
            )?;
            rec.set_duration_secs("t", f.header.t);
        }
        self.frames += 1;
        Ok(())
    }

    /// One space (`world`, or `relative` to the leader): agents, desired positions, the
    /// errors between them, the edges and the trails, under `root`; `which` picks the
    /// trail book of that space.
    fn space(
        &mut self,
        f: &Frame,
        root: &str,
        pos: &[[f32; 3]],
        desired: &[[f32; 3]],
        which: usize,
    ) -> Result<(), RecordingStreamError> {
        let rec = &self.rec;
        let n = pos.len();
        let colors: Vec<rerun::Color> = f
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                if a.health == HEALTH_ALIVE {
                    rgb(color(i), 255)
                } else {
                    rgb([160, 160, 160], 255)
                }
            })
            .collect();
        let labels: Vec<String> = (0..n).map(wire::member_name).collect();
        rec.log(
            format!("{root}/agents"),
            &rerun::Points3D::new(pos.to_vec())
                .with_colors(colors)
                .with_labels(labels)
                .with_radii([ui(7.0)]),
        )?;
        rec.log(
            format!("{root}/desired"),
            &rerun::Points3D::new(desired.to_vec())
                .with_colors((1..n).map(|i| rgb(color(i), 110)))
                .with_radii([ui(4.0)]),
        )?;
        rec.log(
            format!("{root}/errors"),
            &rerun::LineStrips3D::new((1..n).map(|i| vec![pos[i], desired[i - 1]]))
                .with_colors((1..n).map(|i| rgb(color(i), 140)))
                .with_radii([ui(0.75)]),
        )?;
        let edges = f.edges();
        if f.header.flags & FRAME_UNDIRECTED != 0 {
            // a two-way follower pair is one segment; the leader's edges stay one-way
            let shown: Vec<[usize; 2]> = edges
                .iter()
                .copied()
                .filter(|&[a, b]| a == 0 || a < b)
                .collect();
            rec.log(
                format!("{root}/edges"),
                &rerun::LineStrips3D::new(shown.iter().map(|&[a, b]| vec![pos[a], pos[b]]))
                    .with_colors([rgb([90, 90, 90], 200)])
                    .with_radii([ui(1.0)]),
            )?;
        } else {
            rec.log(
                format!("{root}/edges"),
                &rerun::Arrows3D::from_vectors(edges.iter().map(|&[a, b]| {
                    [
                        pos[b][0] - pos[a][0],
                        pos[b][1] - pos[a][1],
                        pos[b][2] - pos[a][2],
                    ]
                }))
                .with_origins(edges.iter().map(|&[a, _]| pos[a]))
                .with_colors([rgb([90, 90, 90], 200)])
                .with_radii([ui(1.0)]),
            )?;
        }
        self.trail(root, pos, which)
    }

    /// The vehicles of a quadrotor frame under `root`, their positions minus `shift`:
    /// each one's pose, its body when its health changed (and at first), and the
    /// references as ghosts. Nothing for frames without vehicles.
    fn vehicles(
        &mut self,
        f: &Frame,
        root: &str,
        shift: [f64; 3],
        which: usize,
    ) -> Result<(), RecordingStreamError> {
        if f.header.flags & FRAME_VEHICLES == 0 {
            return Ok(());
        }
        let n = f.agents.len();
        if self.bodies[which].len() != n {
            self.bodies[which] = vec![None; n];
        }
        let at = |p: &[f64; 3]| -> [f32; 3] { std::array::from_fn(|r| (p[r] - shift[r]) as f32) };
        let mut ghosts = Vec::new();
        let mut ghost_colors = Vec::new();
        for (i, a) in f.agents.iter().enumerate() {
            let Some(v) = f.vehicle(i) else { continue };
            let path = format!("{root}/vehicles/{}", wire::member_name(i));
            let [qw, qx, qy, qz] = v.q.map(|c| c as f32);
            self.rec.log(
                path.as_str(),
                &rerun::Transform3D::from_translation_rotation(
                    at(&v.p),
                    rerun::Quaternion::from_xyzw([qx, qy, qz, qw]),
                ),
            )?;
            if self.bodies[which][i] != Some(a.health) {
                self.bodies[which][i] = Some(a.health);
                let c = if a.health == HEALTH_ALIVE {
                    color(i)
                } else {
                    [160, 160, 160]
                };
                self.body(&path, rgb(c, 255))?;
            }
            if let Some(r) = v.reference() {
                ghosts.push(at(&r));
                ghost_colors.push(rgb(color(i), 90));
            }
        }
        self.rec.log(
            format!("{root}/references"),
            &rerun::Points3D::new(ghosts)
                .with_colors(ghost_colors)
                .with_radii([ui(6.0)]),
        )
    }

    /// A vehicle's body in its own frame (x forward, z up): the four arms to the rotors
    /// at 45 degrees (as the Crazyflie's), a nose along x, the thrust axis along z.
    fn body(&self, path: &str, c: rerun::Color) -> Result<(), RecordingStreamError> {
        let d = ARM * std::f32::consts::FRAC_1_SQRT_2;
        self.rec.log(
            format!("{path}/body"),
            &rerun::LineStrips3D::new([
                vec![[d, d, 0.0], [-d, -d, 0.0]],
                vec![[d, -d, 0.0], [-d, d, 0.0]],
                vec![[0.0, 0.0, 0.0], [0.6 * ARM, 0.0, 0.0]],
            ])
            .with_colors([c])
            .with_radii([ui(1.5)]),
        )?;
        self.rec.log(
            format!("{path}/thrust"),
            &rerun::Arrows3D::from_vectors([[0.0, 0.0, THRUST_AXIS]])
                .with_colors([c])
                .with_radii([ui(1.0)]),
        )
    }

    fn trail(
        &mut self,
        root: &str,
        pos: &[[f32; 3]],
        which: usize,
    ) -> Result<(), RecordingStreamError> {
        if self.trails[which].len() != pos.len() {
            self.trails[which] = vec![VecDeque::new(); pos.len()];
        }
        if !self.frames.is_multiple_of(TRAIL_EVERY) {
            return Ok(());
        }
        let book = &mut self.trails[which];
        for (t, p) in book.iter_mut().zip(pos) {
            t.push_back(*p);
            if t.len() > self.trail_len {
                t.pop_front();
            }
        }
        let mut strips = Vec::new();
        let mut colors = Vec::new();
        for (i, t) in book.iter().enumerate() {
            let pts: Vec<[f32; 3]> = t.iter().copied().collect();
            if pts.len() < 2 {
                continue;
            }
            let per = pts.len().div_ceil(TRAIL_SEGMENTS).max(1);
            let mut start = 0;
            let mut s = 0;
            while start + 1 < pts.len() {
                let end = (start + per).min(pts.len() - 1);
                strips.push(pts[start..=end].to_vec());
                // oldest faintest
                let segs = pts.len().div_ceil(per).max(1);
                let alpha = (40 + 200 * (s + 1) / segs) as u8;
                colors.push(rgb(color(i), alpha));
                start = end;
                s += 1;
            }
        }
        self.rec.log(
            format!("{root}/trails"),
            &rerun::LineStrips3D::new(strips)
                .with_colors(colors)
                .with_radii([ui(1.25)]),
        )
    }
}
