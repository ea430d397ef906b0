//! Helpers for tests that run real swarms: unique swarm names, graph files in temporary
//! folders, and a process guard that always kills and reaps what a test started.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A binary of the workspace, from the same profile as the running executable: beside it
/// (the `bench` binary) or one folder up (test executables live in `target/<profile>/deps`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("executable path");
    let here = exe.parent().expect("executable folder");
    let path = [here, here.parent().unwrap_or(here)]
        .iter()
        .map(|d| d.join(name))
        .find(|p| p.exists())
        .unwrap_or_else(|| here.join(name));
    assert!(
        path.exists(),
        "{} is not built: run `cargo build --release --bins` first (scripts/test.sh does)",
        path.display()
    );
    path
}

/// A clap value parser for the test tools' seconds (`--seconds 12`): a finite number
/// within `range`, so that no later `Duration` conversion of it can panic. (The tools do
/// not link `swarm-shell`, whose `seconds` is the processes' own.)
pub fn seconds_flag(
    range: std::ops::RangeInclusive<f64>,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && range.contains(&x) => Ok(x),
        _ => Err(format!(
            "{s:?} is no number of seconds from {} to {}",
            range.start(),
            range.end()
        )),
    }
}

/// A swarm name no other test or run uses: `t<pid>-<n>-<tag>`.
pub fn unique_name(tag: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::SeqCst);
    format!("t{}-{n}-{tag}", std::process::id())
}

