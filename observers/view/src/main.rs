//! `swarm-view`: watch a running swarm in Rerun, and keep its run as `run.rrd` and
//! `run.mcap`. It attaches to the plant's telemetry service of the swarm that GRAPH names
//! (the plant may start before or after it) and ends with the run.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use bag::Bag;
use clap::Parser;
use link_iceoryx2::telemetry::TelemetrySubscriber;
use swarm_shell::placement::{allowed_cpus, observer_cpus, pin, place, CpuSpec};
use swarm_shell::{init_logging, startup_timeout};
use swarm_view::observe::{self, End, Outcome, Queue, Writers};
use swarm_view::scene::Scene;
use topology::process::{self, Sigpipe};
use topology::Swarm;

/// The Rerun release this build logs with; the viewer must be the same.
const RERUN_VERSION: &str = "0.36.3";

#[derive(Parser)]
#[command(
    version,
    about = "Watch a formation swarm in Rerun; record run.rrd and run.mcap"
)]
struct Cli {
    /// the graph file of the swarm
    graph: PathBuf,
    /// stream to a Rerun viewer (started if none listens on --port)
    #[arg(long)]
    live: bool,
    /// write the Rerun recording here (run.rrd)
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// write the ROS 2 bag here (run.mcap)
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// the Rerun viewer to start (default: `rerun` on PATH, then target/venv/bin/rerun
    /// beside this program's build)
    #[arg(long)]
    viewer: Option<PathBuf>,
    /// the viewer's gRPC port
    #[arg(long, default_value_t = 9876)]
    port: u16,
    /// seconds to wait for the swarm's plant to appear (0: it must run already)
    #[arg(long, default_value = "60", value_parser = startup_timeout)]
    wait: Duration,
    /// write the log here instead of stderr
    #[arg(long)]
    log: Option<PathBuf>,
    /// the swarm's --cpus: the observer runs on the allowed CPUs the swarm leaves free
    #[arg(long, default_value = "auto")]
    cpus: CpuSpec,
}

fn main() -> std::process::ExitCode {
    process::main("swarm-view", Sigpipe::Quiet, real_main)
}

/// The viewer to start: the one given, else `rerun` on PATH, else the one
/// `scripts/setup.sh --viewer` installs into the workspace's `target/venv`.
fn find_viewer(given: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = given {
        return Some(p.to_path_buf());
    }
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let p = dir.join("rerun");
            if p.is_file() {
                return Some(p);
            }
        }
    }
    // target/release/swarm-view -> target/venv/bin/rerun
    let exe = std::env::current_exe().ok()?;
    let p = exe.parent()?.parent()?.join("venv/bin/rerun");
    p.is_file().then_some(p)
}

fn no_viewer() -> anyhow::Error {
    anyhow::anyhow!(
        "no Rerun viewer found (looked for `rerun` on PATH and in target/venv/bin): `scripts/setup.sh --viewer` installs one (the viewer of rerun-sdk {RERUN_VERSION}, into target/venv)"
    )
}

fn stream(cli: &Cli, swarm: &Swarm) -> anyhow::Result<Option<rerun::RecordingStream>> {
    if !cli.live && cli.rrd.is_none() {
        return Ok(None);
    }
    let id = format!(
        "{}-{}-{}",
        swarm.name,
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs())
    );
    // the application is the swarm (its name is [a-z0-9_-]: a valid Rerun id as it is)
    let app = rerun::ApplicationId::try_new(format!("formation-{}", swarm.name))
        .map_err(|e| anyhow::anyhow!("Rerun application id of swarm {:?}: {e}", swarm.name))?;
    let builder = rerun::RecordingStreamBuilder::new(app).recording_id(id);
    let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
    if cli.live {
        let viewer = find_viewer(cli.viewer.as_deref()).ok_or_else(no_viewer)?;
        let opts = rerun::SpawnOptions {
            port: cli.port,
            executable_path: Some(viewer.to_string_lossy().into_owned()),
            ..Default::default()
        };
        let info = rerun::spawn(&opts)
            .with_context(|| format!("starting the Rerun viewer {}", viewer.display()))?;
        let url = format!("rerun+http://127.0.0.1:{}/proxy", info.port);
        let uri = url
            .parse()
            .map_err(|e| anyhow::anyhow!("viewer address {url}: {e}"))?;
        sinks.push(Box::new(rerun::sink::GrpcSink::new(uri)));
        eprintln!(
            "swarm-view: streaming swarm {:?} to the Rerun viewer at {url}",
            swarm.name
        );
    }
    if let Some(path) = &cli.rrd {
        let file = rerun::sink::FileSink::new(path)
            .with_context(|| format!("creating {}", path.display()))?;
        sinks.push(Box::new(file));
    }
    Ok(Some(builder.set_sinks(sinks)?))
}

