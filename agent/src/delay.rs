//! The link delay of `[disturbance] link_delay`: a follower at tick k uses each parent's
//! message of tick `max(k - d, 0)` (docs/spec.md "Beyond the paper"). Pure bookkeeping over the
//! messages the protocol hands the follower, so that the in-process reference and every
//! link delay the same way.

use std::collections::VecDeque;

use crate::Neighbour;

/// Per parent, the messages of the last `d` ticks and the one before.
#[derive(Debug, Clone)]
pub struct DelayLine<const N: usize> {
    delay: u64,
    /// per parent id: (tick, message), oldest first
    lines: Vec<(usize, VecDeque<(u64, Neighbour<N>)>)>,
}

impl<const N: usize> DelayLine<N> {
    /// A line that delays by `delay` ticks (0: passes messages through).
    pub fn new(delay: u64) -> Self {
        Self {
            delay,
            lines: Vec::new(),
        }
    }

    /// Whether it delays at all.
    pub fn is_active(&self) -> bool {
        self.delay > 0
    }

    /// Takes parent `m.id`'s message of tick `tick`; an older or repeated tick than the
    /// newest kept is ignored (a real-time member sees a parent's newest message on
    /// several ticks).
    pub fn push(&mut self, tick: u64, m: Neighbour<N>) {
        let line = match self.lines.iter().position(|(id, _)| *id == m.id) {
            Some(pos) => &mut self.lines[pos].1,
            None => {
                self.lines.push((m.id, VecDeque::new()));
                &mut self.lines.last_mut().expect("just pushed").1
            }
        };
        if line.back().is_none_or(|(t, _)| tick > *t) {
            line.push_back((tick, m));
        }
    }

    /// The messages to use at tick `k`, one per parent in `parents` (ids in increasing
    /// order, those with no message left out): each parent's newest of tick
    /// `max(k - d, 0)` or earlier, or its oldest when it has none that old (a parent
    /// heard only recently: a new one of a graph epoch, or the first ticks of a real-time
    /// run). Forgets what no later tick can use; drops parents not in `parents`.
    pub fn at(&mut self, k: u64, parents: &[usize], out: &mut Vec<Neighbour<N>>) {
        out.clear();
        let source = k.saturating_sub(self.delay);
        self.lines.retain(|(id, _)| parents.contains(id));
        for &p in parents {
            let Some((_, line)) = self.lines.iter_mut().find(|(id, _)| *id == p) else {
                continue;
            };
            // keep the newest message of the source tick or before, and everything newer
            while line.len() > 1 && line[1].0 <= source {
                line.pop_front();
            }
            if let Some((_, m)) = line.front() {
                out.push(*m);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn msg(id: usize, x: f64) -> Neighbour<2> {
        Neighbour {
            id,
            xbar: Vector2::new(x, 0.0),
            gamma: 1.0,
        }
    }

    #[test]
    fn a_two_tick_delay_uses_the_messages_of_k_minus_2_and_tick_0_before() {
        let mut line = DelayLine::<2>::new(2);
        let mut out = Vec::new();
        let mut used = Vec::new();
        for k in 0..6u64 {
            // parent 0 sends x = 10 k, parent 3 x = -k
            line.push(k, msg(0, 10.0 * k as f64));
            line.push(k, msg(3, -(k as f64)));
            line.at(k, &[0, 3], &mut out);
            used.push((out[0].xbar[0], out[1].xbar[0]));
        }
        // by hand: ticks 0, 1, 2 use tick 0; then tick k - 2
        assert_eq!(
            used,
            vec![
                (0.0, 0.0),
                (0.0, 0.0),
                (0.0, 0.0),
                (10.0, -1.0),
                (20.0, -2.0),
                (30.0, -3.0)
            ]
        );
    }

    #[test]
    fn sparse_ticks_take_the_newest_old_enough_and_new_parents_their_first() {
        let mut line = DelayLine::<2>::new(5);
        let mut out = Vec::new();
        // a real-time member sees ticks 0, 4, 9, 12 of parent 1 (and 12 twice)
        for k in [0u64, 4, 9, 12, 12] {
            line.push(k, msg(1, k as f64));
        }
        line.at(12, &[1], &mut out);
        assert_eq!(out[0].xbar[0], 4.0, "newest of tick 7 or before");
        // parent 2 joins with an epoch at tick 12: its first message until one is old enough
        line.push(12, msg(2, 120.0));
        line.at(13, &[1, 2], &mut out);
        assert_eq!((out[0].xbar[0], out[1].xbar[0]), (4.0, 120.0));
        // parent 1 leaves the graph: forgotten
        line.at(14, &[2], &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].id, 2);
    }
}
