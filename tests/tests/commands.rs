//! Every documented command runs, and what the docs print of a command is what it prints
//! now. The scripts that write the docs' tables and figures (`reproduce-paper.sh`,
//! `paper-flights.sh`, `plant-sim study`) write into a test folder (`--out`, a copy of the
//! page), and what they wrote must equal what is committed, to the byte for the generated
//! files and to the printed digit for the numbers the pages state. The other commands run
//! once with short options, so that none of them can rot unnoticed: `topology dot` and
//! `topology random`, `scripts/sitl.sh` until Ctrl-C, `scripts/bench-telemetry.sh`.

use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use swarm_tests::*;

/// A script of `scripts/`, told that the binaries are built (the suite built them).
fn script(name: &str) -> Command {
    let mut c = Command::new(root().join("scripts").join(name));
    c.env("SWARM_NO_BUILD", "1").current_dir(root());
    c
}

/// `out`'s status must be success; prints both streams when it is not.
fn succeeded(what: &str, out: &Output) {
    assert!(
        out.status.success(),
        "{what}: {}\n--- stdout\n{}\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&read(path)).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A summary without what the wall clock decides (the run's speed).
fn without_wall(mut s: Value) -> Value {
    if let Some(o) = s.as_object_mut() {
        o.remove("wall_seconds");
        o.remove("ticks_per_second");
    }
    s
}

/// Every file under `dir`, by its path below it.
fn files_under(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let bytes = std::fs::read(&p).unwrap();
                out.insert(p.strip_prefix(dir).unwrap().to_path_buf(), bytes);
            }
        }
    }
    out
}

/// What a command wrote into `made` must be what is committed in `kept` (`committed`, a
/// path from the root, names it in the message; `by`, the command to run again): the same
/// files, each the same bytes, but for a `summary.json`, which must be the same apart from
/// the run's speed.
fn same_files(made: &Path, committed: &str, by: &str) {
    let (made, kept) = (files_under(made), files_under(&root().join(committed)));
    assert_eq!(
        made.keys().collect::<Vec<_>>(),
        kept.keys().collect::<Vec<_>>(),
        "{committed}: other files than {by} writes"
    );
    for (file, bytes) in &made {
        let same = if file.ends_with("summary.json") {
            let v = |b: &[u8]| without_wall(serde_json::from_slice(b).unwrap());
            v(bytes) == v(&kept[file])
        } else {
            *bytes == kept[file]
        };
        assert!(
            same,
            "{committed}/{} is not what {by} gives: run it",
            file.display()
        );
    }
}

/// The cells of the table row of `page` whose first cell starts with `first`.
fn row<'a>(page: &'a str, first: &str) -> Vec<&'a str> {
    let line = page
        .lines()
        .find(|l| {
            l.strip_prefix("| ")
                .is_some_and(|r| r.starts_with(&format!("{first} ")))
        })
        .unwrap_or_else(|| panic!("no table row for {first}"));
    line.trim_matches('|').split(" | ").map(str::trim).collect()
}

/// `p` must be in `page`, with what the page says instead when it is not.
fn states(page: &str, p: &str, near: &str) {
    let at = page.find(near).map(|i| &page[i..(i + 300).min(page.len())]);
    assert!(
        page.contains(p),
        "docs/paper-reproduction.md should say {p:?}; it says: {at:?}"
    );
}

const CASES: [&str; 4] = [
    "paper-static",
    "paper-static-flight",
    "paper-adaptive",
    "paper-adaptive-flight",
];

