//! How close the vehicles came to each other: the figure the paper's law does not
//! guarantee. The plant is the one process that knows every vehicle, so it keeps the book:
//! the smallest distance between any two vehicles over every tick it flies (take-off and
//! landing included), the pair and the time, and, with `[safety]`, every conflict (a pair
//! closer than `2 * radius`) from when it began to when it ended.
//!
//! Distances are Euclidean over the positions the plant has: the double integrators' `p`
//! (in the plane for `dim = 2`), the quadrotors' own 3-D positions (not their references:
//! what collides is the vehicle). The result is a brute-force scan's (every pair, every
//! tick; ties go to the earlier tick, then to the pair first in `(i, j)` order), found by a
//! sweep along x: the vehicles in x order (an insertion sort of the last tick's order,
//! nearly sorted already), and for each only the ones after it closer in x than the
//! closest distance so far or `2 * radius`, whichever is larger: a swarm whose vehicles
//! keep apart visits a few pairs a tick, not `n (n - 1) / 2`.

use serde::{Deserialize, Serialize};

/// The closest approach of a run and its conflicts: `summary.json` `separation`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SeparationReport {
    /// the smallest distance between two vehicles, m (null for a swarm of one vehicle, or a
    /// run stopped before its first tick)
    pub min_m: Option<f64>,
    /// the two agents (0 = the leader), the smaller id first
    pub pair: Option<[usize; 2]>,
    /// when, s (negative during a quadrotor take-off, after `duration` in its landing)
    pub t: Option<f64>,
    /// `2 * radius` of `[safety]`, m: closer than this is a conflict (null without it)
    pub conflict_m: Option<f64>,
    /// each time a pair came closer than `conflict_m`, in the order they began
    pub conflicts: Vec<Conflict>,
}

/// One pair closer than `2 * radius`, from the first tick to the last.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Conflict {
    /// the two agents, the smaller id first
    pub pair: [usize; 2],
    /// the first tick closer than `conflict_m`, s
    pub t: f64,
    /// the last one, s (null while the pair is still in conflict at the end)
    pub until: Option<f64>,
    /// the smallest distance during it, m
    pub min_m: f64,
}

/// The book the recorder keeps, tick by tick.
#[derive(Debug, Clone)]
pub struct Separation {
    conflict_sq: Option<f64>,
    conflict_m: Option<f64>,
    best_sq: f64,
    best: Option<([usize; 2], f64)>,
    /// the index in `conflicts` of the open conflict of pair (i, j), i < j, row-major
    open: Vec<Option<usize>>,
    /// the slots of `open` that hold one
    open_slots: Vec<usize>,
    conflicts: Vec<Conflict>,
    /// the agents in x order at the last tick
    order: Vec<usize>,
    /// per pair slot, the number of the last tick it was seen in conflict
    seen: Vec<u64>,
    /// ticks observed
    ticks: u64,
    /// the conflicts a tick begins, sorted by pair before they are kept
    fresh: Vec<([usize; 2], f64)>,
    n: usize,
}

impl Separation {
    /// A book for `n` vehicles (agent ids `0..n`), with conflicts below `conflict_m`.
    pub fn new(n: usize, conflict_m: Option<f64>) -> Self {
        Self {
            conflict_sq: conflict_m.map(|c| c * c),
            conflict_m,
            best_sq: f64::INFINITY,
            best: None,
            open: vec![None; n * n],
            open_slots: Vec::new(),
            conflicts: Vec::new(),
            order: (0..n).collect(),
            seen: vec![0; n * n],
            ticks: 0,
            fresh: Vec::new(),
            n,
        }
    }

    /// The conflicts so far, in the order they began (the last ones may still be open).
    pub fn conflicts(&self) -> &[Conflict] {
        &self.conflicts
    }

