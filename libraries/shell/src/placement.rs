//! Which CPU each process of a swarm runs on. A lockstep tick is a chain of wake-ups, and
//! on this kind of virtual machine a wake-up across cores costs a virtual CPU's halt and
//! wake (about 40 us) against a few microseconds on the same core: a small swarm flies
//! several times faster on one core than spread over two, while a large one needs every
//! core for its work (BENCHMARKS.md measures both).
//!
//! Every process computes the same placement from the same inputs (the spec, the graph
//! file, the CPUs it may use), so nobody has to be told where the others are, and the
//! plant reports it in `summary.json`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Up to this many followers a swarm fits on one core with room to spare, and runs
/// fastest there (measured: the paper's N = 4 ran 3.8x faster on one core than unpinned,
/// N = 16 1.3x; from N = 32 on the second core pays).
pub const ONE_CORE_UP_TO: usize = 24;

/// CPU numbers a `--cpus` list may name: those a `cpu_set_t` holds (`CPU_SETSIZE`), so
/// that a range such as `0-99999999999` is a usage error, not a list that fills memory.
pub const MAX_CPUS: usize = libc::CPU_SETSIZE as usize;

/// What `--cpus` asks for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CpuSpec {
    /// one core for a small swarm, all allowed cores (the scheduler's choice) for a large one
    Auto,
    /// no pinning at all
    None,
    /// these CPUs, as `auto` would use the allowed ones
    List(Vec<usize>),
}

impl fmt::Display for CpuSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CpuSpec::Auto => f.write_str("auto"),
            CpuSpec::None => f.write_str("none"),
            CpuSpec::List(l) => {
                let s: Vec<String> = l.iter().map(usize::to_string).collect();
                f.write_str(&s.join(","))
            }
        }
    }
}

impl FromStr for CpuSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => return Ok(CpuSpec::Auto),
            "none" => return Ok(CpuSpec::None),
            _ => {}
        }
        let mut out = Vec::new();
        for part in s.split(',') {
            let bad = || {
                format!("--cpus {s:?}: write auto, none, or CPU numbers below {MAX_CPUS} such as 0 or 0,1 or 0-3")
            };
            match part.split_once('-') {
                Some((a, b)) => {
                    let (a, b): (usize, usize) = (
                        a.trim().parse().map_err(|_| bad())?,
                        b.trim().parse().map_err(|_| bad())?,
                    );
                    if a > b || b >= MAX_CPUS {
                        return Err(bad());
                    }
                    out.extend(a..=b);
                }
                None => {
                    let c: usize = part.trim().parse().map_err(|_| bad())?;
                    if c >= MAX_CPUS {
                        return Err(bad());
                    }
                    out.push(c);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        Ok(CpuSpec::List(out))
    }
}

/// Where a swarm's processes run: `None` for a process left to the scheduler.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Placement {
    /// what was asked
    pub spec: String,
    /// the CPUs the swarm may use
    pub cpus: Vec<usize>,
    /// the plant's CPUs (empty: any)
    pub plant: Vec<usize>,
    /// each member's CPUs, index = agent id (empty: any)
    pub members: Vec<Vec<usize>>,
}

/// The placement of a swarm named `name` of `n` followers under `spec`, on the CPUs
/// `allowed` (the affinity the process was started with). A small swarm goes on one of
/// them, chosen by the swarm's name, so that two small swarms (tests run side by side)
/// are likely to get different cores.
pub fn place(spec: &CpuSpec, name: &str, n: usize, allowed: &[usize]) -> Placement {
    let cpus: Vec<usize> = match spec {
        CpuSpec::List(l) => l.clone(),
        _ => allowed.to_vec(),
    };
    let any = Placement {
        spec: spec.to_string(),
        cpus: cpus.clone(),
        plant: Vec::new(),
        members: vec![Vec::new(); n + 1],
    };
    if *spec == CpuSpec::None || cpus.is_empty() {
        return any;
    }
    if n <= ONE_CORE_UP_TO {
        let h = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        let cpu = cpus[(h % cpus.len() as u64) as usize];
        return Placement {
            plant: vec![cpu],
            members: vec![vec![cpu]; n + 1],
            ..any
        };
    }
    // a large swarm: every allowed core, the scheduler balancing (a partition of the graph
    // over the cores measured no faster: the random graphs cut half their edges anyway)
    Placement {
        plant: cpus.clone(),
        members: vec![cpus.clone(); n + 1],
        ..any
    }
}