#[test]
fn reproduce_paper_sh_gives_the_figures_summaries_and_numbers_of_its_page() {
    let dir = TempDir::new(&unique_name("reproduce"));
    let out = script("reproduce-paper.sh")
        .arg("--out")
        .arg(&*dir)
        .output()
        .unwrap();
    succeeded("reproduce-paper.sh --out", &out);
    let page = read(&root().join("docs/paper-reproduction.md"));
    let mut s = BTreeMap::new();
    for case in CASES {
        let made = dir.join("figures").join(case);
        let ran = json(&made.join("summary.json"));
        same_files(
            &made,
            &format!("docs/figures/{case}"),
            "scripts/reproduce-paper.sh",
        );
        s.insert(case, ran);
    }

    // "The four cases in numbers", cell by cell, to the digits it prints
    let f = |v: &Value| v.as_f64().unwrap();
    for case in CASES {
        let r = &s[case];
        let cells = row(&page, case);
        let followers = r["followers"].as_array().unwrap();
        let largest = followers
            .iter()
            .map(|x| f(&x["max_abs_input"]))
            .fold(0.0, f64::max);
        let clipped = followers.iter().any(|x| x["saturated"] == true);
        let alphas: Vec<String> = followers
            .iter()
            .filter_map(|x| x["final_alpha"].as_f64())
            .map(|a| format!("{a:.4}"))
            .collect();
        let want = [
            format!("{}", f(&r["epsilon"])),
            format!("{:.3} s", f(&r["gamma_converged_at"])),
            format!("{:.1} s", f(&r["settled_0_1_at"])),
            format!("{:.1} s", f(&r["settled_0_01_at"])),
            format!("{:.1e}", f(&r["final_max_error"])),
        ];
        assert_eq!(
            cells[1..6],
            want,
            "{case}: the row of \"The four cases in numbers\""
        );
        assert!(
            cells[6].starts_with(&format!("{largest:.2} (")),
            "{case}: largest commanded |u| is {largest:.2}, the page says {}",
            cells[6]
        );
        assert_eq!(
            cells[6].contains("no clipping"),
            !clipped,
            "{case}: {}",
            cells[6]
        );
        let alpha = if alphas.is_empty() {
            "-".to_string()
        } else {
            alphas.join(", ")
        };
        assert_eq!(cells[7], alpha, "{case}: final alpha_i");
    }

    // "What the paper states, and what comes out"
    let (st, ad) = (&s["paper-static"], &s["paper-adaptive"]);
    states(
        &page,
        &format!(
            "max error below 0.1 from {:.1} s (static), {:.1} s (adaptive); below 0.01 from {:.1} s and {:.1} s",
            f(&st["settled_0_1_at"]),
            f(&ad["settled_0_1_at"]),
            f(&st["settled_0_01_at"]),
            f(&ad["settled_0_01_at"])
        ),
        "max error below",
    );
    let alphas: Vec<String> = ad["followers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{:.4}", f(&x["final_alpha"])))
        .collect();
    states(
        &page,
        &format!("flat after about 20 s: {}", alphas.join(", ")),
        "flat after",
    );
    states(
        &page,
        &format!(
            "lambda_min(L1) = {:.6}, mu2 = {:.6}",
            f(&st["lambda_min_L1"]),
            f(&st["mu2"])
        ),
        "lambda_min(L1) =",
    );
    for (case, label) in [("paper-static", "P(0.001)"), ("paper-adaptive", "P(0.01)")] {
        let p = &s[case]["P"];
        let d = s[case]["dim"].as_u64().unwrap() as usize;
        let cell = row(&page, label)[2];
        let want = format!("{:.4}, {:.4}, {:.4}", f(&p[0][0]), f(&p[0][d]), f(&p[d][d]));
        assert!(
            cell.starts_with(&want),
            "{label}: the run gives {want}, the page {cell}"
        );
    }
}

#[test]
fn paper_flights_sh_gives_the_flight_table_and_figures_of_its_page() {
    let dir = TempDir::new(&unique_name("flights"));
    let out = script("paper-flights.sh")
        .arg("--out")
        .arg(&*dir)
        .output()
        .unwrap();
    succeeded("paper-flights.sh --out", &out);
    let made = dir.join("figures");
    let kept = root().join("docs/figures/paper-flights");
    let table = read(&made.join("table.md"));
    assert_eq!(
        table,
        read(&kept.join("table.md")),
        "docs/figures/paper-flights/table.md is not what scripts/paper-flights.sh gives: run it"
    );
    // the script prints the table it writes
    assert_eq!(String::from_utf8_lossy(&out.stdout), table);
    same_files(
        &made,
        "docs/figures/paper-flights",
        "scripts/paper-flights.sh",
    );
    // the page shows both tables as the script writes them, and its summary of them
    let page = read(&root().join("docs/paper-reproduction.md"));
    for block in table.split("\n\n") {
        assert!(
            page.contains(block.trim_end()),
            "docs/paper-reproduction.md lacks this table of paper-flights.sh:\n{block}"
        );
    }
    for (case, label) in [
        ("static", "static (Fig. 7, 8)"),
        ("adaptive", "adaptive (Fig. 13, 14)"),
    ] {
        let built = row(&table, &format!("{case} | reference | as-built"));
        let cells = row(&page, label);
        assert_eq!(
            cells[2..4],
            [format!("{} cm", built[3]), format!("{} cm", built[4])],
            "{label}: the page's summary of the table"
        );
    }
}

