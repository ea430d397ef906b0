//! `[graph] edges`: who receives whom. Every follower must be reachable from the leader
//! (Assumptions 3 and 4), and the static protocol needs undirected follower edges
//! (Assumption 3).

use std::ops::Range;

use toml::Spanned;

use super::super::raw::RawGraph;
use super::super::Protocol;
use super::Validator;
use crate::math::graph::{Edge, Graph};

/// A parsed edge line: "j -> i" or "i -- j".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EdgeLine {
    Directed(i64, i64),
    Undirected(i64, i64),
}

fn parse_edge(s: &str) -> Option<EdgeLine> {
    let (op, undirected) = if s.contains("->") {
        ("->", false)
    } else if s.contains("--") {
        ("--", true)
    } else {
        return None;
    };
    let (a, b) = s.split_once(op)?;
    let a: i64 = a.trim().parse().ok()?;
    let b: i64 = b.trim().parse().ok()?;
    Some(if undirected {
        EdgeLine::Undirected(a, b)
    } else {
        EdgeLine::Directed(a, b)
    })
}

impl Validator<'_> {
    /// The graph of `n` followers. `id_spans[i]` is where follower i's id was written,
    /// where an unreachable follower's message points; `reach` false skips the
    /// reachability checks (when the followers themselves had errors, they would only
    /// repeat those).
    pub(in crate::graph_file) fn edges(
        &mut self,
        raw: &Spanned<RawGraph>,
        n: usize,
        protocol: Protocol,
        id_spans: &[Option<Range<usize>>],
        reach: bool,
    ) -> Graph {
        let mut edges: Vec<Edge> = Vec::new();
        let mut edge_span: Vec<(Edge, Range<usize>)> = Vec::new();
        for line in &raw.get_ref().edges {
            let Some(parsed) = parse_edge(line.get_ref()) else {
                self.err(
                    line.span(),
                    format!("edge {:?} is not understood: write \"j -> i\" (i receives j) or \"i -- j\" (both ways), with agent ids (0 = leader)", line.get_ref()),
                );
                continue;
            };
            let (a, b, both) = match parsed {
                EdgeLine::Directed(a, b) => (a, b, false),
                EdgeLine::Undirected(a, b) => (a, b, true),
            };
            let mut ok = true;
            for x in [a, b] {
                if x < 0 || x as usize > n {
                    self.err(
                        line.span(),
                        format!("edge {:?} names agent {x}, which does not exist: agents are 0 (leader) to {n}", line.get_ref()),
                    );
                    ok = false;
                }
            }
            if !ok {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            if a == b {
                self.err(
                    line.span(),
                    format!(
                        "edge {:?} is a self-loop: an agent does not receive itself; remove it",
                        line.get_ref()
                    ),
                );
                continue;
            }
            if b == 0 || (both && a == 0) {
                let other = if b == 0 { a } else { b };
                self.err(
                    line.span(),
                    format!("edge {:?} sends to the leader, which receives nothing (the leader is autonomous): write \"0 -> {other}\"", line.get_ref()),
                );
                continue;
            }
            let mut directed = vec![Edge { from: a, to: b }];
            if both {
                directed.push(Edge { from: b, to: a });
            }
            for e in directed {
                if let Some((_, first)) = edge_span.iter().find(|(x, _)| *x == e) {
                    let first = self.src.diag(first.clone(), "");
                    self.err(
                        line.span(),
                        format!("edge {:?} repeats {} -> {} already given on line {}: remove one of them", line.get_ref(), e.from, e.to, first.line),
                    );
                } else {
                    edges.push(e);
                    edge_span.push((e, line.span()));
                }
            }
        }
        let graph = Graph::new(n, edges);
        if !reach {
            return graph;
        }
        // Assumptions 3 and 4: reachability.
        let unreachable = graph.unreachable_followers();
        let reachable: Vec<usize> = (1..=n).filter(|i| !unreachable.contains(i)).collect();
        for &i in &unreachable {
            let from = reachable.first().copied().unwrap_or(0);
            let op = if protocol == Protocol::Static && from != 0 {
                "--"
            } else {
                "->"
            };
            let span = id_spans[i].clone().unwrap_or(raw.span());
            self.err(
                span,
                format!("follower {i} is not reachable from the leader (agent 0): add an edge into {i}, such as \"{from} {op} {i}\""),
            );
        }
        if protocol == Protocol::Static {
            for e in graph.one_way_follower_edges() {
                let span = edge_span
                    .iter()
                    .find(|(x, _)| *x == e)
                    .map_or(raw.span(), |(_, s)| s.clone());
                self.violation(
                    span,
                    format!("edge \"{} -> {}\" is one-way between followers, but protocol = \"static\" needs undirected follower edges (Assumption 3): write \"{} -- {}\", or use protocol = \"adaptive\"", e.from, e.to, e.from, e.to),
                );
            }
        }
        graph
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{check, Said};
    use super::*;

    #[derive(serde::Deserialize)]
    struct File {
        graph: Spanned<RawGraph>,
    }

    fn edges(list: &str, protocol: Protocol) -> Said<Graph> {
        let text = format!("[graph]\nedges = [{list}]\n");
        check(&text, false, |v, f: &File| {
            v.edges(&f.graph, 3, protocol, &[None, None, None, None], true)
        })
    }

    #[test]
    fn both_edge_forms_are_read_and_a_pair_is_two_edges() {
        assert_eq!(parse_edge(" 0->2"), Some(EdgeLine::Directed(0, 2)));
        assert_eq!(parse_edge("3 -- 1"), Some(EdgeLine::Undirected(3, 1)));
        assert_eq!(parse_edge("1 - 2"), None);
        let s = edges("\"0 -> 1\", \"1 -- 2\", \"2 -- 3\"", Protocol::Static);
        assert!(s.errors.is_empty(), "{:?}", s.errors());
        assert_eq!(s.out.edges().len(), 5);
        assert_eq!(s.out.in_neighbours(2), vec![1, 3]);
    }

    #[test]
    fn every_bad_edge_says_what_to_write() {
        let s = edges(
            "\"0 -> 1\", \"1 -> 0\", \"2 -> 2\", \"1 => 2\", \"1 -> 9\", \"0 -> 1\"",
            Protocol::Adaptive,
        );
        let e = s.errors();
        assert!(
            e[0].contains("sends to the leader") && e[0].contains("write \"0 -> 1\""),
            "{e:?}"
        );
        assert!(e[1].contains("self-loop"), "{e:?}");
        assert!(e[2].contains("is not understood"), "{e:?}");
        assert!(e[3].contains("agents are 0 (leader) to 3"), "{e:?}");
        assert!(
            e[4].contains("repeats 0 -> 1 already given on line 2"),
            "{e:?}"
        );
        // and 2, 3 are not reached
        assert!(
            e[5].contains("follower 2 is not reachable") && e[5].contains("\"1 -> 2\""),
            "{e:?}"
        );
        assert_eq!(e.len(), 7, "{e:?}");
    }

    #[test]
    fn the_static_protocol_wants_two_way_follower_edges() {
        let s = edges("\"0 -> 1\", \"1 -> 2\", \"1 -- 3\"", Protocol::Static);
        let e = s.errors();
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(
            e[0].starts_with("2:20: edge \"1 -> 2\" is one-way between followers"),
            "{e:?}"
        );
        let s = edges("\"0 -> 1\"", Protocol::Static);
        assert!(
            s.errors()[0].contains("such as \"1 -- 2\""),
            "{:?}",
            s.errors()
        );
    }
}