    /// Folds in the positions `p` (index = agent id) of one tick at time `t`. A
    /// non-finite distance (a vehicle that diverged) never counts as the closest.
    pub fn observe(&mut self, t: f64, p: &[[f64; 3]]) {
        debug_assert_eq!(p.len(), self.n);
        self.ticks += 1;
        let tick = self.ticks;
        // insertion sort by x of the last tick's order (total order: NaNs at the ends)
        let order = &mut self.order;
        for a in 1..order.len() {
            let mut b = a;
            while b > 0 && p[order[b - 1]][0].total_cmp(&p[order[b]][0]).is_gt() {
                order.swap(b - 1, b);
                b -= 1;
            }
        }
        let window = self.best_sq.max(self.conflict_sq.unwrap_or(0.0));
        let mut tick_best: Option<(f64, [usize; 2])> = None;
        for a in 0..order.len() {
            let i = order[a];
            for &j in &order[a + 1..] {
                let dx = p[j][0] - p[i][0];
                if dx * dx >= window {
                    break;
                }
                let d2 = dx * dx + (p[i][1] - p[j][1]).powi(2) + (p[i][2] - p[j][2]).powi(2);
                let pair = if i < j { [i, j] } else { [j, i] };
                if d2 < self.best_sq
                    && tick_best.is_none_or(|(b, bp)| d2 < b || (d2 == b && pair < bp))
                {
                    tick_best = Some((d2, pair));
                }
                let Some(c2) = self.conflict_sq else {
                    continue;
                };
                if d2 < c2 {
                    let slot = pair[0] * self.n + pair[1];
                    self.seen[slot] = tick;
                    match self.open[slot] {
                        Some(k) => {
                            let c = &mut self.conflicts[k];
                            c.min_m = c.min_m.min(d2.sqrt());
                            c.until = Some(t);
                        }
                        None => self.fresh.push((pair, d2.sqrt())),
                    }
                }
            }
        }
        if let Some((d2, pair)) = tick_best {
            self.best_sq = d2;
            self.best = Some((pair, t));
        }
        if self.conflict_sq.is_some() {
            // a conflict not seen this tick is over
            let (open, seen) = (&mut self.open, &self.seen);
            self.open_slots.retain(|&slot| {
                let on = seen[slot] == tick;
                if !on {
                    open[slot] = None;
                }
                on
            });
            self.fresh.sort_by_key(|f| f.0);
            for (pair, d) in self.fresh.drain(..) {
                let slot = pair[0] * self.n + pair[1];
                self.open[slot] = Some(self.conflicts.len());
                self.open_slots.push(slot);
                self.conflicts.push(Conflict {
                    pair,
                    t,
                    until: Some(t),
                    min_m: d,
                });
            }
        }
    }

    /// The report; a conflict still open at the last tick has no `until`.
    pub fn report(&self) -> SeparationReport {
        let mut conflicts = self.conflicts.clone();
        for k in self.open.iter().flatten() {
            conflicts[*k].until = None;
        }
        SeparationReport {
            min_m: self.best.map(|_| self.best_sq.sqrt()),
            pair: self.best.map(|b| b.0),
            t: self.best.map(|b| b.1),
            conflict_m: self.conflict_m,
            conflicts,
        }
    }
}

impl SeparationReport {
    /// The console's line, e.g. `separation: closest 0.412 m, agent-1 and agent-3 at t =
    /// 12.345 s; 2 conflicts (closer than 0.30 m)`.
    pub fn line(&self) -> Option<String> {
        let (m, [a, b], t) = (self.min_m?, self.pair?, self.t?);
        let name = wire::member_name;
        let mut s = format!(
            "separation: closest {m:.3} m, {} and {} at t = {t:.3} s",
            name(a),
            name(b)
        );
        if let Some(c) = self.conflict_m {
            let k = self.conflicts.len();
            s.push_str(&format!(
                "; {k} conflict{} (closer than {c:.2} m)",
                if k == 1 { "" } else { "s" }
            ));
        }
        Some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64) -> [f64; 3] {
        [x, y, 0.0]
    }

    #[test]
    fn the_closest_pair_and_its_time_over_ticks() {
        let mut s = Separation::new(3, None);
        s.observe(0.0, &[at(0.0, 0.0), at(3.0, 0.0), at(0.0, 4.0)]);
        s.observe(0.1, &[at(0.0, 0.0), at(1.0, 1.0), at(0.0, 4.0)]);
        s.observe(0.2, &[at(0.0, 0.0), at(2.0, 0.0), at(2.0, 0.5)]);
        let r = s.report();
        assert_eq!(r.min_m, Some(0.5));
        assert_eq!(r.pair, Some([1, 2]));
        assert_eq!(r.t, Some(0.2));
        assert!(r.conflicts.is_empty() && r.conflict_m.is_none());
        // the first time wins a tie
        s.observe(0.3, &[at(0.0, 0.0), at(2.0, 0.0), at(2.0, 0.5)]);
        assert_eq!(s.report().t, Some(0.2));
        // in 3-D
        let mut s = Separation::new(2, None);
        s.observe(1.0, &[[0.0, 0.0, 1.0], [0.0, 0.0, 3.0]]);
        assert_eq!(s.report().min_m, Some(2.0));
    }

