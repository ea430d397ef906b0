//! The plant of a swarm whose members are processes, on any [`PlantLink`]: per tick, poll
//! the graph file, send every agent its state, collect the commands (all of them in
//! lockstep; whatever came by the deadline in real time), apply them under the `[faults]`
//! policies, record, step.
//!
//! Lockstep is deterministic, so its record equals the in-process reference's byte for
//! byte (only `wall_seconds` and `mode` differ in the summary) as long as no process
//! dies. In real time tick k starts at `t0 + k dt` whatever the agents do: each agent's
//! newest command is held (zero-order hold) until a newer one arrives; a command that is
//! not there by its tick's deadline is a missed tick, one that arrives after it is late.

use anyhow::Context as _;
use std::path::Path;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::SVector;
use topology::{Mode, Swarm};
use wire::faults::Input;
use wire::plant::PlantSide;
use wire::{CommandMsg, PlantLink, MAX_STATE};

use swarm_shell::placement::Placement;

use crate::live::{Change, LiveGraph};
use crate::plant::Plant;
use crate::record::{Recorder, RunFacts, TickState};
use crate::reference::Ideal;
use crate::samples::Samples;
use crate::summary::{
    AgentTiming, HostReport, RealtimeReport, Summary, TickWall, KEPT_UP_PERCENT, PLANT_RECEIVER,
};
use crate::takeover::Takeover;
use crate::telemetry::{EventSources, NoTelemetry, Telemetry, TickView};
use wire::telemetry::TelemetrySink;

/// Options of a run of the plant process.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// lockstep or real time
    pub mode: Mode,
    /// how long to wait for every process to join
    pub startup_timeout: Duration,
    /// show a progress bar on stderr (hidden anyway when stderr is not a terminal)
    pub progress: bool,
    /// where the swarm's processes run, for the record
    pub placement: Option<Placement>,
    /// lockstep: fly at most this many simulated seconds per wall second (None: as fast
    /// as the swarm can). The numbers stay those of lockstep; only the wall clock
    /// stretches, so that a person, or a supervisor restarting a process, can follow.
    pub pace: Option<f64>,
    /// telemetry observers to wait for before the first tick (within `startup_timeout`),
    /// so that a recording (`--record`) starts at t = 0; observers attaching later are
    /// served from their first frame on
    pub observers: usize,
    /// the vehicles of `model = "quadrotor"` are flown by this remote (real vehicles over
    /// MAVLink) instead of simulated; `None` for the plant's own
    pub remote: Option<crate::fleet::RemoteHandle>,
}

/// The first steps of every plant process (`plant-sim run`, `vehicle-plant`): claims
/// `swarm`'s name (refusing a second live plant of it, cleaning what dead processes of
/// an earlier run left) and creates the plant's node, from which the caller opens its
/// link.
pub fn claim_plant_node(
    swarm: &Swarm,
) -> Result<(link_iceoryx2::SwarmConfig, link_iceoryx2::SwarmNode), link_iceoryx2::IoxError> {
    let config = link_iceoryx2::config(&swarm.name)?;
    let cleaned = link_iceoryx2::claim_swarm(&config, &swarm.name)?;
    if cleaned > 0 {
        tracing::warn!(
            cleaned,
            "removed resources of dead processes of an earlier run"
        );
    }
    let node = link_iceoryx2::node(&config, link_iceoryx2::PLANT_NODE)?;
    Ok((config, node))
}

/// Runs the plant of `swarm` on `link` and writes the run directory `out`.
pub fn run_plant<L: PlantLink>(
    swarm: &Swarm,
    link: L,
    out: &Path,
    opts: &RunOptions,
) -> anyhow::Result<Summary> {
    run_plant_observed(swarm, link, &mut NoTelemetry, out, opts)
}

