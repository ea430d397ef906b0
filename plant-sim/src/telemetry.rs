//! The plant's side of the telemetry stream ([`wire::telemetry`]): on every recorded tick
//! one frame of what the record keeps (true states, inputs, `gamma_hat`, `alpha`, the
//! epoch in force, health, under `model = "quadrotor"` each vehicle's state and position
//! reference, and the newest events), handed to a [`TelemetrySink`] that never
//! waits for its readers. With no observer attached, a tick costs a look at the observer
//! count and the events' lengths: no frame is built.

use std::collections::VecDeque;

use bytemuck::Zeroable;
use nalgebra::SVector;
use topology::{Protocol, Swarm};
use wire::faults::{FaultEvent, FaultKind, Health, Liveness};
use wire::telemetry::{
    AgentRecord, EventRecord, Frame, FrameHeader, TelemetrySink, VehicleRecord, EVENT_CONFLICT,
    EVENT_EDIT_REFUSED, EVENT_EPOCH, EVENT_FAULT, FRAME_ADAPTIVE, FRAME_DOUBLE_INTEGRATOR,
    FRAME_FINAL, FRAME_UNDIRECTED, FRAME_VEHICLES, HEALTH_ALIVE, HEALTH_DEAD, HEALTH_SILENT,
    LEVEL_INFO, LEVEL_WARN, MAGIC, RECENT_EVENTS, TELEMETRY_LAYOUT,
};
use wire::EpochInfo;

use crate::fleet::Fleet;
use crate::record::TickState;
use crate::separation::Conflict;
use crate::summary::{EpochRecord, RejectedEdit, TelemetryReport};

/// A sink nobody reads: runs without telemetry.
#[derive(Debug, Default)]
pub struct NoTelemetry;

impl TelemetrySink for NoTelemetry {
    fn publish(&mut self, _frame: &[u8]) -> Result<u64, wire::LinkError> {
        Ok(0)
    }

    fn observers(&self) -> usize {
        0
    }
}

/// Where the events of a run come from: the plant's fault book and the live graph's
/// epochs and refused edits, each read from where the telemetry left it.
pub struct EventSources<'a> {
    /// fault events so far
    pub faults: &'a [FaultEvent],
    /// epochs that took effect so far
    pub epochs: &'a [EpochRecord],
    /// refused edits so far
    pub refused: &'a [RejectedEdit],
    /// conflicts so far (`[safety]`), in the order they began
    pub conflicts: &'a [Conflict],
}

/// What a tick leaves for the telemetry: the plant's states, the tick's commands, the graph
/// in force, the fault book, the errors the record computed, and the events so far.
pub struct TickView<'a, const D: usize, const N: usize> {
    /// the tick
    pub k: u64,
    /// `x_i(k)`, index = agent id
    pub x: &'a [SVector<f64, N>],
    /// the tick's commands and internal states
    pub ts: &'a TickState<D>,
    /// the graph in force
    pub current: &'a Swarm,
    /// its epoch number
    pub epoch: u32,
    /// who is alive, dead, silent, cut off
    pub health: &'a Liveness,
    /// `|e_i(k)|` as the record has it ([`crate::record::Recorder::errors`])
    pub errors: &'a [f64],
    /// the followers' offsets `p_di(k)` whose `[[formation]]` changes move them (None for
    /// the others, whose offset is the epoch's), index = agent id
    pub moving: &'a [Option<SVector<f64, D>>],
    /// where the events come from
    pub events: EventSources<'a>,
    /// the vehicles, when `model = "quadrotor"`: each one's state and the setpoint its
    /// controller used at this tick
    pub fleet: Option<&'a crate::fleet::Fleet>,
}

/// Builds and publishes the frames of one run.
pub struct Telemetry<'s> {
    sink: &'s mut dyn TelemetrySink,
    header: FrameHeader,
    dt: f64,
    record_every: u64,
    last_tick: u64,
    /// per-agent part of the epoch in force (offsets, parents), rebuilt at each epoch
    infos: Vec<EpochInfo>,
    infos_epoch: Option<u32>,
    recent: VecDeque<EventRecord>,
    told: (usize, usize, usize, usize),
    frame: Frame,
    buf: Vec<u8>,
    /// the counts for the summary
    pub report: TelemetryReport,
}

