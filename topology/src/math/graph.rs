//! Graph algebra of the communication graph (section 2 of the paper, docs/spec.md
//! "The communication graph").
//!
//! Agents are `0..=N`, agent 0 the leader. `a_ij = 1` when follower `i` receives agent
//! `j` (edge `j -> i`). Everything here is a plain function of the edge list so that the
//! checks of a graph file and the analysis printed by `topology check` share one source.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use num_complex::Complex64;

/// A directed edge `from -> to`: `to` receives `from`'s state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Edge {
    /// the sender `j`
    pub from: usize,
    /// the receiver `i`
    pub to: usize,
}

/// The communication graph of a leader and `n` followers.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    n: usize,
    edges: Vec<Edge>,
}

impl Graph {
    /// A graph of the leader and `n` followers with the given directed edges (deduplicated
    /// and sorted, so that every derived list comes out in increasing agent id).
    pub fn new(n: usize, edges: impl IntoIterator<Item = Edge>) -> Self {
        let mut edges: Vec<Edge> = edges.into_iter().collect();
        edges.sort();
        edges.dedup();
        Self { n, edges }
    }

    /// Number of followers `N`.
    pub fn followers(&self) -> usize {
        self.n
    }

    /// The directed edges, sorted.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// `N_i`: the agents `i` receives, in increasing id (the order every sum runs in).
    pub fn in_neighbours(&self, i: usize) -> Vec<usize> {
        self.edges
            .iter()
            .filter(|e| e.to == i)
            .map(|e| e.from)
            .collect()
    }

    /// The agents that receive `j`, in increasing id.
    pub fn children(&self, j: usize) -> Vec<usize> {
        let mut c: Vec<usize> = self
            .edges
            .iter()
            .filter(|e| e.from == j)
            .map(|e| e.to)
            .collect();
        c.sort();
        c
    }