/// [`run_plant`], publishing the telemetry frames of the record into `telemetry`.
pub fn run_plant_observed<L: PlantLink>(
    swarm: &Swarm,
    link: L,
    telemetry: &mut dyn TelemetrySink,
    out: &Path,
    opts: &RunOptions,
) -> anyhow::Result<Summary> {
    topology::with_dims!(swarm.model, swarm.dim, |D, N| run::<D, N, L>(
        swarm, link, telemetry, out, opts
    ))
}

/// What the plant shows while it runs: the progress bar it owns (hidden when asked, or
/// when stderr is no terminal) and a log line every 5 simulated seconds (for the log
/// reader, and for the tests, which act at simulated times).
pub(crate) struct Progress {
    bar: ProgressBar,
    ticks: u64,
    every_5s: u64,
    dt: f64,
    duration: f64,
}

impl Progress {
    pub(crate) fn new(swarm: &Swarm, show: bool) -> Self {
        let ticks = swarm.ticks();
        let bar = if show {
            ProgressBar::new(ticks + 1)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} t = {msg} ({per_sec}, eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self {
            bar,
            ticks,
            every_5s: ((5.0 / swarm.dt).round() as u64).max(1),
            dt: swarm.dt,
            duration: swarm.duration,
        }
    }

    pub(crate) fn tick(&self, k: u64) {
        if k.is_multiple_of(self.every_5s) {
            tracing::info!("sim time {} s", (k / self.every_5s) * 5);
        }
        if k.is_multiple_of(256) || k == self.ticks {
            self.bar.set_position(k + 1);
            self.bar
                .set_message(format!("{:.2} s / {} s", k as f64 * self.dt, self.duration));
        }
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A state padded to the wire's fixed size.
fn pad<const N: usize>(x: &SVector<f64, N>) -> [f64; MAX_STATE] {
    let mut a = [0.0; MAX_STATE];
    a[..N].copy_from_slice(x.as_slice());
    a
}

/// How far ahead an epoch is announced: 2 ticks in lockstep; 50 ms in real time, time for
/// every agent to open its channels to new neighbours before the switch.
fn lead(mode: Mode, dt: f64) -> u64 {
    match mode {
        Mode::Realtime => (0.05 / dt).ceil() as u64,
        _ => 2,
    }
}

/// The real-time book: per agent, missed ticks, late commands and data ages.
struct Timing {
    late: Vec<u64>,
    missed: Vec<u64>,
    /// per agent, and over all followers: histograms (3 significant digits), so that the
    /// book's size does not grow with the run's length (a soak of hours)
    ages_us: Vec<Samples>,
    all_ages_us: Samples,
    seen_tick: Vec<Option<u64>>,
    overruns: u64,
    /// ticks flown
    ticks: u64,
    /// agent-ticks at which a command was due (every tick for the leader, the control
    /// ticks for the followers)
    due: u64,
}

impl Timing {
    fn new(n: usize) -> Self {
        Self {
            late: vec![0; n + 1],
            missed: vec![0; n + 1],
            ages_us: vec![Samples::new(); n + 1],
            all_ages_us: Samples::new(),
            seen_tick: vec![None; n + 1],
            overruns: 0,
            ticks: 0,
            due: 0,
        }
    }

    /// Agent `i`'s newest command at the end of tick `k`. `due` is the tick whose command
    /// must be in by now, when one must: `k` itself for the leader and at the plant's own
    /// period; under a control period of M ticks a follower's command of compute tick
    /// `k0` is due by the end of its period (`k = k0 + M - 1`), and arriving after its own
    /// tick it is late but not missed (the plant applies it from the tick it came).
    fn note(&mut self, i: usize, c: Option<&CommandMsg>, due: Option<u64>) {
        if i == 0 {
            self.ticks += 1;
        }
        if let Some(d) = due {
            self.due += 1;
            if c.is_none_or(|c| c.tick < d) {
                self.missed[i] += 1;
            }
        }
        if let Some(c) = c {
            if self.seen_tick[i] != Some(c.tick) {
                self.seen_tick[i] = Some(c.tick);
                if i > 0 {
                    self.ages_us[i].record(u64::from(c.age_us));
                    self.all_ages_us.record(u64::from(c.age_us));
                }
            }
        }
    }

    fn report(self, parent_wait_ms: f64) -> RealtimeReport {
        let agents: Vec<AgentTiming> = (0..self.missed.len())
            .map(|i| {
                let (p50, p99, max) = self.ages_us[i].quantiles(1e3);
                AgentTiming {
                    id: i,
                    missed_ticks: self.missed[i],
                    late_commands: self.late[i],
                    age_ms_p50: p50,
                    age_ms_p99: p99,
                    age_ms_max: max,
                }
            })
            .collect();
        let (p50, p99, max) = self.all_ages_us.quantiles(1e3);
        let missed: u64 = self.missed.iter().sum();
        RealtimeReport {
            parent_wait_ms,
            agent_ticks: self.due,
            kept_up: 100.0 * missed as f64 <= KEPT_UP_PERCENT * self.due as f64,
            plant_overruns: self.overruns,
            missed_ticks: self.missed.iter().sum(),
            late_commands: self.late.iter().sum(),
            age_ms_p50: p50,
            age_ms_p99: p99,
            age_ms_max: max,
            agents,
        }
    }
}

/// Prints to the console (stderr, where `swarm.sh` shows it) at most once per `every`.
struct Console {
    every: Duration,
    last: Option<Instant>,
}

impl Console {
    fn new(every: Duration) -> Self {
        Self { every, last: None }
    }

    fn say(&mut self, msg: impl FnOnce() -> String) {
        if self.last.is_none_or(|t| t.elapsed() >= self.every) {
            self.last = Some(Instant::now());
            eprintln!("plant-sim: {}", msg());
        }
    }
}

fn run<const D: usize, const N: usize, L: PlantLink>(
    swarm: &Swarm,
    link: L,
    telemetry: &mut dyn TelemetrySink,
    out: &Path,
    opts: &RunOptions,
) -> anyhow::Result<Summary> {
    PlantLoop::<D, N, L>::start(swarm, link, telemetry, out, opts)?.fly()
}

/// The plant's event loop as a value, one method per step, the shape of iceoryx2's and
/// dora's event loops: [`start`](Self::start) (the run directory, the members' join, the
/// observers), then per tick [`exchange`](Self::exchange) (the graph's epochs, the states
/// out, the commands in: the one step where lockstep and real time differ) and
/// [`record`](Self::record) (saturate, record, publish, tell the faults), and at the end
/// [`finish`](Self::finish) (stop the members, write the summary). A field lives here when
/// more than one step reads it.
struct PlantLoop<'a, const D: usize, const N: usize, L: PlantLink> {
    swarm: &'a Swarm,
    opts: &'a RunOptions,
    /// `opts.mode` is real time (else lockstep)
    realtime: bool,
    rec: Recorder<D, N>,
    /// the ideal run the vehicles are compared with, under `model = "quadrotor"`; its
    /// states go to the recorder tick by tick
    ideal: Option<Ideal<D, N>>,
    side: PlantSide<L>,
    tele: Telemetry<'a>,
    /// the telemetry failed once: reported then, and the run went on without it
    tele_failed: bool,
    plant: Plant<D, N>,
    ts: TickState<D>,
    /// the followers' laws, flown by the plant under `dead_follower = "law"`
    takeover: Option<Takeover<D, N>>,
    /// what the agents sense of each other, sent with their states
    sensors: Option<crate::plant::Sensors>,
    /// each agent's command of this tick (lockstep) or its newest (real time)
    cmds: Vec<Option<CommandMsg>>,
    timing: Timing,
    live: LiveGraph,
    /// how far ahead an epoch is announced, ticks ([`lead`])
    lead: u64,
    bar: Progress,
    /// `dt` on the wall clock
    period: Duration,
    /// wall time per tick, ns
    tick_ns: Samples,
    /// the console of a slow swarm: a lockstep tick that waits, real time falling behind
    slow: Console,
    /// fault events printed so far
    faults_told: usize,
    /// real time, at the last look at the lag: missed agent-ticks, when, due agent-ticks
    behind: (u64, Instant, u64),
    /// the last tick flown
    flown: Option<u64>,
    /// when tick 0 started: tick k is due at `t0 + k dt`
    t0: Instant,
}

impl<'a, const D: usize, const N: usize, L: PlantLink> PlantLoop<'a, D, N, L> {
    /// Creates the run directory (failing here, before anything flies, when it cannot be
    /// written), waits for every member and for the observers a recording needs, and
    /// starts the clock.
    fn start(
        swarm: &'a Swarm,
        link: L,
        telemetry: &'a mut dyn TelemetrySink,
        out: &Path,
        opts: &'a RunOptions,
    ) -> anyhow::Result<Self> {
        let n = swarm.n();
        let unwritable = || {
            format!(
                "cannot write the run directory {} (give --out a folder you can write, on a disk with room)",
                out.display()
            )
        };
        let mut rec = Recorder::<D, N>::create(out, swarm, opts.mode).with_context(unwritable)?;
        let ideal = Ideal::<D, N>::of(swarm).with_context(unwritable)?;
        let mut plant = Plant::from_swarm(swarm)?;
        match (&mut plant.fleet, &opts.remote) {
            (Some(f), Some(r)) => f.set_remote(r.clone()),
            (None, Some(_)) => anyhow::bail!(
                "{}: vehicles flown elsewhere need model = \"quadrotor\" and a [vehicle] table",
                swarm.path.display()
            ),
            _ => {}
        }
        // the plant's own vehicles take off while the members join: the protocol starts at
        // rest. Real vehicles take off only once every member is up, and from there on the
        // flight's first tick follows at once: no vehicle is airborne while a member that
        // may never come is awaited.
        let remote = opts.remote.is_some();
        if !remote {
            rec.take_off(&mut plant)?;
        }
        let mut side = PlantSide::new(link, swarm);
        let started = join(&mut side, n, opts)?;
        if remote {
            if let Err(e) = rec.take_off(&mut plant) {
                // the events of a start that failed (which vehicle, which step) are kept
                let facts = RunFacts::before_start(started.elapsed().as_secs_f64());
                if let Err(w) = rec.finish(swarm, opts.mode, facts, plant.fleet.as_ref()) {
                    tracing::warn!("the summary of the failed start: {w}");
                }
                return Err(anyhow::Error::from(e).context(format!(
                    "the vehicles' start failed; {} has each vehicle's events, marked \"complete\": false",
                    out.join("summary.json").display()
                )));
            }
        }
        let tele = Telemetry::new(telemetry, swarm);
        await_observers(&tele, opts, started)?;
        tracing::info!("starting");
        Ok(Self {
            swarm,
            opts,
            realtime: opts.mode == Mode::Realtime,
            rec,
            ideal,
            side,
            tele,
            tele_failed: false,
            plant,
            ts: TickState::new(swarm),
            takeover: Takeover::of(swarm, &topology::analysis::riccati_p(swarm, swarm.epsilon)?),
            sensors: crate::plant::Sensors::of(swarm),
            cmds: vec![None; n + 1],
            timing: Timing::new(n),
            live: LiveGraph::watch(swarm),
            lead: lead(opts.mode, swarm.dt),
            bar: Progress::new(swarm, opts.progress),
            period: Duration::from_secs_f64(swarm.dt),
            tick_ns: Samples::new(),
            slow: Console::new(Duration::from_secs(5)),
            faults_told: 0,
            behind: (0, Instant::now(), 0),
            flown: None,
            t0: Instant::now(),
        })
    }

    /// Flies tick 0 to the last, then [`finish`](Self::finish)es: a member or a link that
    /// fails mid-run stops the flight, and what was flown is written all the same.
    fn fly(mut self) -> anyhow::Result<Summary> {
        let ticks = self.swarm.ticks();
        let mut stopped = None;
        for k in 0..=ticks {
            self.pace(k);
            let tick_start = Instant::now();
            if self.realtime && tick_start > self.t0 + self.period * k as u32 + self.period {
                self.timing.overruns += 1;
            }
            if let Err(e) = self.exchange(k, tick_start) {
                stopped = Some(e);
                break;
            }
            self.record(k, tick_start)?;
            if self.realtime {
                self.watch_lag(k);
            }
            if k == ticks {
                break;
            }
            if let Err(e) = self
                .plant
                .step(&self.ts.applied, self.swarm.dt, self.swarm.time_of(k))
            {
                stopped = Some(e.into());
                break;
            }
        }
        self.finish(stopped)
    }

    /// Lockstep under `--pace`: waits until tick `k` is due at the pace asked for.
    fn pace(&self, k: u64) {
        if let (false, Some(pace)) = (self.realtime, self.opts.pace) {
            let due = self.t0 + Duration::from_secs_f64(k as f64 * self.swarm.dt / pace);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
    }

    /// Tick `k`'s traffic: the graph's epochs, every agent's state out, the commands in.
    /// An error here (a member gone for good, a broken link) stops the flight.
    fn exchange(&mut self, k: u64, tick_start: Instant) -> anyhow::Result<()> {
        self.follow_graph(k)?;
        let followers = !self.realtime || self.swarm.followers_active_at(k);
        let plant = &self.plant;
        let sensed = match &mut self.sensors {
            Some(s) => s.sense::<D, N>(&plant.x),
            None => &[],
        };
        self.side.send_states(
            k,
            |i| pad(&plant.x[i]),
            sensed,
            self.live.infos(),
            followers,
        )?;
        if self.realtime {
            self.collect_realtime(k, tick_start)
        } else {
            self.collect_lockstep(k)
        }
    }

    /// Polls the graph file: hands the leader an announced epoch's new input, and takes a
    /// switched epoch's offsets and graph at its tick.
    fn follow_graph(&mut self, k: u64) -> anyhow::Result<()> {
        match self.live.poll(k, self.lead) {
            Change::Announced { leader: Some(e) } => self.side.send_leader_epoch(e.to_bytes())?,
            Change::Switched => {
                self.rec.offsets_from(&self.live.current, k);
                if let Some(t) = &mut self.takeover {
                    t.offsets_from(&self.live.current, k);
                }
                self.side.set_graph(&self.live.current.graph, k);
            }
            Change::Announced { leader: None } | Change::None => {}
        }
        Ok(())
    }

    /// Real time: the newest command of each agent by the tick's deadline, held until a
    /// newer one arrives, and the book of which were missed.
    fn collect_realtime(&mut self, k: u64, tick_start: Instant) -> anyhow::Result<()> {
        let deadline = (self.t0 + self.period * (k as u32 + 1)).max(tick_start);
        self.side
            .collect_realtime(k, deadline, &mut self.cmds, &mut self.timing.late)?;
        let m = self.swarm.laws.control_ticks;
        for i in 0..self.cmds.len() {
            let cmd = self.cmds[i];
            let due = if i == 0 || m == 1 {
                Some(k)
            } else {
                (k + 1).is_multiple_of(m).then(|| k + 1 - m)
            };
            self.timing.note(i, cmd.as_ref(), due);
            if let Some(c) = &cmd {
                self.ts.take(i, c);
            }
        }
        // every command taken first: a law the plant flies reads its neighbours' newest
        // gamma_hat, whatever their ids
        for i in 0..self.cmds.len() {
            let cmd = self.cmds[i];
            let input = match (self.side.input(i), &self.takeover) {
                // a cut host's agent is not given up for seconds: its stale command is
                // not held that long either
                (Input::Commanded, Some(t)) if t.stale(i, k, cmd.as_ref()) => Input::Law,
                (input, _) => input,
            };
            match input {
                Input::Law => self.ts.commanded[i] = self.law_of(i, k),
                Input::Zero => {
                    self.ts.commanded[i] = SVector::zeros();
                    self.ts.safety[i] = 0;
                }
                // from its state now, at its own bound: to rest, then held there
                Input::Brake => {
                    self.ts.commanded[i] = topology::math::dynamics::brake(
                        &self.plant.x[i],
                        self.plant.bounds[i],
                        self.swarm.dt,
                    );
                    self.ts.safety[i] = 0;
                }
                Input::Commanded | Input::HoldLast => {}
            }
        }
        Ok(())
    }

    /// Lockstep: every agent's command of tick `k`, or what the `[faults]` policies put
    /// in place of a missing one; a wait of more than 2 s names who it waits for.
    fn collect_lockstep(&mut self, k: u64) -> anyhow::Result<()> {
        let (slow, dt) = (&mut self.slow, self.swarm.dt);
        self.side
            .collect_lockstep(k, &mut self.cmds, |waited, missing| {
                if waited > Duration::from_secs(2) {
                    slow.say(|| {
                        format!(
                            "tick {k} (t = {:.3} s) has waited {:.1} s for {}",
                            k as f64 * dt,
                            waited.as_secs_f64(),
                            names(missing)
                        )
                    });
                }
            })?;
        for (i, c) in self.cmds.iter().enumerate() {
            if let Some(c) = c {
                self.ts.take(i, c);
            }
        }
        for i in 0..self.cmds.len() {
            match (self.cmds[i], self.side.input(i)) {
                (Some(_), _) => {}
                (None, Input::Law) => self.ts.commanded[i] = self.law_of(i, k),
                (None, Input::Zero) => {
                    self.ts.commanded[i] = SVector::zeros();
                    self.ts.safety[i] = 0;
                }
                // from its state now, at its own bound: to rest, then held there
                (None, Input::Brake) => {
                    self.ts.commanded[i] = topology::math::dynamics::brake(
                        &self.plant.x[i],
                        self.plant.bounds[i],
                        self.swarm.dt,
                    );
                    self.ts.safety[i] = 0;
                }
                // held: the last command (and the last gamma_hat, alpha it reported)
                (None, _) => {}
            }
        }
        Ok(())
    }

    /// Follower `i`'s own law at tick `k`, flown by the plant (`dead_follower = "law"`).
    fn law_of(&mut self, i: usize, k: u64) -> SVector<f64, D> {
        let sensed = self
            .sensors
            .as_ref()
            .and_then(|s| s.sensed.get(i))
            .map_or(&[][..], |s| s.vehicles());
        match &mut self.takeover {
            Some(t) => {
                let (u, bits) =
                    t.command(i, k, &self.plant.x, &self.ts, &self.live.current, sensed);
                self.ts.safety[i] = bits;
                u
            }
            // Input::Law comes only from that policy, which makes the takeover
            None => self.ts.commanded[i],
        }
    }

    /// Tick `k`'s inputs saturated, the tick recorded and published, its faults told.
    fn record(&mut self, k: u64, tick_start: Instant) -> anyhow::Result<()> {
        self.ts.saturate(&self.plant);
        if let Some(f) = &mut self.plant.fleet {
            for i in 0..self.cmds.len() {
                f.failsafe(i, self.side.input(i) == Input::Brake);
            }
        }
        self.plant.command(&self.ts.applied);
        self.rec
            .tick(k, &self.plant.x, &self.ts, self.live.epoch())?;
        let ideal = self.ideal.as_mut().map(|i| i.at(k));
        self.rec.vehicles(k, self.plant.fleet.as_ref(), ideal)?;
        if let Some(i) = &mut self.ideal {
            i.advance(k)?;
        }
        let view = tick_view(k, &self.plant, &self.ts, &self.live, &self.side, &self.rec);
        observer_trouble(self.tele.tick(&view), &mut self.tele_failed);
        self.flown = Some(k);
        self.bar.tick(k);
        self.tick_ns.record(tick_start.elapsed().as_nanos() as u64);
        // what a user must hear of at once, not only in the log
        for e in &self.side.health.events[self.faults_told..] {
            eprintln!(
                "plant-sim: fault at t = {:.3} s: {} {}",
                e.t,
                e.who(),
                e.event.as_str()
            );
        }
        self.faults_told = self.side.health.events.len();
        Ok(())
    }

    /// Real time, once a second: warns when more than a tenth of the last second's
    /// agent-ticks were missed.
    fn watch_lag(&mut self, k: u64) {
        if self.behind.1.elapsed() < Duration::from_secs(1) {
            return;
        }
        let missed: u64 = self.timing.missed.iter().sum();
        let share =
            (missed - self.behind.0) as f64 / (self.timing.due - self.behind.2).max(1) as f64;
        if share > 0.1 {
            let dt = self.swarm.dt;
            self.slow.say(|| {
                format!(
                    "real time is falling behind at t = {:.1} s: {:.0} % of the last second's agent-ticks were missed",
                    k as f64 * dt,
                    100.0 * share
                )
            });
        }
        self.behind = (missed, Instant::now(), self.timing.due);
    }

    /// Ends the run: the observers' last frame after an early stop, the members stopped
    /// after a complete one, and in either case the summary of what was flown (marked
    /// incomplete after a stop, which is then the error returned).
    fn finish(mut self, stopped: Option<anyhow::Error>) -> anyhow::Result<Summary> {
        let ticks = self.swarm.ticks();
        let wall = self.t0.elapsed().as_secs_f64();
        self.bar.finish();
        if stopped.is_some() {
            let view = tick_view(
                self.flown.unwrap_or(0),
                &self.plant,
                &self.ts,
                &self.live,
                &self.side,
                &self.rec,
            );
            observer_trouble(self.tele.stopped(&view), &mut self.tele_failed);
        }
        let telemetry_report = self.tele.report;
        if stopped.is_none() {
            self.side.stop(ticks + 1, self.live.infos())?;
            // the agents are done; the vehicles come down
            self.rec.land(&mut self.plant)?;
        }
        let swarm = self.swarm;
        let parent_wait_ms = swarm.realtime.parent_wait_seconds(swarm.dt) * 1e3;
        let realtime_report = self.realtime.then(|| self.timing.report(parent_wait_ms));
        if let Some(r) = &realtime_report {
            tracing::info!(
                missed = r.missed_ticks,
                late = r.late_commands,
                overruns = r.plant_overruns,
                "real-time run finished"
            );
        }
        let side = &mut self.side;
        let flown = self.flown;
        let facts = RunFacts {
            wall_seconds: wall,
            rejected: std::iter::once((PLANT_RECEIVER.to_string(), side.rejected))
                .chain(
                    side.member_rejected
                        .iter()
                        .enumerate()
                        .filter(|(_, r)| r.total() > 0)
                        .map(|(i, r)| (wire::member_name(i), *r)),
                )
                .collect(),
            tick_wall_us: TickWall::from_nanos(&self.tick_ns),
            epochs: std::mem::take(&mut self.live.epochs),
            rejected_edits: std::mem::take(&mut self.live.rejected),
            faults: std::mem::take(&mut side.health.events),
            taken_over: self
                .takeover
                .as_ref()
                .map_or(Vec::new(), |t| t.report(swarm.dt)),
            realtime: realtime_report,
            placement: self.opts.placement.clone(),
            telemetry: Some(telemetry_report),
            hosts: swarm
                .hosts
                .as_ref()
                .map(|d| HostReport::of(d, &side.host_ages())),
            last_tick: stopped.as_ref().map(|_| flown.unwrap_or(0)),
        };
        // whatever stopped the run, what was flown is written, marked incomplete
        let summary = self.rec.finish(
            &self.live.current,
            self.opts.mode,
            facts,
            self.plant.fleet.as_ref(),
        )?;
        match stopped {
            Some(e) => Err(e.context(format!(
                "stopped after tick {} of {ticks}; the run directory has what was flown, marked \"complete\": false",
                flown.map_or("none".to_string(), |k| k.to_string())
            ))),
            None => Ok(summary),
        }
    }
}

/// Waits for every member to join, telling the console who is missing after 2 s; returns
/// when the wait began (the observers' wait counts from there too).
fn join<L: PlantLink>(
    side: &mut PlantSide<L>,
    n: usize,
    opts: &RunOptions,
) -> anyhow::Result<Instant> {
    tracing::info!(n, "plant up, waiting for the leader and {n} followers");
    let started = Instant::now();
    let mut joining = Console::new(Duration::from_secs(2));
    side.await_members(opts.startup_timeout, |joined, total| {
        tracing::info!("{joined} of {total} members joined");
        if joined < total && started.elapsed() > Duration::from_secs(2) {
            joining.say(|| {
                format!(
                    "{joined} of {total} members joined ({:.0} s of at most {:.0} s)",
                    started.elapsed().as_secs_f64(),
                    opts.startup_timeout.as_secs_f64()
                )
            });
        }
    })?;
    tracing::info!("every agent joined");
    Ok(started)
}

/// What tick `k` leaves for the telemetry, from the plant's parts that hold it.
fn tick_view<'a, const D: usize, const N: usize, L: PlantLink>(
    k: u64,
    plant: &'a Plant<D, N>,
    ts: &'a TickState<D>,
    live: &'a LiveGraph,
    side: &'a PlantSide<L>,
    rec: &'a Recorder<D, N>,
) -> TickView<'a, D, N> {
    TickView {
        k,
        x: &plant.x,
        ts,
        current: &live.current,
        epoch: live.epoch(),
        health: &side.health,
        errors: rec.errors(),
        moving: rec.moving(),
        events: EventSources {
            faults: &side.health.events,
            epochs: &live.epochs,
            refused: &live.rejected,
            conflicts: rec.conflicts(),
        },
        fleet: plant.fleet.as_ref(),
    }
}

/// A failing observer stream never stops a flight: it is reported once and the run
/// goes on.
fn observer_trouble(published: Result<(), wire::LinkError>, failed: &mut bool) {
    if let Err(e) = published {
        if !*failed {
            tracing::warn!("telemetry: {e}; the run goes on without it");
            eprintln!("plant-sim: telemetry: {e}; the run goes on without it");
            *failed = true;
        }
    }
}

/// Waits for the observers a recording needs, so that its first frame is t = 0.
fn await_observers(tele: &Telemetry, opts: &RunOptions, started: Instant) -> anyhow::Result<()> {
    if opts.observers == 0 {
        return Ok(());
    }
    let mut console = Console::new(Duration::from_secs(2));
    loop {
        let have = tele.observers();
        if have >= opts.observers {
            tracing::info!(have, "telemetry observers attached");
            return Ok(());
        }
        if started.elapsed() > opts.startup_timeout {
            anyhow::bail!(
                "{have} of {} telemetry observer(s) attached within {:.0} s (the recorder of --record or --view did not start: see its log in the run directory)",
                opts.observers,
                opts.startup_timeout.as_secs_f64()
            );
        }
        if started.elapsed() > Duration::from_secs(2) {
            console.say(|| {
                format!(
                    "waiting for {} telemetry observer(s), {have} attached",
                    opts.observers
                )
            });
        }
        // a poll of a shared-memory counter: the observer's attach has no event to wait on
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// "agent-3, agent-7" for a list of agent ids.
fn names(ids: &[usize]) -> String {
    let v: Vec<String> = ids.iter().map(|&i| wire::member_name(i)).collect();
    v.join(", ")
}