/// Where an observer of the swarm (`swarm-view`) runs: on the allowed CPUs the swarm does
/// not use, so that writing recordings takes no time from the ticks; empty (anywhere, at
/// a lower priority) when the swarm uses them all.
pub fn observer_cpus(p: &Placement, allowed: &[usize]) -> Vec<usize> {
    let used = |c: &usize| p.plant.contains(c) || p.members.iter().any(|m| m.contains(c));
    if p.plant.is_empty() {
        return Vec::new();
    }
    allowed.iter().copied().filter(|c| !used(c)).collect()
}

/// The CPUs this process may run on.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: sched_getaffinity writes the set we pass; CPU_ISSET reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Pins this process to `cpus` (nothing when empty). A CPU that does not exist or is not
/// allowed is an error that names it.
pub fn pin(cpus: &[usize]) -> Result<(), String> {
    if cpus.is_empty() {
        return Ok(());
    }
    // SAFETY: sched_setaffinity on this process with a zeroed, then filled cpu_set_t.
    let r = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            if c >= libc::CPU_SETSIZE as usize {
                return Err(format!("CPU {c} does not exist"));
            }
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if r != 0 {
        return Err(format!(
            "cannot run on CPUs {cpus:?}: {} (see `nproc`, or give --cpus none)",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_observer_keeps_off_the_swarms_cores() {
        let small = place(&CpuSpec::Auto, "s", 4, &[0, 1]);
        let free = observer_cpus(&small, &[0, 1]);
        assert_eq!(free.len(), 1);
        assert!(!small.plant.contains(&free[0]));
        // a large swarm uses every core: the observer is left to the scheduler
        assert!(observer_cpus(&place(&CpuSpec::Auto, "s", 64, &[0, 1]), &[0, 1]).is_empty());
        assert!(observer_cpus(&place(&CpuSpec::None, "s", 4, &[0, 1]), &[0, 1]).is_empty());
    }

    #[test]
    fn a_cpu_list_names_cpus_a_set_holds() {
        assert_eq!(
            "1023".parse::<CpuSpec>(),
            Ok(CpuSpec::List(vec![MAX_CPUS - 1]))
        );
        for bad in ["1024", "0-18446744073709551615", "0-99999999999", "3-1"] {
            assert!(bad.parse::<CpuSpec>().is_err(), "{bad}");
        }
    }

    #[test]
    fn specs_parse_and_print() {
        assert_eq!("auto".parse::<CpuSpec>(), Ok(CpuSpec::Auto));
        assert_eq!("none".parse::<CpuSpec>(), Ok(CpuSpec::None));
        assert_eq!("3,0-1".parse::<CpuSpec>(), Ok(CpuSpec::List(vec![0, 1, 3])));
        assert_eq!(CpuSpec::List(vec![0, 1, 3]).to_string(), "0,1,3");
        assert!("two"
            .parse::<CpuSpec>()
            .unwrap_err()
            .contains("write auto, none"));
        assert!("3-1".parse::<CpuSpec>().is_err());
    }

    #[test]
    fn a_small_swarm_goes_on_one_core_a_large_one_on_all() {
        let p = place(&CpuSpec::Auto, "paper-adaptive", 4, &[0, 1]);
        assert_eq!(p.plant.len(), 1);
        assert!(p.members.iter().all(|m| *m == p.plant));
        assert_eq!(
            p,
            place(&CpuSpec::Auto, "paper-adaptive", 4, &[0, 1]),
            "every process agrees"
        );
        let p = place(&CpuSpec::Auto, "big", 64, &[0, 1]);
        assert_eq!(p.plant, vec![0, 1]);
        assert_eq!(p.members.len(), 65);
        let p = place(&CpuSpec::None, "x", 4, &[0, 1]);
        assert!(p.plant.is_empty() && p.members.iter().all(Vec::is_empty));
        let p = place(&CpuSpec::List(vec![1]), "x", 4, &[0, 1]);
        assert_eq!(p.plant, vec![1]);
    }
}
