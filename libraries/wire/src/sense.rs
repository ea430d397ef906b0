//! Proximity sensing: what an agent's own sensors (or a motion-capture system) would tell
//! it of the vehicles near it, made by the plant, the one process that knows where every
//! vehicle is. Each agent gets the vehicles within its sensing radius, nearest first, and
//! nothing of the others: the list travels with the agent's own state ([`crate::StateMsg`]),
//! never between agents.

use crate::msg::{Sensed, SensedVehicle, MAX_INPUT, MAX_SENSED};

/// The sensing of one swarm: its radius and a scratch list reused every tick.
#[derive(Debug, Clone)]
pub struct Proximity {
    radius_sq: f64,
    near: Vec<(f64, usize)>,
}

impl Proximity {
    /// Sensing out to `radius` m (`[safety] sensing_radius`).
    pub fn new(radius: f64) -> Self {
        Self {
            radius_sq: radius * radius,
            near: Vec::new(),
        }
    }

    /// Agent `i`'s list from every vehicle's position `p` and velocity `v` (index =
    /// agent id, unused axes 0): the vehicles `j != i` no farther than the radius, nearest
    /// first, ties by id, at most [`MAX_SENSED`]. A vehicle whose distance is not a number
    /// (one that diverged) is not sensed.
    pub fn sense(&mut self, i: usize, p: &[[f64; MAX_INPUT]], v: &[[f64; MAX_INPUT]]) -> Sensed {
        self.near.clear();
        for (j, pj) in p.iter().enumerate() {
            if j == i {
                continue;
            }
            let d2: f64 = (0..MAX_INPUT).map(|a| (pj[a] - p[i][a]).powi(2)).sum();
            if d2 <= self.radius_sq {
                self.near.push((d2, j));
            }
        }
        self.near
            .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut out: Sensed = bytemuck::Zeroable::zeroed();
        for (slot, &(_, j)) in out.near.iter_mut().zip(self.near.iter().take(MAX_SENSED)) {
            *slot = SensedVehicle {
                id: j as u32,
                reserved: 0,
                dp: std::array::from_fn(|a| p[j][a] - p[i][a]),
                dv: std::array::from_fn(|a| v[j][a] - v[i][a]),
            };
        }
        out.count = self.near.len().min(MAX_SENSED) as u32;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_within_the_radius_nearest_first_and_no_one_else() {
        // agent 0 at the origin; 1 at 1 m, 2 at 0.5 m, 3 at exactly 1.5 m, 4 at 1.6 m
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, -0.5, 0.0],
            [0.0, 0.0, 1.5],
            [1.6, 0.0, 0.0],
        ];
        let v = [[0.0; 3], [1.0, 2.0, 3.0], [0.0; 3], [0.0; 3], [0.0; 3]];
        let s = Proximity::new(1.5).sense(0, &p, &v);
        let ids: Vec<u32> = s.vehicles().iter().map(|n| n.id).collect();
        assert_eq!(ids, [2, 1, 3]);
        assert_eq!(s.vehicles()[1].dp, [1.0, 0.0, 0.0]);
        assert_eq!(s.vehicles()[1].dv, [1.0, 2.0, 3.0]);
        // from 1's seat the others are relative to it: 4 at 0.6 m first, then the leader
        let s1 = Proximity::new(1.5).sense(1, &p, &v);
        let ids: Vec<u32> = s1.vehicles().iter().map(|n| n.id).collect();
        assert_eq!(ids, [4, 0, 2]);
        assert_eq!(s1.vehicles()[1].dp, [-1.0, 0.0, 0.0]);
        assert_eq!(s1.vehicles()[1].dv, [-1.0, -2.0, -3.0]);
    }

    #[test]
    fn a_crowd_gives_the_nearest_max_sensed_ties_by_id_and_nan_is_unseen() {
        // twelve vehicles on a circle of 1 m around agent 0, one of them diverged
        let mut p = vec![[0.0; 3]];
        for k in 0..12 {
            let a = k as f64 * std::f64::consts::TAU / 12.0;
            p.push([a.cos(), a.sin(), 0.0]);
        }
        p[5] = [f64::NAN, 0.0, 0.0];
        let v = vec![[0.0; 3]; p.len()];
        let s = Proximity::new(2.0).sense(0, &p, &v);
        assert_eq!(s.count as usize, MAX_SENSED);
        // the distances differ in their last bits; every one is sensed but 5
        assert!(s.vehicles().iter().all(|n| n.id != 5 && n.id != 0));
        let d: Vec<f64> = s
            .vehicles()
            .iter()
            .map(|n| n.dp.iter().map(|x| x * x).sum::<f64>())
            .collect();
        assert!(d.windows(2).all(|w| w[0] <= w[1]), "{d:?}");
        // exact ties go by id
        let p = [[0.0; 3], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let s = Proximity::new(2.0).sense(0, &p, &[[0.0; 3]; 4]);
        let ids: Vec<u32> = s.vehicles().iter().map(|n| n.id).collect();
        assert_eq!(ids, [1, 2, 3]);
    }

    #[test]
    fn a_forged_count_reads_as_nothing_sensed() {
        let mut s: Sensed = bytemuck::Zeroable::zeroed();
        s.count = 1000;
        assert!(s.vehicles().is_empty());
    }
}