fn fault_text(e: &FaultEvent) -> (u8, String) {
    let who = e.who();
    let level = match e.event {
        FaultKind::Dead | FaultKind::Silent | FaultKind::CutOff | FaultKind::HostLost => LEVEL_WARN,
        FaultKind::Rejoined | FaultKind::Back | FaultKind::Reconnected | FaultKind::HostBack => {
            LEVEL_INFO
        }
    };
    (level, format!("{who} {}", e.event.as_str()))
}

fn edges_text(edges: &[[usize; 2]]) -> String {
    let v: Vec<String> = edges.iter().map(|[a, b]| format!("{a}->{b}")).collect();
    v.join(" ")
}

/// A conflict's event: the pair and the keep-out it broke, when it began.
fn conflict_text(c: &Conflict) -> String {
    format!(
        "conflict: {} and {} closer than the keep-out distance at t = {:.3} s",
        agent_name(c.pair[0]),
        agent_name(c.pair[1]),
        c.t
    )
}

fn agent_name(i: usize) -> String {
    if i == 0 {
        "the leader".into()
    } else {
        format!("agent {i}")
    }
}

fn epoch_text(e: &EpochRecord) -> String {
    let mut s = format!("epoch {} in force", e.epoch);
    if !e.edges_added.is_empty() {
        s.push_str(&format!(", edges + {}", edges_text(&e.edges_added)));
    }
    if !e.edges_removed.is_empty() {
        s.push_str(&format!(", edges - {}", edges_text(&e.edges_removed)));
    }
    if !e.offsets_changed.is_empty() {
        s.push_str(&format!(", offsets of {:?}", e.offsets_changed));
    }
    if e.leader_input_changed {
        s.push_str(", leader input");
    }
    s
}

/// Agent `i`'s vehicle as the frame carries it: its state at the tick and the position
/// reference of the setpoint its controller used (NaN on an axis without one).
fn vehicle_record(f: &Fleet, i: usize) -> VehicleRecord {
    let s = &f.states[i];
    let arr3 = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
    VehicleRecord {
        p: arr3(&s.p),
        v: arr3(&s.v),
        q: [s.q[0], s.q[1], s.q[2], s.q[3]],
        w: arr3(&s.w),
        p_ref: f.setpoints[i].p.map(|c| c.unwrap_or(f64::NAN)),
    }
}

impl<'s> Telemetry<'s> {
    /// Telemetry of a run of `swarm` into `sink`.
    pub fn new(sink: &'s mut dyn TelemetrySink, swarm: &Swarm) -> Self {
        let mut flags = 0;
        if swarm.protocol == Protocol::Adaptive {
            flags |= FRAME_ADAPTIVE;
        }
        if swarm.model.has_velocity() {
            flags |= FRAME_DOUBLE_INTEGRATOR;
        }
        if swarm.graph.followers_undirected() {
            flags |= FRAME_UNDIRECTED;
        }
        let n = swarm.n();
        let header = FrameHeader {
            magic: MAGIC,
            layout: TELEMETRY_LAYOUT,
            dim: swarm.dim as u16,
            n: n as u16,
            flags,
            epoch: 0,
            seq: 0,
            tick: 0,
            t: 0.0,
            gamma: swarm.leader.gamma,
            delta: swarm.delta,
            dropped: 0,
            events_total: 0,
            events: 0,
        };
        Self {
            sink,
            header,
            dt: swarm.dt,
            record_every: swarm.record_every,
            last_tick: swarm.ticks(),
            infos: Vec::new(),
            infos_epoch: None,
            recent: VecDeque::with_capacity(RECENT_EVENTS + 1),
            told: (0, 0, 0, 0),
            frame: Frame {
                header,
                agents: vec![AgentRecord::zeroed(); n + 1],
                events: Vec::with_capacity(RECENT_EVENTS),
            },
            buf: Vec::new(),
            report: TelemetryReport::default(),
        }
    }

