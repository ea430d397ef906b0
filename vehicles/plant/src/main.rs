//! `vehicle-plant`: the plant's stand-in toward the agents for a swarm of real vehicles.
//! It is the plant's own shell (`plant_sim::shell::plant_main`: the same services, the
//! same plant side of the protocol, the same asks of the kernel, the same run directory)
//! with the vehicles as its remote, always in real time: each agent's setpoints flown on
//! its vehicle through the vehicle's protocol (MAVLink, CRTP: `vehicle_plant::Fleet`).
//!
//! SIGINT/SIGTERM: every vehicle in the air holds and lands after `[faults]
//! command_timeout`, before the process exits. A vehicle whose landing or disarm ran out
//! of time is reported and still held and sent it; the process ends without it only on a
//! SIGINT/SIGTERM after that report (then the autopilot's own failsafe acts, as after a
//! crash of this process: a panic aborts it, and nothing is sent any more).

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use clap::Parser;
use link_iceoryx2::{Pause, SwarmNode, WaitMode};
use plant_sim::fleet::{Remote, RemoteHandle};
use plant_sim::shell::{plant_main, PlantArgs, PlantRun, StandIn};
use plant_sim::Summary;
use topology::process::{self, Sigpipe};
use topology::Swarm;
use vehicle_plant::{Fleet, FleetError, FleetOptions};

#[derive(Parser)]
#[command(
    version,
    about = "The plant's stand-in for a swarm of real vehicles (PX4 and ArduPilot over MAVLink 2, Crazyflies over CRTP)"
)]
struct Cli {
    #[command(flatten)]
    plant: PlantArgs,
}

fn main() -> ExitCode {
    process::main("vehicle-plant", Sigpipe::Quiet, || run(&Cli::parse()))
}

/// How many SIGINT/SIGTERM came: the first makes the vehicles hold, then land; one after
/// a vehicle's landing or disarm ran out of time gives it up.
static STOP: AtomicUsize = AtomicUsize::new(0);
/// The handlers that were in place before ours (iceoryx2's), called after ours.
static PREVIOUS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

/// How many of them were SIGINT: a second Ctrl-C stops a Crazyflie's motors.
static INTERRUPTS: AtomicUsize = AtomicUsize::new(0);

extern "C" fn on_stop(sig: libc::c_int) {
    STOP.fetch_add(1, Ordering::SeqCst);
    if sig == libc::SIGINT {
        INTERRUPTS.fetch_add(1, Ordering::SeqCst);
    }
    let prev = PREVIOUS[usize::from(sig != libc::SIGINT)].load(Ordering::SeqCst);
    if prev != 0 && prev != libc::SIG_DFL && prev != libc::SIG_IGN {
        // SAFETY: `prev` is the one-argument handler sigaction reported in place (those
        // with SA_SIGINFO are not kept), and calling it is what the signal would have done
        let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(prev) };
        f(sig);
    }
}

/// Puts [`on_stop`] in front of the SIGINT and SIGTERM handlers in place (iceoryx2's,
/// which the plant's link reads): both see the signal.
fn install_stop_handler() -> anyhow::Result<()> {
    for (k, sig) in [libc::SIGINT, libc::SIGTERM].into_iter().enumerate() {
        // SAFETY: a zeroed sigaction is a valid empty one; sigaction only reads `act` and
        // writes `old`, and `on_stop` only touches atomics and calls the old handler.
        unsafe {
            let mut act: libc::sigaction = std::mem::zeroed();
            act.sa_sigaction = on_stop as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut act.sa_mask);
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, &act, &mut old) != 0 {
                anyhow::bail!("cannot install the SIGINT/SIGTERM handler");
            }
            if old.sa_flags & libc::SA_SIGINFO == 0 {
                PREVIOUS[k].store(old.sa_sigaction, Ordering::SeqCst);
            }
        }
    }
    Ok(())
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let mut vehicles = Vehicles {
        fleet: None,
        started: SystemTime::now(),
    };
    plant_main(
        &PlantRun {
            args: &cli.plant,
            // vehicles fly in real time only (topology refuses a vehicle file in lockstep)
            realtime: true,
            wait: WaitMode::Blocking,
            pace: None,
        },
        Some(&mut vehicles),
    )
}

/// The vehicles as the plant's stand-in adds them to the plant's shell.
struct Vehicles {
    /// every vehicle, once connected
    fleet: Option<Arc<Mutex<Fleet>>>,
    /// when this process started: a summary older than that is another run's
    started: SystemTime,
}

impl StandIn for Vehicles {
    fn accepts(&mut self, swarm: &Swarm) -> anyhow::Result<()> {
        if !swarm.flies_vehicles() {
            return Err(FleetError::NoVehicles(swarm.path.display().to_string()).into());
        }
        Ok(())
    }

    /// Our SIGINT/SIGTERM handler goes in front of iceoryx2's once that is in place.
    fn claimed(&mut self, node: &SwarmNode) -> anyhow::Result<()> {
        // the node's first wait installs iceoryx2's handler, which ours then calls
        if link_iceoryx2::pause(node, Duration::from_millis(1)) == Pause::Stop {
            return Err(FleetError::Interrupted.into());
        }
        install_stop_handler()
    }

    fn connect(&mut self, swarm: &Swarm, args: &PlantArgs) -> anyhow::Result<RemoteHandle> {
        let fleet = Arc::new(Mutex::new(Fleet::open(
            swarm,
            FleetOptions {
                connect_timeout: args.startup_timeout.as_secs_f64(),
                stop: Some(&STOP),
                interrupts: Some(&INTERRUPTS),
                print: true,
            },
        )?));
        self.fleet = Some(fleet.clone());
        Ok(RemoteHandle(fleet))
    }

    /// Whatever ended the run, every vehicle comes down before the process ends.
    fn finish(&mut self, out: &Path, run_ok: bool) {
        let Some(fleet) = &self.fleet else {
            return;
        };
        let interrupted = STOP.load(Ordering::SeqCst) > 0;
        let events = {
            let mut f = fleet.lock().unwrap_or_else(|p| p.into_inner());
            f.finish(interrupted);
            f.events()
        };
        if !run_ok {
            record_events(out, self.started, events);
        }
    }
}

/// A run that stopped wrote its summary before the vehicles came down: the holds and
/// landings since go into its `vehicles.per_agent[].events` (a summary older than this
/// process is left alone).
fn record_events(
    out: &Path,
    started: SystemTime,
    events: Vec<Vec<plant_sim::summary::VehicleEvent>>,
) {
    let path = out.join("summary.json");
    let fresh = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| t >= started);
    if !fresh {
        return;
    }
    let Ok(mut s) = Summary::load(out) else {
        return;
    };
    let Some(v) = &mut s.vehicles else {
        return;
    };
    for (a, e) in v.per_agent.iter_mut().zip(events) {
        a.events = e;
    }
    match serde_json::to_string_pretty(&s) {
        Ok(json) => {
            if let Err(e) = std::fs::write(&path, json + "\n") {
                tracing::warn!("{}: {e}", path.display());
            }
        }
        Err(e) => tracing::warn!("{}: {e}", path.display()),
    }
}
