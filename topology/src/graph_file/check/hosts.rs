//! `[[host]]`, `[plant] host`, `host = ...` of the leader and every follower, and `[tls]`:
//! where each process of a swarm that spans machines runs, and the Zenoh endpoints its
//! host's bridge listens on. Without any `[[host]]` everything runs on one host and no
//! member may name one.

use std::collections::HashMap;
use std::ops::Range;

use toml::Spanned;

use super::super::raw::RawFile;
use super::super::{Deployment, Host};
use super::Validator;

/// The transports an endpoint may name: the bridges' Zenoh build has only these.
const PROTOCOLS: [&str; 2] = ["tcp", "tls"];

/// Why `endpoint` is not `<tcp|tls>/<address>:<port>`, or None when it is.
fn endpoint_problem(endpoint: &str) -> Option<String> {
    let Some((proto, addr)) = endpoint.split_once('/') else {
        return Some(
            "has no transport: write it as \"tcp/<address>:<port>\" (or \"tls/...\" with [tls])"
                .into(),
        );
    };
    if !PROTOCOLS.contains(&proto) {
        return Some(format!(
            "names the transport {proto:?}: the bridge speaks \"tcp\" and \"tls\" only"
        ));
    }
    // a Zenoh locator may carry #metadata or ?config after the address: not here, where
    // a mistyped suffix would go unnoticed
    if addr.contains(['#', '?']) {
        return Some("carries Zenoh metadata (# or ?): give the bare address and port; TLS files come from [tls]".into());
    }
    let Some((host, port)) = addr.rsplit_once(':') else {
        return Some("has no port: write \"<address>:<port>\", e.g. \"10.31.0.1:7447\"".into());
    };
    if port.parse::<u16>().map_or(true, |p| p == 0) {
        return Some(format!("has port {port:?}: give a number from 1 to 65535"));
    }
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let is_ip = host.parse::<std::net::IpAddr>().is_ok();
    let is_name = !host.is_empty()
        && host.split('.').all(|label| {
            !label.is_empty()
                && label.len() <= 63
                && label.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                && !label.starts_with('-')
        });
    if !is_ip && !is_name {
        return Some(format!(
            "has the address {host:?}: give an IP address or a host name"
        ));
    }
    None
}

/// A name for a host: `[a-z0-9-]+`, as it appears in key expressions and file names.
fn is_host_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
}