#[test]
fn the_study_gives_beyond_the_paper_as_committed() {
    let dir = TempDir::new(&unique_name("study"));
    let doc = dir.join("beyond-the-paper.md");
    std::fs::copy(root().join("docs/beyond-the-paper.md"), &doc).unwrap();
    let out = Command::new(bin("plant-sim"))
        .arg("study")
        .arg("--graphs")
        .arg(root().join("graphs"))
        .arg("--doc")
        .arg(&doc)
        .output()
        .unwrap();
    succeeded("plant-sim study", &out);
    assert!(
        read(&doc) == read(&root().join("docs/beyond-the-paper.md")),
        "docs/beyond-the-paper.md is not what scripts/study.sh writes: run it"
    );
    assert_eq!(
        json(&dir.join("beyond-the-paper.json")),
        json(&root().join("docs/beyond-the-paper.json")),
        "docs/beyond-the-paper.json"
    );
    same_files(
        &dir.join("beyond-the-paper"),
        "docs/beyond-the-paper",
        "scripts/study.sh",
    );
}

#[test]
fn topology_dot_draws_every_edge_and_random_writes_a_swarm_that_checks() {
    // a directed graph (the adaptive case) and an undirected one (the static case)
    for case in ["paper-adaptive.toml", "paper-static.toml"] {
        let graph = root().join("graphs").join(case);
        let out = Command::new(bin("topology"))
            .arg("dot")
            .arg(&graph)
            .output()
            .unwrap();
        succeeded("topology dot", &out);
        let dot = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(dot.starts_with("digraph "), "{dot}");
        assert!(dot.ends_with("}\n"), "{dot}");
        let swarm = topology::Swarm::load(&graph).unwrap();
        let edges = swarm.graph.edges();
        let mut drawn = 0;
        for e in edges {
            let both = edges.contains(&topology::Edge {
                from: e.to,
                to: e.from,
            });
            let line = match both {
                true if e.from < e.to => format!("  {} -> {} [dir=none];", e.from, e.to),
                true => continue,
                false => format!("  {} -> {};", e.from, e.to),
            };
            assert!(
                dot.lines().any(|l| l == line),
                "{case}: no {line:?} in\n{dot}"
            );
            drawn += 1;
        }
        assert_eq!(
            dot.matches(" -> ").count(),
            drawn,
            "{case}: only its edges\n{dot}"
        );
    }

    let dir = TempDir::new(&unique_name("random"));
    let random = || {
        let out = Command::new(bin("topology"))
            .args(["random", "--n", "12", "--seed", "7"])
            .output()
            .unwrap();
        succeeded("topology random", &out);
        String::from_utf8(out.stdout).unwrap()
    };
    let text = random();
    assert_eq!(text, random(), "one seed, one file");
    let file = dir.join("random.toml");
    std::fs::write(&file, &text).unwrap();
    let out = Command::new(bin("topology"))
        .arg("check")
        .arg(&file)
        .output()
        .unwrap();
    succeeded("topology check of what topology random printed", &out);
    assert_eq!(topology::Swarm::load(&file).unwrap().n(), 12);
}

#[test]
fn sitl_sh_serves_a_vehicle_until_ctrl_c() {
    // one PX4 vehicle of the two-follower flight, on ports no other test uses
    let base = 17500 + (std::process::id() % 400) as u16 * 2;
    let gcs = UdpSocket::bind(("127.0.0.1", base)).unwrap();
    gcs.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let name = unique_name("sitl");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-static-flight-cf.toml"), &name, None);
    let mut procs = Procs::bare();
    let pid = procs.spawn(
        "sitl.sh",
        script("sitl.sh")
            .arg(&graph)
            .args(["--base-port", &base.to_string(), "--only", "0"])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    // a MAVLink 2 HEARTBEAT (message id 0) of system 1 from the vehicle's own port
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut buf = [0u8; 512];
    let heartbeat = loop {
        assert!(
            Instant::now() < deadline,
            "no heartbeat from sitl.sh within 30 s"
        );
        let Ok((n, from)) = gcs.recv_from(&mut buf) else {
            continue;
        };
        let m = &buf[..n];
        if n >= 12 && m[0] == 0xFD && m[7..10] == [0, 0, 0] {
            break (m[5], from.port());
        }
    };
    assert_eq!(heartbeat, (1, base + 40), "system 1 sends from port P + 40");
    // the script execs vehicle-sim, so Ctrl-C reaches the simulator itself and ends it
    signal(pid, libc::SIGINT);
    let status = procs.wait("sitl.sh", Duration::from_secs(20));
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        status.signal(),
        Some(libc::SIGINT),
        "sitl.sh after Ctrl-C: {status}"
    );
    let left = pids_mentioning(&graph.to_string_lossy());
    assert!(left.is_empty(), "running after Ctrl-C: {left:?}");
}