    /// Observers attached now.
    pub fn observers(&self) -> usize {
        self.sink.observers()
    }

    fn push_event(&mut self, kind: u16, level: u8, agent: Option<usize>, tick: u64, text: &str) {
        let seq = self.header.events_total;
        self.header.events_total += 1;
        let t = topology::tick_time(tick, self.dt);
        self.recent
            .push_back(EventRecord::new(seq, kind, level, agent, tick, t, text));
        if self.recent.len() > RECENT_EVENTS {
            self.recent.pop_front();
        }
    }

    /// Takes the events raised since the last call.
    fn gather(&mut self, ev: &EventSources) {
        for e in &ev.faults[self.told.0.min(ev.faults.len())..] {
            let (level, text) = fault_text(e);
            let tick = (e.t / self.dt).round() as u64;
            self.push_event(EVENT_FAULT, level, e.agent, tick, &text);
        }
        for e in &ev.epochs[self.told.1.min(ev.epochs.len())..] {
            self.push_event(EVENT_EPOCH, LEVEL_INFO, None, e.tick, &epoch_text(e));
        }
        for e in &ev.refused[self.told.2.min(ev.refused.len())..] {
            let tick = (e.t / self.dt).round() as u64;
            let first = e.error.lines().next().unwrap_or("");
            self.push_event(
                EVENT_EDIT_REFUSED,
                LEVEL_WARN,
                None,
                tick,
                &format!("graph edit refused: {first}"),
            );
        }
        for c in &ev.conflicts[self.told.3.min(ev.conflicts.len())..] {
            let tick = (c.t / self.dt).round() as u64;
            self.push_event(
                EVENT_CONFLICT,
                LEVEL_WARN,
                Some(c.pair[1]),
                tick,
                &conflict_text(c),
            );
        }
        self.told = (
            ev.faults.len(),
            ev.epochs.len(),
            ev.refused.len(),
            ev.conflicts.len(),
        );
    }

    /// Tick `v.k` is over (recorded or not): publishes its frame when it is a recorded
    /// tick and someone listens.
    pub fn tick<const D: usize, const N: usize>(
        &mut self,
        v: &TickView<D, N>,
    ) -> Result<(), wire::LinkError> {
        let recorded = v.k.is_multiple_of(self.record_every) || v.k == self.last_tick;
        if !recorded {
            return Ok(());
        }
        self.gather(&v.events);
        let observers = self.sink.observers();
        self.report.observers_max = self.report.observers_max.max(observers);
        if observers == 0 {
            return Ok(());
        }
        self.publish(v, v.k == self.last_tick)
    }

    /// The frame that tells observers the run is over when it stopped before its last tick
    /// (the frame of the last tick is marked final itself).
    pub fn stopped<const D: usize, const N: usize>(
        &mut self,
        v: &TickView<D, N>,
    ) -> Result<(), wire::LinkError> {
        self.gather(&v.events);
        if self.sink.observers() == 0 {
            return Ok(());
        }
        self.publish(v, true)
    }

