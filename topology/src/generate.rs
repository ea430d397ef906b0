//! Random swarms that satisfy the paper's assumptions, as graph-file text: for property
//! tests, scaling tests and benchmarks, which should exercise what a user could write.

use std::fmt::Write as _;

use rand::Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::Protocol;

/// What to generate.
#[derive(Debug, Clone)]
pub struct RandomSwarm {
    /// swarm name
    pub name: String,
    /// number of followers
    pub n: usize,
    /// RNG seed: the same seed gives the same file
    pub seed: u64,
    /// static (undirected followers) or adaptive (directed)
    pub protocol: Protocol,
    /// simulated seconds
    pub duration: f64,
    /// positions are drawn from `[-box_half, box_half]^2`
    pub box_half: f64,
    /// chance of each extra edge beyond the spanning tree
    pub extra_edge_probability: f64,
}

impl RandomSwarm {
    /// Defaults: 2-D double integrators in a 4 m box, the paper's bounds and observer.
    pub fn new(name: &str, n: usize, seed: u64, protocol: Protocol) -> Self {
        Self {
            name: name.to_string(),
            n,
            seed,
            protocol,
            duration: 30.0,
            box_half: 2.0,
            extra_edge_probability: 0.1,
        }
    }

    /// The graph file. Every follower is reached from the leader through a random tree
    /// (parent of i drawn from 0..i), so Assumptions 3/4 hold; extra edges are one-way for
    /// the adaptive protocol and two-way for the static one.
    pub fn to_toml(&self) -> String {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        let (eps, proto) = match self.protocol {
            Protocol::Static => (0.001, "static"),
            Protocol::Adaptive => (0.01, "adaptive"),
        };
        let mut s = String::new();
        writeln!(s, "# generated: {} followers, seed {}", self.n, self.seed).ok();
        writeln!(
            s,
            "name = \"{}\"\nprotocol = \"{proto}\"\nmodel = \"double-integrator\"\ndim = 2",
            self.name
        )
        .ok();
        writeln!(
            s,
            "epsilon = {eps}\ndt = 0.001\nduration = {}\nrecord_every = 100\n",
            self.duration
        )
        .ok();
        // TOML integers are i64
        writeln!(
            s,
            "[observer]\nmu1 = 1.0\nrho = \"5/7\"\nseed = {}\n",
            self.seed >> 1
        )
        .ok();
        writeln!(
            s,
            "[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nv = [0.0, 0.0]"
        )
        .ok();
        writeln!(s, "input = {{ kind = \"sine\", amplitude = [0.3, 0.3], omega = [0.3, 0.2], phase = [0.0, 1.0] }}\n").ok();
        writeln!(s, "[followers]\ninput_bound = 3.0\n").ok();
        let h = self.box_half;
        for i in 1..=self.n {
            let p: (f64, f64) = (rng.gen_range(-h..h), rng.gen_range(-h..h));
            let v: (f64, f64) = (rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3));
            writeln!(
                s,
                "[[follower]]\nid = {i}\np = [{}, {}]\nv = [{}, {}]",
                p.0, p.1, v.0, v.1
            )
            .ok();
            if self.protocol == Protocol::Adaptive {
                writeln!(s, "alpha0 = 0.01").ok();
            }
            writeln!(s).ok();
        }
        let mut edges: Vec<(usize, usize)> = Vec::new();
        for i in 1..=self.n {
            let parent = rng.gen_range(0..i);
            edges.push((parent, i));
        }
        for i in 1..=self.n {
            for j in 1..=self.n {
                if i != j && rng.gen_bool(self.extra_edge_probability) {
                    let dup = edges.iter().any(|&(a, b)| {
                        (a, b) == (j, i) || (self.protocol == Protocol::Static && (a, b) == (i, j))
                    });
                    if !dup {
                        edges.push((j, i));
                    }
                }
            }
        }
        let lines: Vec<String> = edges
            .iter()
            .map(|&(a, b)| match (self.protocol, a) {
                (Protocol::Static, a) if a != 0 => format!("\"{a} -- {b}\""),
                _ => format!("\"{a} -> {b}\""),
            })
            .collect();
        writeln!(s, "[graph]\nedges = [{}]", lines.join(", ")).ok();
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Swarm;
    use std::path::Path;

    #[test]
    fn generated_files_are_valid_and_reproducible() {
        for protocol in [Protocol::Static, Protocol::Adaptive] {
            for n in [1, 4, 16, 64, 128] {
                for seed in 0..3 {
                    let g = RandomSwarm::new("gen", n, seed, protocol);
                    let text = g.to_toml();
                    assert_eq!(text, g.to_toml());
                    let s = Swarm::parse(&text, Path::new("gen.toml"))
                        .unwrap_or_else(|e| panic!("{protocol} n={n} seed={seed}: {e}\n{text}"));
                    assert_eq!(s.n(), n);
                    if protocol == Protocol::Static {
                        assert!(s.graph.followers_undirected());
                    }
                }
            }
        }
    }
}