#[test]
fn bench_telemetry_sh_prints_both_rates_and_their_ratio() {
    let out = script("bench-telemetry.sh").arg("1").output().unwrap();
    succeeded("bench-telemetry.sh 1", &out);
    let said = String::from_utf8_lossy(&out.stdout);
    for kind in ["none", "recorder"] {
        assert!(said.contains(&format!("{kind:<9} round 1:")), "{said}");
    }
    let last = said.lines().last().unwrap_or_default();
    let ratio: f64 = last
        .rsplit("recorder/none = ")
        .next()
        .and_then(|r| r.trim().parse().ok())
        .unwrap_or_else(|| panic!("no ratio in {last:?}"));
    assert!(ratio > 0.0 && ratio.is_finite(), "{last}");
    assert!(
        said.contains("missed 0 frames"),
        "the recorder kept every frame: {said}"
    );
}

#[test]
fn ab_lockstep_sh_runs_this_tree_against_itself() {
    // `.` is the A/A run: this tree's build on both sides, nothing else built
    let name = unique_name("ab");
    let dir = TempDir::new(&name);
    let g = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(5.0));
    let out = script("ab-lockstep.sh")
        .args([".", "--runs", "2", "--graph"])
        .arg(&g)
        .output()
        .unwrap();
    succeeded("ab-lockstep.sh . --runs 2", &out);
    let said = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = said.lines().collect();
    assert_eq!(lines.len(), 3, "{said}");
    for (i, l) in lines[..2].iter().enumerate() {
        assert!(
            l.starts_with(&format!("run {}: this-tree ", i + 1)) && l.ends_with(" ticks/s"),
            "{l}"
        );
    }
    let ratio: f64 = lines[2]
        .rsplit("ratio this/this-tree = ")
        .next()
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no ratio in {:?}", lines[2]));
    assert!(ratio > 0.0 && ratio.is_finite(), "{}", lines[2]);
    // no worktree of another build was made
    assert!(!root().join("target/ab/this-tree").exists());
}

#[test]
fn the_iox2_tools_of_introspection_md_see_a_running_swarm() {
    // iceoryx2's own tools, of the swarm's iceoryx2 release: built here, once, by the
    // command docs/introspection.md gives (two minutes of compile on 2 cores, which this
    // test spends while the other tests fly their swarms in real time)
    let setup = script("setup.sh").arg("--iox2").output().unwrap();
    succeeded("scripts/setup.sh --iox2", &setup);
    let tools = root().join("target/tools/bin");
    let iox2 = tools.join("iox2");
    assert!(
        iox2.exists(),
        "{} is missing after setup.sh --iox2",
        iox2.display()
    );
    let name = unique_name("iox2");
    let dir = TempDir::new(&name);
    let graph = write_graph(&dir, &shipped("paper-adaptive.toml"), &name, Some(600.0));
    let out = dir.join("run");
    let mut procs = Procs::new(&graph);
    spawn_swarm_with(&mut procs, &graph, &out, &["--pace", "1"]);
    await_log(
        &out.join("plant-sim.log"),
        "every agent joined",
        Duration::from_secs(60),
    );
    // docs/introspection.md's commands, as it gives them
    let view = dir.join("iox2-view");
    let made = Command::new(bin("plant-sim"))
        .arg("iox2-config")
        .arg(&graph)
        .arg("--dir")
        .arg(&view)
        .output()
        .unwrap();
    succeeded("plant-sim iox2-config", &made);
    let path = format!(
        "{}:{}",
        tools.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let iox2_says = |args: &[&str]| -> String {
        let out = Command::new(&iox2)
            .args(args)
            .current_dir(&view)
            .env("PATH", &path)
            .output()
            .unwrap();
        succeeded(&format!("iox2 {}", args.join(" ")), &out);
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let nodes = iox2_says(&["node", "list"]);
    for member in [
        "plant-sim",
        "leader",
        "agent-1",
        "agent-2",
        "agent-3",
        "agent-4",
    ] {
        assert!(
            nodes.contains(&format!("\"{member}\"")),
            "no node {member}:\n{nodes}"
        );
    }
    let services = iox2_says(&["service", "list"]);
    let prefix = format!("formation/{name}/");
    for s in ["state/1", "cmd/1", "leader-epoch", "telemetry"] {
        assert!(
            services.contains(&format!("PublishSubscribe(\"{prefix}{s}\")")),
            "no service {prefix}{s}:\n{services}"
        );
    }
    // the neighbour channels out/I/<pid> are blackboards, which iox2 0.10 lists without
    // a name (docs/introspection.md says so): one for each of the five writers
    assert_eq!(
        services.matches("Undefined(\"Undefined\")").count(),
        5,
        "{services}"
    );
    let details = iox2_says(&["service", "details", &format!("{prefix}cmd/1")]);
    assert!(
        details.contains("formation::CommandMsg/v2"),
        "the command's payload type:\n{details}"
    );
}
