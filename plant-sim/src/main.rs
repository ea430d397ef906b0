//! `plant-sim`: the plant process of a swarm, or the whole swarm in one process.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use link_iceoryx2::WaitMode;
use plant_sim::shell::{plant_main, PlantArgs, PlantRun};
use topology::process::{self, Sigpipe};
use topology::Swarm;

#[derive(Parser)]
#[command(version, about = "The plant simulator of a formation swarm")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Draw the figures of a run directory into RUN_DIR/figures (SVG and PNG).
    Plot {
        /// a run directory (trajectory.csv, summary.json)
        run_dir: PathBuf,
    },
    /// Write summary.json (marked "complete": false) and the figures of a run whose plant
    /// died before writing its summary, from what trajectory.csv kept.
    Summarize {
        /// the run directory (trajectory.csv, graph.toml, run.json)
        run_dir: PathBuf,
        /// no figures
        #[arg(long)]
        no_plots: bool,
    },
    /// Remove the shared memory that dead processes of this swarm left behind (and all of
    /// it, when none of the swarm's processes is alive).
    Clean {
        /// the graph file
        graph: PathBuf,
    },
    /// Run the plant of a swarm whose leader and agents run as their own processes.
    Run(RunArgs),
    /// Run the study of docs/beyond-the-paper.md (boundary layer, control period, link
    /// delay, position noise) in process and write its tables and figures.
    Study {
        /// the folder of the shipped graph files
        #[arg(long, default_value = "graphs")]
        graphs: PathBuf,
        /// the document to update (its generated part) and whose folder gets the figures
        #[arg(long, default_value = "docs/beyond-the-paper.md")]
        doc: PathBuf,
    },
    /// Write the iceoryx2 config of GRAPH's swarm to DIR/config/iceoryx2.toml, so that the
    /// iceoryx2 tools run from DIR (`iox2 service list`, `iox2 node list`) see the swarm.
    Iox2Config {
        /// the graph file
        graph: PathBuf,
        /// the folder to write config/iceoryx2.toml into
        #[arg(long, default_value = ".")]
        dir: PathBuf,
    },
    /// Run the whole swarm in this process (the reference every mode is checked against).
    InProcess {
        /// the graph file
        graph: PathBuf,
        /// the run directory to write
        #[arg(long, default_value = "runs/latest")]
        out: PathBuf,
    },
}

// The flags of `plant-sim run` (a struct of their own, so that the subcommand is a
// function that takes them); no doc comment, which clap would take for the subcommand's.
#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    plant: PlantArgs,
    /// busy-poll instead of blocking on events (latency runs only)
    #[arg(long)]
    spin: bool,
    /// step against the wall clock (also `mode = "realtime"` in the graph file)
    #[arg(long)]
    realtime: bool,
    /// lockstep at most this many times real time (e.g. 1 to follow a run by hand);
    /// the trajectory is the same, only slower
    #[arg(long, value_parser = positive_pace)]
    pace: Option<f64>,
}

fn main() -> ExitCode {
    process::main("plant-sim", Sigpipe::Quiet, || match Cli::parse().cmd {
        Cmd::Plot { run_dir } => plot(&run_dir),
        Cmd::Summarize { run_dir, no_plots } => summarize(&run_dir, no_plots),
        Cmd::Clean { graph } => clean(&graph),
        Cmd::Run(args) => run(&args),
        Cmd::Study { graphs, doc } => study(&graphs, &doc),
        Cmd::Iox2Config { graph, dir } => iox2_config(&graph, &dir),
        Cmd::InProcess { graph, out } => in_process(&graph, &out),
    })
}

/// `plot`: the figures of a run directory.
fn plot(run_dir: &Path) -> anyhow::Result<()> {
    let files = plant_sim::plot::plot_run(run_dir)?;
    println!(
        "  figures: {} files in {}",
        files.len(),
        run_dir.join("figures").display()
    );
    Ok(())
}

/// `summarize`: the summary (and figures) of a run whose plant died, from its trajectory.
fn summarize(run_dir: &Path, no_plots: bool) -> anyhow::Result<()> {
    let (s, read) = plant_sim::summarize::summarize(run_dir)?;
    print!("{}", plant_sim::describe(&s));
    println!(
        "  summarised from {} whole ticks of trajectory.csv (to t = {:.3} s){}; written to {}",
        read.ticks_read,
        s.ticks as f64 * s.dt,
        if read.rows_dropped > 0 {
            format!(", {} row(s) of a tick cut short dropped", read.rows_dropped)
        } else {
            String::new()
        },
        run_dir.join("summary.json").display()
    );
    if !no_plots {
        plot(run_dir)?;
    }
    Ok(())
}