    /// Adjacency `[a_ij]` of all `N + 1` agents.
    pub fn adjacency(&self) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(self.n + 1, self.n + 1);
        for e in &self.edges {
            a[(e.to, e.from)] = 1.0;
        }
        a
    }

    /// Laplacian `L = diag(row sums) - [a_ij]` of all agents.
    pub fn laplacian(&self) -> DMatrix<f64> {
        let a = self.adjacency();
        let mut l = -a.clone();
        for i in 0..=self.n {
            l[(i, i)] += a.row(i).sum();
        }
        l
    }

    /// `L1`, the follower block of `L = [[0, 0], [L2, L1]]`.
    pub fn l1(&self) -> DMatrix<f64> {
        self.laplacian().view((1, 1), (self.n, self.n)).into_owned()
    }

    /// `L2`, the followers' column on the leader.
    pub fn l2(&self) -> DVector<f64> {
        self.laplacian()
            .view((1, 0), (self.n, 1))
            .column(0)
            .into_owned()
    }

    /// Followers that no path from the leader reaches (Assumptions 3 and 4 need none).
    pub fn unreachable_followers(&self) -> Vec<usize> {
        let mut seen = vec![false; self.n + 1];
        seen[0] = true;
        let mut stack = vec![0usize];
        while let Some(j) = stack.pop() {
            for e in self.edges.iter().filter(|e| e.from == j) {
                if e.to <= self.n && !seen[e.to] {
                    seen[e.to] = true;
                    stack.push(e.to);
                }
            }
        }
        (1..=self.n).filter(|&i| !seen[i]).collect()
    }

    /// Follower-to-follower edges whose reverse is missing (Assumption 3 wants none).
    pub fn one_way_follower_edges(&self) -> Vec<Edge> {
        self.edges
            .iter()
            .filter(|e| e.from != 0)
            .filter(|e| {
                !self.edges.contains(&Edge {
                    from: e.to,
                    to: e.from,
                })
            })
            .copied()
            .collect()
    }

    /// True when the follower-follower edges are all undirected (Assumption 3).
    pub fn followers_undirected(&self) -> bool {
        self.one_way_follower_edges().is_empty()
    }

    /// Eigenvalues of `L1`, sorted by real part. Real for an undirected follower graph;
    /// under Assumption 4 all have positive real part (Lemma 2).
    pub fn l1_eigenvalues(&self) -> Vec<Complex64> {
        let l1 = self.l1();
        let mut ev: Vec<Complex64> = if self.followers_undirected() {
            SymmetricEigen::new(l1)
                .eigenvalues
                .iter()
                .map(|&x| Complex64::new(x, 0.0))
                .collect()
        } else {
            super::riccati::eigenvalues(&l1).unwrap_or_default()
        };
        ev.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        ev
    }

    /// `lambda_min(L1)` for an undirected follower graph (None for a directed one, where
    /// the static protocol's bound does not apply).
    pub fn lambda_min_l1(&self) -> Option<f64> {
        if !self.followers_undirected() || self.n == 0 {
            return None;
        }
        self.l1_eigenvalues().first().map(|l| l.re)
    }

    /// The smallest admissible `mu2 = 1 / (2 lambda_min(L1))` of Theorem 1 ("auto").
    pub fn mu2_auto(&self) -> Option<f64> {
        self.lambda_min_l1()
            .filter(|&l| l > 0.0)
            .map(|l| 1.0 / (2.0 * l))
    }

    /// Lemma 2's `D = diag(d_i) > 0` with `D L1 + L1^T D > 0`, for analysis of the adaptive
    /// protocol. For a nonsingular M-matrix `L1` (Assumption 4), `d = L1^{-T} 1` is positive
    /// and works (Qu 2009, Lemma 4.25). Returns `(d, lambda_min(D L1 + L1^T D))`, or None
    /// when `L1` is singular (some follower unreachable).
    pub fn lemma2_d(&self) -> Option<(DVector<f64>, f64)> {
        let l1 = self.l1();
        let ones = DVector::from_element(self.n, 1.0);
        let d = l1.transpose().lu().solve(&ones)?;
        let dm = DMatrix::from_diagonal(&d);
        let lbar = &dm * &l1 + l1.transpose() * &dm;
        let min = SymmetricEigen::new(lbar)
            .eigenvalues
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        Some((d, min))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(from: usize, to: usize) -> Edge {
        Edge { from, to }
    }

    fn paper_static() -> Graph {
        // 0 -> 1, 1 -- 2, 1 -- 3, 2 -- 4
        Graph::new(
            4,
            [
                e(0, 1),
                e(1, 2),
                e(2, 1),
                e(1, 3),
                e(3, 1),
                e(2, 4),
                e(4, 2),
            ],
        )
    }

    fn paper_adaptive() -> Graph {
        Graph::new(4, [e(0, 1), e(1, 2), e(2, 3), e(1, 4), e(2, 4)])
    }

    #[test]
    fn paper_static_l1_matches_spec() {
        let g = paper_static();
        let expect = DMatrix::from_row_slice(
            4,
            4,
            &[
                3., -1., -1., 0., -1., 2., 0., -1., -1., 0., 1., 0., 0., -1., 0., 1.,
            ],
        );
        assert_eq!(g.l1(), expect);
        assert_eq!(g.l2(), DVector::from_vec(vec![-1., 0., 0., 0.]));
        assert!(g.followers_undirected());
        let lmin = g.lambda_min_l1().unwrap();
        // check against the characteristic polynomial: det(L1 - l I) = 0
        let det = (g.l1() - DMatrix::identity(4, 4) * lmin).determinant();
        assert!(det.abs() < 1e-9);
        assert!(lmin > 0.0 && lmin < 1.0);
        assert!((g.mu2_auto().unwrap() - 1.0 / (2.0 * lmin)).abs() < 1e-15);
    }

    #[test]
    fn paper_adaptive_l1_matches_spec_and_lemma2() {
        let g = paper_adaptive();
        let expect = DMatrix::from_row_slice(
            4,
            4,
            &[
                1., 0., 0., 0., -1., 1., 0., 0., 0., -1., 1., 0., -1., -1., 0., 2.,
            ],
        );
        assert_eq!(g.l1(), expect);
        assert!(!g.followers_undirected());
        assert_eq!(g.lambda_min_l1(), None);
        // triangular: eigenvalues are the diagonal
        let ev: Vec<f64> = g.l1_eigenvalues().iter().map(|l| l.re).collect();
        assert_eq!(ev.len(), 4);
        for (got, want) in ev.iter().zip([1.0, 1.0, 1.0, 2.0]) {
            assert!((got - want).abs() < 1e-6, "{ev:?}");
        }
        let (d, min) = g.lemma2_d().unwrap();
        assert!(d.iter().all(|&x| x > 0.0));
        assert!(min > 0.0);
    }

    #[test]
    fn reachability_and_neighbours() {
        let g = Graph::new(3, [e(0, 1), e(1, 2)]);
        assert_eq!(g.unreachable_followers(), vec![3]);
        assert_eq!(g.in_neighbours(2), vec![1]);
        assert_eq!(g.children(1), vec![2]);
        assert!(g.lemma2_d().is_none());
        let g = paper_static();
        assert!(g.unreachable_followers().is_empty());
        assert_eq!(g.in_neighbours(1), vec![0, 2, 3]);
        assert_eq!(g.children(2), vec![1, 4]);
    }
}