impl Validator<'_> {
    /// Where every process runs. `None` when the file declares no host (one machine); an
    /// empty deployment is never returned. `n` followers, in the file's order.
    pub(in crate::graph_file) fn hosts(&mut self, raw: &RawFile) -> Option<Deployment> {
        let tls_dir = raw.tls.as_ref().map(|t| t.get_ref().dir.clone());
        if raw.host.is_empty() {
            self.no_host_named(raw);
            if let Some(t) = &raw.tls {
                self.err(
                    t.span(),
                    "[tls] is for bridges between hosts, and the file declares no [[host]]: remove [tls] or declare the hosts",
                );
            }
            return None;
        }
        if raw.host.len() > crate::MAX_HOSTS {
            self.err(
                raw.host[crate::MAX_HOSTS].span(),
                format!(
                    "{} [[host]] tables: a swarm spans at most {} hosts (each has a slot in every host's wake-up latch)",
                    raw.host.len(),
                    crate::MAX_HOSTS
                ),
            );
            return None;
        }
        let mut hosts: Vec<Host> = Vec::new();
        let mut index: HashMap<String, usize> = HashMap::new();
        let mut endpoint_of: HashMap<String, String> = HashMap::new();
        let want_proto = if tls_dir.is_some() { "tls" } else { "tcp" };
        for h in &raw.host {
            let h = h.get_ref();
            let name = h.name.get_ref().clone();
            if !is_host_name(&name) {
                self.err(
                    h.name.span(),
                    format!("host name {name:?} may hold only a-z, 0-9 and '-': rename it"),
                );
            } else if index.contains_key(&name) {
                self.err(
                    h.name.span(),
                    format!("host {name:?} is declared twice: give each [[host]] its own name"),
                );
            } else {
                index.insert(name.clone(), hosts.len());
            }
            if h.endpoints.get_ref().is_empty() {
                self.err(
                    h.endpoints.span(),
                    format!("host {name:?} has no endpoints: give the address its bridge listens on, e.g. endpoints = [\"{want_proto}/10.31.0.1:7447\"]"),
                );
            }
            let mut endpoints = Vec::new();
            for e in h.endpoints.get_ref() {
                let text = e.get_ref().clone();
                if let Some(problem) = endpoint_problem(&text) {
                    self.err(e.span(), format!("endpoint {text:?} {problem}"));
                } else if !text.starts_with(&format!("{want_proto}/")) {
                    let why = if tls_dir.is_some() {
                        "[tls] is set, so every bridge authenticates: use \"tls/...\""
                    } else {
                        "\"tls/...\" needs the certificates of a [tls] table (scripts/certs.sh): add [tls] dir = \"certs\", or use \"tcp/...\""
                    };
                    self.err(e.span(), format!("endpoint {text:?}: {why}"));
                } else if let Some(other) = endpoint_of.get(&text) {
                    self.err(
                        e.span(),
                        format!("endpoint {text:?} is already host {other:?}'s: every host listens on its own address"),
                    );
                } else {
                    endpoint_of.insert(text.clone(), name.clone());
                }
                endpoints.push(text);
            }
            hosts.push(Host { name, endpoints });
        }
        let names: Vec<&str> = raw
            .host
            .iter()
            .map(|h| h.get_ref().name.get_ref().as_str())
            .collect();
        let list = names.join(", ");
        let mut lookup = |v: &mut Self, h: &Spanned<String>| -> Option<usize> {
            match index.get(h.get_ref()) {
                Some(&i) => Some(i),
                None => {
                    v.err(
                        h.span(),
                        format!(
                            "host = {:?} is not declared: use one of {list}, or add a [[host]] table with name = {:?}",
                            h.get_ref(),
                            h.get_ref()
                        ),
                    );
                    None
                }
            }
        };
        let first_host = raw.host[0].span();
        let plant = match raw.plant.as_ref().and_then(|p| p.get_ref().host.as_ref()) {
            Some(h) => lookup(self, h),
            None => {
                let at = raw.plant.as_ref().map_or(first_host.clone(), |p| p.span());
                self.err(
                    at,
                    format!("the swarm spans hosts, so the plant needs one: add [plant] with host = one of {list}"),
                );
                None
            }
        };
        let mut agents: Vec<Option<usize>> = Vec::with_capacity(raw.follower.len() + 1);
        agents.push(self.member_host(
            raw.leader.get_ref().host.as_ref(),
            raw.leader.span(),
            "the leader",
            "[leader]",
            &list,
            &mut lookup,
        ));
        let mut followers: Vec<(i64, Option<usize>)> = raw
            .follower
            .iter()
            .map(|f| {
                let id = *f.id.get_ref();
                let at = self.member_host(
                    f.host.as_ref(),
                    f.id.span(),
                    &format!("follower {id}"),
                    "its [[follower]] table",
                    &list,
                    &mut lookup,
                );
                (id, at)
            })
            .collect();
        // by id: the followers' own check has refused files whose ids are not 1..=N
        followers.sort_by_key(|f| f.0);
        agents.extend(followers.into_iter().map(|f| f.1));
        let agents: Option<Vec<usize>> = agents.into_iter().collect();
        Some(Deployment {
            hosts,
            plant: plant?,
            agents: agents?,
            tls_dir: tls_dir.map(|d| {
                self.src
                    .path
                    .parent()
                    .unwrap_or(std::path::Path::new("."))
                    .join(d.get_ref())
            }),
        })
    }

    /// The host a member names, with an error when it names none or an unknown one.
    fn member_host(
        &mut self,
        host: Option<&Spanned<String>>,
        table: Range<usize>,
        who: &str,
        where_: &str,
        list: &str,
        lookup: &mut impl FnMut(&mut Self, &Spanned<String>) -> Option<usize>,
    ) -> Option<usize> {
        match host {
            Some(h) => lookup(self, h),
            None => {
                self.err(
                    table,
                    format!("{who} has no host, and the swarm spans hosts: add host = one of {list} to {where_}"),
                );
                None
            }
        }
    }

    /// Without `[[host]]`, a `host = ...` anywhere is a mistake (a deleted host table).
    fn no_host_named(&mut self, raw: &RawFile) {
        let named = raw
            .plant
            .iter()
            .filter_map(|p| p.get_ref().host.as_ref())
            .chain(raw.leader.get_ref().host.as_ref())
            .chain(raw.follower.iter().filter_map(|f| f.host.as_ref()));
        let spans: Vec<(Range<usize>, String)> =
            named.map(|h| (h.span(), h.get_ref().clone())).collect();
        for (span, name) in spans {
            self.err(
                span,
                format!("host = {name:?}, but the file declares no [[host]]: add a [[host]] table with name = {name:?} and its endpoints, or remove this key"),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{check, Said};
    use super::*;

    const BASE: &str = "name = \"x\"\nprotocol = \"adaptive\"\ndim = 2\nepsilon = 0.1\ndt = 0.1\nduration = 1.0\n[followers]\ninput_bound = 2.0\n[graph]\nedges = []\n";

    fn hosts(body: &str) -> Said<Option<Deployment>> {
        check(&format!("{BASE}{body}"), false, |v, raw: &RawFile| {
            v.hosts(raw)
        })
    }

    const TWO: &str = "[[host]]\nname = \"ground\"\nendpoints = [\"tcp/10.31.0.1:7447\"]\n[[host]]\nname = \"air1\"\nendpoints = [\"tcp/10.31.0.2:7447\"]\n";

    #[test]
    fn members_are_placed_on_their_hosts() {
        let s = hosts(&format!("{TWO}[plant]\nhost = \"ground\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"ground\"\n[[follower]]\nid = 2\np = [0.0, 1.0]\nhost = \"air1\"\n[[follower]]\nid = 1\np = [0.0, 1.0]\nhost = \"ground\"\n"));
        assert!(s.errors.is_empty(), "{:?}", s.errors());
        let d = s.out.unwrap();
        assert_eq!(d.plant, 0);
        assert_eq!(d.agents, vec![0, 0, 1]);
        assert_eq!(d.hosts[1].name, "air1");
        assert_eq!(d.members_of(1), vec![2]);
        assert!(d.tls_dir.is_none());
    }

    #[test]
    fn no_hosts_is_one_machine_and_a_stray_host_key_is_refused() {
        let s = hosts(
            "[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n[[follower]]\nid = 1\np = [0.0, 1.0]\n",
        );
        assert!(s.errors.is_empty() && s.out.is_none());
        let s = hosts("[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n[[follower]]\nid = 1\np = [0.0, 1.0]\nhost = \"air1\"\n");
        let e = s.errors();
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(
            e[0].starts_with("17:8: host = \"air1\", but the file declares no [[host]]"),
            "{e:?}"
        );
    }

    #[test]
    fn unknown_and_missing_hosts_name_the_line_and_the_choices() {
        let s = hosts(&format!("{TWO}[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"gorund\"\n[[follower]]\nid = 1\np = [0.0, 1.0]\n"));
        let e = s.errors();
        assert_eq!(e.len(), 3, "{e:?}");
        assert!(e[0].starts_with("11:1: the swarm spans hosts, so the plant needs one: add [plant] with host = one of ground, air1"), "{e:?}");
        assert!(
            e[1].starts_with("20:8: host = \"gorund\" is not declared: use one of ground, air1"),
            "{e:?}"
        );
        assert!(
            e[2].starts_with("22:6: follower 1 has no host, and the swarm spans hosts"),
            "{e:?}"
        );
        assert!(s.out.is_none());
    }

    #[test]
    fn bad_duplicate_and_unparsable_endpoints_are_refused() {
        let s = hosts("[[host]]\nname = \"Ground\"\nendpoints = [\"tcp/10.0.0.1:7447\", \"udp/10.0.0.1:7447\", \"tcp/10.0.0.1\", \"tcp/10.0.0.1:99999\", \"10.0.0.1:7447\", \"tls/10.0.0.1:7448\"]\n[[host]]\nname = \"b\"\nendpoints = [\"tcp/10.0.0.1:7447\", \"tcp/bad_name:1\"]\n[[host]]\nname = \"b\"\nendpoints = []\n[plant]\nhost = \"b\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"b\"\n");
        let e = s.errors();
        let want = [
            "12:8: host name \"Ground\" may hold only a-z",
            "13:35: endpoint \"udp/10.0.0.1:7447\" names the transport \"udp\"",
            "13:56: endpoint \"tcp/10.0.0.1\" has no port",
            "13:72: endpoint \"tcp/10.0.0.1:99999\" has port \"99999\"",
            "13:94: endpoint \"10.0.0.1:7447\" has no transport",
            "13:111: endpoint \"tls/10.0.0.1:7448\": \"tls/...\" needs the certificates of a [tls] table",
            "16:14: endpoint \"tcp/10.0.0.1:7447\" is already host \"Ground\"'s",
            "16:35: endpoint \"tcp/bad_name:1\" has the address \"bad_name\"",
            "18:8: host \"b\" is declared twice",
            "19:13: host \"b\" has no endpoints",
        ];
        assert_eq!(e.len(), want.len(), "{e:#?}");
        for (got, want) in e.iter().zip(want) {
            assert!(got.starts_with(want), "{got}\n  should start with\n{want}");
        }
    }

    #[test]
    fn tls_wants_tls_endpoints_and_hosts() {
        let s = hosts(&format!("{TWO}[tls]\ndir = \"certs\"\n[plant]\nhost = \"ground\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"ground\"\n"));
        let e = s.errors();
        assert_eq!(e.len(), 2, "{e:?}");
        assert!(
            e[0].contains("[tls] is set, so every bridge authenticates: use \"tls/...\""),
            "{e:?}"
        );
        let s = hosts(&format!("{}[tls]\ndir = \"certs\"\n[plant]\nhost = \"ground\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\nhost = \"ground\"\n", TWO.replace("tcp/", "tls/")));
        assert!(s.errors.is_empty(), "{:?}", s.errors());
        assert_eq!(
            s.out.unwrap().tls_dir.unwrap(),
            std::path::Path::new("certs")
        );
        let s = hosts("[tls]\ndir = \"certs\"\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n");
        assert!(
            s.errors()[0].contains("[tls] is for bridges between hosts"),
            "{:?}",
            s.errors()
        );
    }
}