/// A fresh temporary folder for one test, removed on drop unless the test failed (then
/// its logs stay for a look, and the path is printed). Declare it before the [`Procs`]
/// guard so that the processes are stopped before their folder goes.
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `$TMPDIR/swarm-test-<name>`, empty.
    pub fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("swarm-test-{name}"));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("test failed: its files are in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Writes `text` with its (first, top-level) `name = ...` line replaced by `name`, and
/// its first `duration = ...` by `duration` if given. The `name` of `[[host]]` tables and
/// the `duration` of `[[formation]]` changes stay.
pub fn write_graph(dir: &Path, text: &str, name: &str, duration: Option<f64>) -> PathBuf {
    let mut out = String::new();
    let (mut named, mut timed) = (false, false);
    for line in text.lines() {
        if line.starts_with("name = ") && !named {
            named = true;
            out.push_str(&format!("name = \"{name}\"\n"));
        } else if let (Some(d), true, false) = (duration, line.starts_with("duration = "), timed) {
            timed = true;
            out.push_str(&format!("duration = {d}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, out).expect("write graph");
    path
}

/// A shipped graph file's text.
pub fn shipped(name: &str) -> String {
    std::fs::read_to_string(root().join("graphs").join(name)).expect("shipped graph")
}

/// Files of a swarm left in /dev/shm.
pub fn shm_files(swarm: &str) -> Vec<String> {
    let prefix = format!("iox2_{swarm}_");
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Processes a test started. On drop every one still running is killed (SIGKILL) and
/// reaped, and the swarm's shared memory released, even when the test failed.
pub struct Procs {
    children: Vec<(String, Child)>,
    graph: Option<PathBuf>,
}

impl Procs {
    /// A guard for processes that are no swarm (nothing to release but the processes).
    pub fn bare() -> Self {
        Self {
            children: Vec::new(),
            graph: None,
        }
    }

    /// A guard that will release `graph`'s swarm when dropped.
    pub fn new(graph: &Path) -> Self {
        Self {
            children: Vec::new(),
            graph: Some(graph.to_path_buf()),
        }
    }

    /// Starts `cmd` and keeps it under the guard; returns its pid.
    pub fn spawn(&mut self, label: &str, cmd: &mut Command) -> u32 {
        let child = cmd.spawn().unwrap_or_else(|e| panic!("spawn {label}: {e}"));
        let pid = child.id();
        self.children.push((label.to_string(), child));
        pid
    }

    /// Waits for the process `label` to exit, at most `limit`.
    pub fn wait(&mut self, label: &str, limit: Duration) -> ExitStatus {
        let deadline = Instant::now() + limit;
        let (_, child) = self
            .children
            .iter_mut()
            .find(|(l, _)| l == label)
            .unwrap_or_else(|| panic!("no process {label}"));
        loop {
            if let Some(s) = child.try_wait().expect("try_wait") {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "{label} did not exit within {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILLs every process still running (a crash: nothing is cleaned up) and reaps
    /// them: all signals first, then the reaping, so that no process outlives another
    /// long enough to notice it gone and exit cleanly.
    pub fn kill9_all(&mut self) {
        for (_, c) in self.children.iter_mut() {
            let _ = c.kill();
        }
        for (_, c) in self.children.iter_mut() {
            let _ = c.wait();
        }
        self.children.clear();
    }

    /// True while the process `label` has not exited.
    pub fn running(&mut self, label: &str) -> bool {
        self.children
            .iter_mut()
            .find(|(l, _)| l == label)
            .is_some_and(|(_, c)| c.try_wait().ok().flatten().is_none())
    }

    /// Asserts that the swarm `name` released its shared memory by itself: every process
    /// this guard started has ended (and every process a script started for its graph
    /// file), and /dev/shm holds no file of the swarm, before the guard's drop runs
    /// `plant-sim clean` (a check after the drop would test `clean`, not the swarm). A
    /// swarm whose members were killed and restarted must have removed the dead ones'
    /// services (each writer's `out/J/<pid>`) too.
    pub fn assert_swarm_released(&mut self, name: &str) {
        let running: Vec<&str> = self
            .children
            .iter_mut()
            .filter_map(|(l, c)| c.try_wait().ok().flatten().is_none().then_some(l.as_str()))
            .collect();
        assert!(
            running.is_empty(),
            "still running, so the swarm cannot have released its memory: {running:?}"
        );
        if let Some(g) = &self.graph {
            let left = pids_mentioning(&g.to_string_lossy());
            assert!(
                left.is_empty(),
                "processes of {} still running: {left:?}",
                g.display()
            );
        }
        let files = shm_files(name);
        assert!(
            files.is_empty(),
            "the swarm {name} left in /dev/shm (before any clean): {files:?}"
        );
    }

    /// Waits for every process, at most `limit` in all, and returns their statuses.
    pub fn wait_all(&mut self, limit: Duration) -> Vec<(String, ExitStatus)> {
        let labels: Vec<String> = self.children.iter().map(|(l, _)| l.clone()).collect();
        let deadline = Instant::now() + limit;
        labels
            .into_iter()
            .map(|l| {
                let left = deadline.saturating_duration_since(Instant::now());
                let s = self.wait(&l, left.max(Duration::from_millis(1)));
                (l, s)
            })
            .collect()
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, c) in self.children.iter_mut() {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
        if let Some(g) = &self.graph {
            // What a script started for this test (its supervisors and members name the
            // test's own graph file) would outlive the killed script: stop it too, twice,
            // since a supervisor may restart a member between the listing and its own end.
            for _ in 0..2 {
                for pid in pids_mentioning(&g.to_string_lossy()) {
                    kill9(pid);
                }
            }
            let _ = Command::new(bin("plant-sim"))
                .arg("clean")
                .arg(g)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
        }
    }
}

/// Starts the plant, the leader and every follower of `graph` as separate processes.
pub fn spawn_swarm(procs: &mut Procs, graph: &Path, out: &Path) {
    spawn_swarm_with(procs, graph, out, &[]);
}

/// [`spawn_swarm`] with extra arguments for every process (e.g. `--realtime`); a
/// `--pace X` and an `--observers N` go to the plant only (its clock, its telemetry).
pub fn spawn_swarm_with(procs: &mut Procs, graph: &Path, out: &Path, extra: &[&str]) {
    let swarm = topology::Swarm::load(graph).expect("valid graph");
    let mut members: Vec<&str> = Vec::new();
    let mut it = extra.iter();
    while let Some(a) = it.next() {
        if *a == "--pace" || *a == "--observers" {
            it.next();
        } else {
            members.push(a);
        }
    }
    std::fs::create_dir_all(out).unwrap();
    let log = |n: &str| out.join(format!("{n}.log"));
    let mut plant = Command::new(bin("plant-sim"));
    plant
        .arg("run")
        .arg(graph)
        .arg("--out")
        .arg(out)
        .arg("--no-progress")
        .args(extra)
        .arg("--log")
        .arg(log("plant-sim"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // the soft limit of open files a login shell gives (the suite raises its own): the
    // plant must lift it itself (`assert_realtime_plant`)
    // SAFETY: getrlimit/setrlimit only touch the child's own limits, between fork and exec.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut plant, || {
            let mut lim = libc::rlimit {
                rlim_cur: 0,
                rlim_max: 0,
            };
            if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 {
                lim.rlim_cur = lim.rlim_max.min(1024);
                libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
            }
            Ok(())
        });
    }
    procs.spawn("plant-sim", &mut plant);
    procs.spawn(
        "leader",
        Command::new(bin("leader"))
            .arg("--graph")
            .arg(graph)
            .args(&members)
            .arg("--log")
            .arg(log("leader"))
            .stderr(Stdio::piped()),
    );
    for f in &swarm.followers {
        procs.spawn(
            &format!("agent-{}", f.id),
            Command::new(bin("agent"))
                .arg("--graph")
                .arg(graph)
                .arg("--id")
                .arg(f.id.to_string())
                .args(&members)
                .arg("--log")
                .arg(log(&format!("agent-{}", f.id)))
                .stderr(Stdio::piped()),
        );
    }
}

/// Waits until `file` contains `needle` (a process announcing a state), at most `limit`.
pub fn await_log(file: &Path, needle: &str, limit: Duration) {
    let deadline = Instant::now() + limit;
    loop {
        if std::fs::read_to_string(file).is_ok_and(|t| t.contains(needle)) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{} never said {needle:?} within {limit:?}",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until `file` says `needle` at least `times` times, at most `limit`.
pub fn await_log_count(file: &Path, needle: &str, times: usize, limit: Duration) {
    let deadline = Instant::now() + limit;
    loop {
        let seen = std::fs::read_to_string(file).map_or(0, |t| t.matches(needle).count());
        if seen >= times {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{} said {needle:?} {seen} times, not {times}, within {limit:?}",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The parsed summary.json of a run directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json"))
        .unwrap_or_else(|e| panic!("{}/summary.json: {e}", dir.display()));
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// SIGKILL to `pid`: a crash, nothing cleaned up. Only for processes a test started.
pub fn kill9(pid: u32) {
    signal(pid, libc::SIGKILL);
}

/// Sends `sig` (SIGSTOP, SIGCONT, ...) to `pid`, a process the test started.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) has no memory effects on this process.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// The pid of the swarm member `label` (`leader`, `agent-3`) of the run in `out`: the one
/// process whose command line names its log there, however it was started.
pub fn member_pid(out: &Path, label: &str) -> u32 {
    let log = out.join(format!("{label}.log"));
    let pids = pids_mentioning(&log.to_string_lossy());
    assert_eq!(
        pids.len(),
        1,
        "processes writing {}: {pids:?}",
        log.display()
    );
    pids[0]
}

/// True when a process with this pid exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// Pids of processes whose command line mentions `needle` (e.g. a test's unique graph path).
pub fn pids_mentioning(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(d) = std::fs::read_dir("/proc") {
        for e in d.flatten() {
            if let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() {
                if let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) {
                    if String::from_utf8_lossy(&cmd).contains(needle) && pid != std::process::id() {
                        out.push(pid);
                    }
                }
            }
        }
    }
    out
}

/// What a running process asked of the kernel, read from `/proc/<pid>`: the real-time
/// plant's asks of docs/architecture.md "Real time" and "Placement".
#[derive(Debug, Clone, PartialEq)]
pub struct KernelAsks {
    /// `/proc/<pid>/timerslack_ns`
    pub timer_slack_ns: u64,
    /// the nice value (field 19 of `/proc/<pid>/stat`)
    pub nice: i64,
    /// `Cpus_allowed_list` of `/proc/<pid>/status`, as CPU numbers
    pub cpus: Vec<usize>,
    /// the soft and hard limits of open files (`/proc/<pid>/limits`)
    pub open_files: (String, String),
}

/// [`KernelAsks`] of process `pid`, or `None` once it is gone.
pub fn kernel_asks(pid: u32) -> Option<KernelAsks> {
    let read = |f: &str| std::fs::read_to_string(format!("/proc/{pid}/{f}")).ok();
    let timer_slack_ns = read("timerslack_ns")?.trim().parse().ok()?;
    let stat = read("stat")?;
    // the command name may hold spaces: the fields after it follow its closing parenthesis
    let after = &stat[stat.rfind(')')? + 2..];
    let nice = after.split_whitespace().nth(16)?.parse().ok()?;
    let status = read("status")?;
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))?
        .trim()
        .to_string();
    let mut cpus = Vec::new();
    for part in list.split(',') {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().ok()?..=b.parse::<usize>().ok()?),
            None => cpus.push(part.parse().ok()?),
        }
    }
    let limits = read("limits")?;
    let files = limits.lines().find(|l| l.starts_with("Max open files"))?;
    let mut f = files["Max open files".len()..].split_whitespace();
    let open_files = (f.next()?.to_string(), f.next()?.to_string());
    Some(KernelAsks {
        timer_slack_ns,
        nice,
        cpus,
        open_files,
    })
}

/// Waits (up to `limit`) until the one process writing `out/<label>.log` has asked the
/// kernel for a 1 us timer slack, the first of a real-time plant's asks, and returns what it
/// asked; panics if it never does.
pub fn realtime_plant_asks(out: &Path, label: &str, limit: Duration) -> KernelAsks {
    let log = out.join(format!("{label}.log"));
    let deadline = Instant::now() + limit;
    let mut seen = None;
    while Instant::now() < deadline {
        if let [pid] = pids_mentioning(&log.to_string_lossy())[..] {
            if let Some(a) = kernel_asks(pid) {
                if a.timer_slack_ns == 1000 {
                    return a;
                }
                seen = Some(a);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("{label} never asked for a 1 us timer slack within {limit:?}; last seen: {seen:?}");
}

/// Whether this process may raise a priority (CAP_SYS_NICE, bit 23 of its effective
/// capabilities), as its children may.
pub fn can_raise_priority() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        })
        .is_some_and(|caps| caps & (1 << 23) != 0)
}

/// Asserts that a real-time plant got what docs/architecture.md "Real time" says it asks
/// for: 1 us of timer slack, a nice value of -10 where it may raise its priority, the soft
/// limit of open files raised to the hard one (when `lowered_files`: the plant was started
/// with a lower soft limit, as [`spawn_swarm_with`] does; `scripts/swarm.sh` raises it for
/// its children itself), and the CPUs the run's `summary.json` records as its placement.
pub fn assert_realtime_plant(asks: &KernelAsks, summary: &serde_json::Value, lowered_files: bool) {
    assert_eq!(asks.timer_slack_ns, 1000, "{asks:?}");
    if can_raise_priority() {
        assert_eq!(asks.nice, -10, "the plant raises its priority: {asks:?}");
    }
    if lowered_files {
        assert_eq!(asks.open_files.0, asks.open_files.1, "{asks:?}");
    }
    let placed: Vec<usize> = summary["placement"]["plant"]
        .as_array()
        .unwrap_or_else(|| panic!("no placement in the summary: {}", summary["placement"]))
        .iter()
        .map(|c| c.as_u64().unwrap() as usize)
        .collect();
    if !placed.is_empty() {
        assert_eq!(asks.cpus, placed, "the plant runs where the summary says");
    }
}

/// The readers' Python (`target/venv`, installed by `scripts/setup.sh --readers`, which
/// scripts/test.sh runs): the field's own code that the tests check the swarm with.
pub fn python() -> PathBuf {
    let p = root().join("target/venv/bin/python");
    assert!(
        p.exists(),
        "{} is missing: run scripts/setup.sh --readers (scripts/test.sh does)",
        p.display()
    );
    p
}

/// `scripts/swarm.sh GRAPH --out OUT --no-plots` on the binaries the suite built.
pub fn swarm_sh(graph: &Path, out: &Path) -> Command {
    let mut c = Command::new(root().join("scripts/swarm.sh"));
    c.arg(graph)
        .arg("--out")
        .arg(out)
        .arg("--no-plots")
        .env("SWARM_NO_BUILD", "1");
    c
}

/// The events of agent `i`'s vehicle in a summary, by name.
pub fn vehicle_events(s: &serde_json::Value, i: usize) -> Vec<String> {
    s["vehicles"]["per_agent"][i]["events"]
        .as_array()
        .unwrap_or_else(|| panic!("agent {i} has no events: {}", s["vehicles"]))
        .iter()
        .map(|e| e["event"].as_str().unwrap_or("").to_string())
        .collect()
}

/// A flight's tracking errors (the summary `s` of `graph`'s run over real links) within
/// 2x of the same file's on the direct quadrotor plant, which holds each setpoint for
/// the period of the same setpoint rate; `what` names the flight in the messages.
pub fn within_2x_of_the_direct_plant(graph: &Path, s: &serde_json::Value, dir: &Path, what: &str) {
    let direct = dir.join("direct");
    let plant = Command::new(bin("plant-sim"))
        .arg("in-process")
        .arg(graph)
        .arg("--out")
        .arg(&direct)
        .output()
        .unwrap();
    assert!(
        plant.status.success(),
        "{}",
        String::from_utf8_lossy(&plant.stderr)
    );
    let d = summary(&direct);
    let n = d["vehicles"]["per_agent"].as_array().map_or(0, Vec::len);
    assert!(n > 0, "the direct plant flew no vehicles: {d}");
    for i in 0..n {
        let over = &s["vehicles"]["per_agent"][i];
        let here = &d["vehicles"]["per_agent"][i];
        for k in ["tracking_error_max", "tracking_error_rms"] {
            let (m, p) = (over[k].as_f64().unwrap(), here[k].as_f64().unwrap());
            eprintln!("agent {i} {k}: {what} {m:.4} m, direct plant {p:.4} m");
            assert!(
                m <= 2.0 * p,
                "agent {i}: {k} {m} {what}, {p} on the direct plant"
            );
        }
    }
}