/// `clean`: frees what dead processes of the swarm left in shared memory, and all of it
/// when none of the swarm is alive; names the live ones otherwise.
fn clean(graph: &Path) -> anyhow::Result<()> {
    let swarm = Swarm::load(graph)?;
    let config = link_iceoryx2::config(&swarm.name)?;
    let cleaned = link_iceoryx2::cleanup_dead_nodes(&config)?;
    if cleaned > 0 {
        println!(
            "removed the resources of {cleaned} dead process(es) of swarm {:?}",
            swarm.name
        );
    }
    if !link_iceoryx2::release_swarm(&config, &swarm.name)? {
        let alive = link_iceoryx2::alive_nodes(&config)?;
        let who: Vec<String> = alive
            .iter()
            .map(|(n, p)| format!("{n} (pid {p})"))
            .collect();
        println!("swarm {:?} is running: {}", swarm.name, who.join(", "));
    }
    Ok(())
}

/// `study`: the runs of docs/beyond-the-paper.md, in process, into its generated part,
/// its JSON and its figures.
fn study(graphs: &Path, doc: &Path) -> anyhow::Result<()> {
    let scratch = std::env::temp_dir().join(format!("study-{}", std::process::id()));
    let started = std::time::Instant::now();
    let results = plant_sim::study::run(graphs, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    let results = results?;
    let stem = doc.with_extension("");
    let figures = plant_sim::study::figures(&results, &stem)?;
    let old = std::fs::read_to_string(doc).unwrap_or_default();
    let text = plant_sim::study::splice(&old, &plant_sim::study::markdown(&results));
    std::fs::write(doc, text).with_context(|| format!("writing {}", doc.display()))?;
    let json = doc.with_extension("json");
    std::fs::write(&json, serde_json::to_string_pretty(&results)?)
        .with_context(|| format!("writing {}", json.display()))?;
    println!(
        "study: {} runs in {:.1} s; wrote {}, {} and {} figures in {}",
        results.boundary_layer.len()
            + results.control_period.len()
            + results.link_delay.len()
            + results.position_noise.len(),
        started.elapsed().as_secs_f64(),
        doc.display(),
        json.display(),
        figures.len(),
        stem.display()
    );
    Ok(())
}

/// `iox2-config`: the swarm's iceoryx2 config where the iox2 tools look for it.
fn iox2_config(graph: &Path, dir: &Path) -> anyhow::Result<()> {
    let swarm = Swarm::load(graph)?;
    let path = dir.join("config").join("iceoryx2.toml");
    std::fs::create_dir_all(dir.join("config"))
        .with_context(|| format!("creating {}", dir.join("config").display()))?;
    std::fs::write(&path, link_iceoryx2::config_toml(&swarm.name)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "wrote {}: run the iox2 tools from {} to see swarm {:?}",
        path.display(),
        dir.display(),
        swarm.name
    );
    Ok(())
}

/// `run`: the plant of a swarm of processes, from claiming the swarm's name to the summary.
fn run(args: &RunArgs) -> anyhow::Result<()> {
    plant_main(
        &PlantRun {
            args: &args.plant,
            realtime: args.realtime,
            wait: if args.spin {
                WaitMode::Spin
            } else {
                WaitMode::Blocking
            },
            pace: args.pace,
        },
        None,
    )
}

/// `in-process`: the whole swarm in this process, the reference of every other mode.
fn in_process(graph: &Path, out: &Path) -> anyhow::Result<()> {
    let swarm = Swarm::load(graph)?;
    for w in &swarm.warnings {
        eprintln!("warning: {w}");
    }
    let summary = plant_sim::run_in_process(&swarm, out)
        .with_context(|| format!("in-process run of {}", graph.display()))?;
    print!("{}", plant_sim::describe(&summary));
    println!("  run directory: {}", out.display());
    Ok(())
}

/// `--pace X`: a finite number from [`MIN_PACE`] to [`MAX_PACE`], so that every tick's due
/// time (`k dt / pace`) is a `Duration` the loop can wait for.
fn positive_pace(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && (MIN_PACE..=MAX_PACE).contains(&x) => Ok(x),
        _ => Err(format!(
            "{s:?} is no pace: give how many simulated seconds per wall second, from {MIN_PACE} to {MAX_PACE}, such as 1 or 10"
        )),
    }
}

/// The slowest `--pace`: a thousandth of real time.
const MIN_PACE: f64 = 1e-3;

/// The fastest `--pace`: a million times real time (lockstep unpaced is faster still).
const MAX_PACE: f64 = 1e6;