    fn publish<const D: usize, const N: usize>(
        &mut self,
        v: &TickView<D, N>,
        last: bool,
    ) -> Result<(), wire::LinkError> {
        let TickView {
            k,
            x,
            ts,
            current,
            epoch,
            health,
            errors,
            moving,
            fleet,
            ..
        } = *v;
        if self.infos_epoch != Some(epoch) {
            self.infos = (0..=current.n())
                .map(|i| EpochInfo::for_agent(current, i, epoch, 0))
                .collect();
            self.infos_epoch = Some(epoch);
        }
        let cut: Vec<usize> = health.cut_off();
        for (i, a) in self.frame.agents.iter_mut().enumerate() {
            let info = &self.infos[i];
            a.x = [0.0; wire::MAX_STATE];
            a.x[..N].copy_from_slice(x[i].as_slice());
            a.u = [0.0; wire::MAX_INPUT];
            a.u[..D].copy_from_slice(ts.applied[i].as_slice());
            a.u_cmd = [0.0; wire::MAX_INPUT];
            a.u_cmd[..D].copy_from_slice(ts.commanded[i].as_slice());
            a.gamma_hat = ts.gamma_hat[i];
            a.alpha = ts.alpha[i].unwrap_or(f64::NAN);
            a.offset = match moving.get(i).copied().flatten() {
                // the target of a moving formation, where it is now
                Some(p) => std::array::from_fn(|r| if r < D { p[r] } else { 0.0 }),
                None if i == 0 => [0.0; 3],
                None => info.offset,
            };
            a.error = errors[i];
            a.parents = if i == 0 {
                [0; wire::msg::ID_WORDS]
            } else {
                info.parents
            };
            a.health = match health.health(i) {
                Health::Alive => HEALTH_ALIVE,
                Health::Dead => HEALTH_DEAD,
                Health::Silent => HEALTH_SILENT,
            };
            a.cut_off = u8::from(cut.contains(&i));
            a.vehicle = fleet.map_or(VehicleRecord::ABSENT, |f| vehicle_record(f, i));
        }
        let h = &mut self.header;
        h.tick = k;
        h.t = topology::tick_time(k, self.dt);
        h.epoch = epoch;
        h.dropped = self.report.dropped;
        h.events = self.recent.len() as u32;
        h.flags &= !(FRAME_FINAL | FRAME_VEHICLES);
        if last {
            h.flags |= FRAME_FINAL;
        }
        if fleet.is_some() {
            h.flags |= FRAME_VEHICLES;
        }
        self.frame.header = *h;
        self.frame.events.clear();
        self.frame.events.extend(self.recent.iter().copied());
        self.frame.write(&mut self.buf);
        let missed = self.sink.publish(&self.buf)?;
        self.header.seq += 1;
        self.report.frames += 1;
        self.report.dropped += missed;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4};

    fn fleet(feedback: &str) -> Fleet {
        let text = format!(
            "name = \"q\"\nprotocol = \"adaptive\"\nmodel = \"quadrotor\"\ndim = 2\nepsilon = 0.01\ndt = 0.002\nduration = 1.0\n[vehicle]\naltitude = 1.0\nfeedback = \"{feedback}\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n[followers]\ninput_bound = 3.0\n[[follower]]\nid = 1\np = [1.0, 0.5]\n[graph]\nedges = [\"0 -> 1\"]\n"
        );
        let swarm = Swarm::parse(&text, std::path::Path::new("q.toml")).unwrap();
        let mut f = Fleet::from_swarm(&swarm).unwrap().unwrap();
        let x = vec![
            Vector4::new(0.0, 0.0, 0.0, 0.0),
            Vector4::new(1.0, 0.5, 0.1, 0.2),
        ];
        f.command(&x, &[Vector2::zeros(), Vector2::new(0.3, 0.0)]);
        f
    }

    #[test]
    fn a_vehicle_record_is_the_vehicles_state_and_its_position_reference() {
        let f = fleet("reference");
        let r = vehicle_record(&f, 1);
        let s = &f.states[1];
        assert_eq!(r.p, [s.p.x, s.p.y, s.p.z]);
        assert_eq!(
            r.p,
            [1.0, 0.5, 1.0],
            "a 2-D swarm's vehicle at the altitude"
        );
        assert_eq!(r.v, [s.v.x, s.v.y, s.v.z]);
        assert_eq!(r.q, [s.q[0], s.q[1], s.q[2], s.q[3]]);
        assert_eq!(r.w, [s.w.x, s.w.y, s.w.z]);
        assert_eq!(r.reference(), Some([1.0, 0.5, 1.0]));
        // measured: no position reference on the formation's axes
        let r = vehicle_record(&fleet("measured"), 1);
        assert!(r.p_ref[0].is_nan() && r.p_ref[1].is_nan());
        assert_eq!(r.p_ref[2], 1.0);
        assert_eq!(r.reference(), None);
    }
}