    #[test]
    fn a_conflict_runs_from_its_first_tick_to_its_last_and_may_come_again() {
        let mut s = Separation::new(2, Some(0.3));
        let ds = [1.0, 0.29, 0.1, 0.2, 0.3, 1.0, 0.25, 0.28];
        for (k, d) in ds.iter().enumerate() {
            s.observe(k as f64, &[at(0.0, 0.0), at(*d, 0.0)]);
        }
        let r = s.report();
        assert_eq!(r.conflict_m, Some(0.3));
        // 0.3 itself is no conflict: closer than 2 * radius is
        assert_eq!(
            r.conflicts,
            vec![
                Conflict {
                    pair: [0, 1],
                    t: 1.0,
                    until: Some(3.0),
                    min_m: 0.1
                },
                // still open at the end
                Conflict {
                    pair: [0, 1],
                    t: 6.0,
                    until: None,
                    min_m: 0.25
                },
            ]
        );
        assert_eq!(
            r.line().unwrap(),
            "separation: closest 0.100 m, leader and agent-1 at t = 2.000 s; 2 conflicts (closer than 0.30 m)"
        );
    }

    /// The brute-force scan the sweep stands for: every pair in `(i, j)` order, every tick.
    fn brute(ticks: &[Vec<[f64; 3]>], conflict: Option<f64>) -> SeparationReport {
        let n = ticks[0].len();
        let (mut best, mut at) = (f64::INFINITY, None);
        let mut conflicts: Vec<Conflict> = Vec::new();
        let mut open: std::collections::BTreeMap<[usize; 2], usize> = Default::default();
        for (k, p) in ticks.iter().enumerate() {
            let t = k as f64 * 0.01;
            let mut now = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    let d2: f64 = (0..3).map(|r| (p[i][r] - p[j][r]).powi(2)).sum();
                    if d2 < best {
                        (best, at) = (d2, Some(([i, j], t)));
                    }
                    if conflict.is_some_and(|c| d2 < c * c) {
                        now.push([i, j]);
                        match open.get(&[i, j]) {
                            Some(&x) => {
                                conflicts[x].min_m = conflicts[x].min_m.min(d2.sqrt());
                                conflicts[x].until = Some(t);
                            }
                            None => {
                                open.insert([i, j], conflicts.len());
                                conflicts.push(Conflict {
                                    pair: [i, j],
                                    t,
                                    until: Some(t),
                                    min_m: d2.sqrt(),
                                });
                            }
                        }
                    }
                }
            }
            open.retain(|pair, _| now.contains(pair));
        }
        for &x in open.values() {
            conflicts[x].until = None;
        }
        SeparationReport {
            min_m: at.map(|_| best.sqrt()),
            pair: at.map(|a| a.0),
            t: at.map(|a| a.1),
            conflict_m: conflict,
            conflicts,
        }
    }

    proptest::proptest! {
        /// Random walks of up to 12 vehicles on a coarse grid (so that ties and exact
        /// repeats happen): the sweep's report is the brute-force scan's, conflicts in
        /// the same order.
        #[test]
        fn the_sweep_is_the_brute_force_scan(
            n in 2usize..12,
            steps in proptest::collection::vec(proptest::collection::vec((-2i32..=2, -2i32..=2, -1i32..=1), 12), 1..40),
            start in proptest::collection::vec((-8i32..8, -8i32..8, 0i32..3), 12),
            radius in proptest::option::of(0.1f64..1.5),
        ) {
            let mut p: Vec<[f64; 3]> = start[..n].iter().map(|&(x, y, z)| [x as f64 * 0.25, y as f64 * 0.25, z as f64 * 0.25]).collect();
            let mut ticks = Vec::new();
            for s in &steps {
                for (i, q) in p.iter_mut().enumerate() {
                    q[0] += s[i].0 as f64 * 0.125;
                    q[1] += s[i].1 as f64 * 0.125;
                    q[2] += s[i].2 as f64 * 0.125;
                }
                ticks.push(p.clone());
            }
            let conflict = radius.map(|r| 2.0 * r);
            let mut sweep = Separation::new(n, conflict);
            for (k, q) in ticks.iter().enumerate() {
                sweep.observe(k as f64 * 0.01, q);
            }
            proptest::prop_assert_eq!(sweep.report(), brute(&ticks, conflict));
        }
    }

    #[test]
    fn nothing_observed_is_no_figure_and_a_diverged_vehicle_is_not_the_closest() {
        let s = Separation::new(3, None);
        assert_eq!(s.report().min_m, None);
        assert_eq!(s.report().line(), None);
        let mut s = Separation::new(3, None);
        s.observe(0.0, &[at(0.0, 0.0), at(f64::NAN, 0.0), at(5.0, 0.0)]);
        assert_eq!(s.report().min_m, Some(5.0));
        assert_eq!(s.report().pair, Some([0, 2]));
    }
}