/// Lowers the calling thread's scheduling priority: the writers yield the cores to the
/// swarm, while the reader thread keeps the process's own and drains the plant's buffer
/// in time.
fn yield_to_the_swarm() {
    // SAFETY: setpriority on this thread's own id changes nothing but its nice value.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// Reads the telemetry of `swarm` into `queue` until the run ends.
fn read(swarm: &Swarm, wait: Duration, mut queue: Queue) -> u64 {
    let end = match read_inner(swarm, wait, &mut queue) {
        Ok(e) => e,
        Err(e) => End::Failed(format!("{e:#}")),
    };
    // this node is gone: if it was the swarm's last process, its shared memory goes too
    // (the plant leaves it to whoever leaves last)
    if let Ok(config) = link_iceoryx2::config(&swarm.name) {
        let _ = link_iceoryx2::release_swarm(&config, &swarm.name);
    }
    queue.end(end);
    queue.dropped
}

fn read_inner(swarm: &Swarm, wait: Duration, queue: &mut Queue) -> anyhow::Result<End> {
    let config = link_iceoryx2::config(&swarm.name)?;
    let node = link_iceoryx2::node(&config, &format!("view-{}", std::process::id()))?;
    let sub = TelemetrySubscriber::open(&node, &swarm.name)?;
    let started = Instant::now();
    let mut plant_seen = false;
    let mut looked = Instant::now() - Duration::from_secs(1);
    loop {
        let mut got = false;
        while let Some(bytes) = sub.recv()? {
            got = true;
            plant_seen = true;
            if queue.frame(bytes) {
                return Ok(End::Final);
            }
        }
        if !got && looked.elapsed() >= Duration::from_millis(250) {
            looked = Instant::now();
            let alive = link_iceoryx2::alive_nodes(&config)?
                .iter()
                .any(|(n, _)| n == link_iceoryx2::PLANT_NODE);
            if alive {
                plant_seen = true;
            } else if plant_seen {
                // drain what it sent before it went
                while let Some(bytes) = sub.recv()? {
                    if queue.frame(bytes) {
                        return Ok(End::Final);
                    }
                }
                return Ok(End::PlantGone);
            } else if started.elapsed() > wait {
                anyhow::bail!(
                    "no plant of swarm {:?} is running (waited {:.0} s): start the swarm with scripts/swarm.sh {}",
                    swarm.name,
                    wait.as_secs_f64(),
                    swarm.path.display()
                );
            }
        }
        // SIGINT/SIGTERM end the recording; a SIGCONT that cut the pause short does not
        if link_iceoryx2::pause(&node, Duration::from_millis(1)) == link_iceoryx2::Pause::Stop {
            return Ok(End::Interrupted);
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    init_logging(cli.log.as_deref()).context("opening the log file")?;
    let swarm = Swarm::load(&cli.graph)?;
    if !cli.live && cli.rrd.is_none() && cli.mcap.is_none() {
        anyhow::bail!("nothing to do: give --live, --rrd PATH and/or --mcap PATH");
    }
    let allowed = allowed_cpus();
    let free = observer_cpus(
        &place(&cli.cpus, &swarm.name, swarm.n(), &allowed),
        &allowed,
    );
    pin(&free).map_err(anyhow::Error::msg)?;
    tracing::info!(cpus = ?free, "observer placed (empty: anywhere, at a lower priority)");
    let rec = stream(&cli, &swarm)?;
    let frame_dt = swarm.dt * swarm.record_every as f64;
    let scene = rec.map(|r| Scene::new(r, frame_dt));
    let bag = match &cli.mcap {
        Some(p) => {
            Some(Bag::create(p, swarm.n()).with_context(|| format!("creating {}", p.display()))?)
        }
        None => None,
    };
    let mut writers = Writers { scene, bag };
    let (queue, drain) = observe::queue();
    let wait = cli.wait;
    let reader_swarm = swarm.clone();
    let reader = std::thread::Builder::new()
        .name("telemetry-reader".into())
        .spawn(move || read(&reader_swarm, wait, queue))
        .context("starting the reader thread")?;
    yield_to_the_swarm();
    let outcome = observe::write_all(drain, &mut writers);
    let queue_dropped = reader.join().unwrap_or(0);
    let Writers { scene, bag } = writers;
    let messages = match bag {
        Some(b) => Some(b.finish()?),
        None => None,
    };
    if let Some(s) = &scene {
        s.stream()
            .flush_blocking()
            .context("flushing the Rerun stream")?;
    }
    let outcome = outcome?;
    report(&outcome, queue_dropped, messages, &cli);
    match outcome.end {
        Some(End::Failed(e)) => anyhow::bail!("{e}"),
        _ => Ok(()),
    }
}

fn report(o: &Outcome, queue_dropped: u64, messages: Option<u64>, cli: &Cli) {
    let span = o.span.map_or("no frame".to_string(), |(a, b)| {
        format!("t = {a:.3} .. {b:.3} s")
    });
    let end = match &o.end {
        Some(End::Final) => "the run ended",
        Some(End::Interrupted) => "interrupted",
        Some(End::PlantGone) => "the plant is gone without a final frame",
        Some(End::Failed(_)) => "the telemetry failed",
        None => "the reader stopped",
    };
    let mut files = Vec::new();
    if let Some(p) = &cli.rrd {
        files.push(p.display().to_string());
    }
    if let (Some(p), Some(m)) = (&cli.mcap, messages) {
        files.push(format!("{} ({m} messages)", p.display()));
    }
    let line = format!(
        "swarm-view: {} frames ({span}), {} events; missed {} frames and {} events, dropped {} behind the writer; {end}{}{}",
        o.frames,
        o.events,
        o.missed_frames,
        o.missed_events,
        queue_dropped,
        if files.is_empty() { "" } else { "; wrote " },
        files.join(", ")
    );
    tracing::info!("{line}");
    println!("{line}");
}
