//! `[[follower]]`: ids 1 to N, each once, with their initial states, offsets and the
//! initial internal states of eq. 4 and eq. 16.

use std::ops::Range;

use rand::Rng;
use rand_chacha::rand_core::SeedableRng;

use super::super::raw::RawFile;
use super::super::FollowerSpec;
use super::top::Top;
use super::Validator;
use crate::MAX_AGENTS;

/// The followers in id order, and where each id was written (for later messages).
pub(in crate::graph_file) type Followers = (Vec<FollowerSpec>, Vec<Option<Range<usize>>>);

impl Validator<'_> {
    /// The followers. `None` when there are too many to address (nothing later can be
    /// checked then). `gamma0` left out is drawn from `seed`, in file order for every
    /// follower, so giving one follower a `gamma0` does not change the others' draws.
    pub(in crate::graph_file) fn followers(
        &mut self,
        raw: &RawFile,
        top: &Top,
        seed: u64,
    ) -> Option<Followers> {
        let n = raw.follower.len();
        if n == 0 {
            self.err(
                raw.followers.span(),
                "the swarm has no followers: add at least one [[follower]] table with id = 1",
            );
        }
        if n >= MAX_AGENTS {
            self.err(
                raw.followers.span(),
                format!(
                    "{n} followers is more than the {} the wire format addresses: split the swarm",
                    MAX_AGENTS - 1
                ),
            );
            return None;
        }
        let mut followers: Vec<Option<FollowerSpec>> = vec![None; n];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut id_spans: Vec<Option<Range<usize>>> = vec![None; n + 1];
        for f in &raw.follower {
            let drawn: f64 = rng.gen_range(f64::EPSILON..1.0);
            let id_raw = *f.id.get_ref();
            if id_raw < 1 || id_raw as usize > n {
                self.err(
                    f.id.span(),
                    format!("follower id = {id_raw} is out of range: with {n} [[follower]] tables the ids must be exactly 1 to {n}"),
                );
                continue;
            }
            let id = id_raw as usize;
            if followers[id - 1].is_some() {
                self.err(
                    f.id.span(),
                    format!("follower id = {id} appears twice: give each [[follower]] its own id from 1 to {n}"),
                );
                continue;
            }
            id_spans[id] = Some(f.id.span());
            let (p, v) = self.initial_state(&f.p, &f.v, top, &format!("follower {id} "));
            let offset = self.optional_vector(&f.offset, top.dim, &format!("follower {id} offset"));
            let gamma0 = match &f.gamma0 {
                Some(g) if g.get_ref().is_finite() => *g.get_ref(),
                Some(g) => {
                    self.err(
                        g.span(),
                        format!("follower {id} gamma0 = {} must be finite", g.get_ref()),
                    );
                    0.0
                }
                None => drawn,
            };
            let alpha0 = match &f.alpha0 {
                Some(a) => self.positive(a, &format!("follower {id} alpha0")),
                None => 0.01,
            };
            followers[id - 1] = Some(FollowerSpec {
                id,
                p,
                v,
                offset,
                changes: Vec::new(),
                gamma0,
                alpha0,
            });
        }
        Some((followers.into_iter().flatten().collect(), id_spans))
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{check, Said};
    use super::*;

    fn followers(body: &str) -> Said<Option<Followers>> {
        let text = format!("name = \"x\"\nprotocol = \"adaptive\"\ndim = 2\nepsilon = 0.1\ndt = 0.1\nduration = 1.0\n[leader]\ninput_bound = 1.0\np = [0.0, 0.0]\n[followers]\ninput_bound = 2.0\n[graph]\nedges = []\n{body}");
        check(&text, false, |v, raw: &RawFile| {
            let top = v.top(raw).unwrap();
            v.followers(raw, &top, 3)
        })
    }

    #[test]
    fn ids_are_one_to_n_each_once() {
        let s = followers("[[follower]]\nid = 2\np = [0.0, 1.0]\n[[follower]]\nid = 2\np = [1.0, 0.0]\n[[follower]]\nid = 7\np = [1.0, 0.0]\n");
        let e = s.errors();
        assert_eq!(e.len(), 2, "{e:?}");
        assert!(
            e[0].starts_with("18:6: follower id = 2 appears twice"),
            "{e:?}"
        );
        assert!(e[1].starts_with("21:6: follower id = 7 is out of range: with 3 [[follower]] tables the ids must be exactly 1 to 3"), "{e:?}");
    }

    #[test]
    fn draws_of_gamma0_do_not_depend_on_the_others() {
        let two = "[[follower]]\nid = 1\np = [0.0, 1.0]\n[[follower]]\nid = 2\np = [1.0, 0.0]\n";
        let a = followers(two).out.unwrap().0;
        let b = followers(&two.replace("id = 1\n", "id = 1\ngamma0 = 0.5\n"))
            .out
            .unwrap()
            .0;
        assert_eq!(b[0].gamma0, 0.5);
        assert_eq!(a[1].gamma0, b[1].gamma0);
        assert!(a[0].gamma0 > 0.0 && a[0].gamma0 < 1.0);
        assert_eq!((a[0].alpha0, a[0].v.clone()), (0.01, vec![0.0, 0.0]));
    }

    #[test]
    fn no_follower_and_too_many_followers_are_refused() {
        let s = followers("");
        assert!(s.errors()[0].contains("add at least one [[follower]]"));
        let many: String = (1..=MAX_AGENTS)
            .map(|i| format!("[[follower]]\nid = {i}\np = [0.0, 0.0]\n"))
            .collect();
        let s = followers(&many);
        assert!(s.out.is_none());
        assert!(s.errors()[0].contains("256 followers is more than the 255"));
    }
}
