//! Percentiles of what the plant times: the wall time of a tick, the age of the data a
//! real-time agent used. Fixed memory whatever the run's length: an HdrHistogram to three
//! significant digits whose range grows with the largest value recorded.
//!
//! Why a type of its own: an auto-resizing `hdrhistogram::Histogram::new(3)` starts with
//! the range [1, 2], and its `saturating_record` clamps to the range it has instead of
//! growing it, so every tick's wall time read 0.002 us. Here the only way in is
//! [`Samples::record`], checked against percentiles computed by brute force.

use hdrhistogram::Histogram;

/// Samples of one quantity, in whole units (ns, us).
#[derive(Debug, Clone)]
pub struct Samples(Histogram<u64>);

impl Default for Samples {
    fn default() -> Self {
        Self::new()
    }
}

impl Samples {
    /// No samples yet; the range grows as values come.
    pub fn new() -> Self {
        Self(Histogram::new(3).expect("3 significant digits is a valid histogram"))
    }

    /// Records `v`, growing the range to hold it. Only a value past what any range can
    /// hold (above 2^63) is clamped to the largest one.
    pub fn record(&mut self, v: u64) {
        if self.0.record(v).is_err() {
            self.0.saturating_record(v);
        }
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The median, the 99th percentile and the largest value, scaled by `unit` (divided
    /// by it: 1e3 turns ns into us); zeros when empty.
    pub fn quantiles(&self, unit: f64) -> (f64, f64, f64) {
        if self.0.is_empty() {
            return (0.0, 0.0, 0.0);
        }
        let q = |f: f64| self.0.value_at_quantile(f) as f64 / unit;
        (q(0.5), q(0.99), self.0.max() as f64 / unit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The value at quantile `q` by brute force: the smallest sample with at least a
    /// fraction `q` of the samples at or below it (HdrHistogram's definition).
    fn brute(sorted: &[u64], q: f64) -> u64 {
        let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
        sorted[rank - 1]
    }

    #[test]
    fn percentiles_agree_with_brute_force_to_three_digits() {
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        // what the plant records: nanoseconds of a tick (us to s), microseconds of an age,
        // narrow and wide spreads, with outliers; the last one set from 1 ns to 10 s
        let spreads: [(f64, f64); 5] =
            [(3.0, 4.0), (4.0, 9.0), (0.0, 6.0), (5.5, 5.6), (0.0, 10.0)];
        for (lo, hi) in spreads {
            let mut s = Samples::new();
            let mut all: Vec<u64> = (0..20_000)
                .map(|_| 10f64.powf(rng.gen_range(lo..hi)) as u64)
                .collect();
            for v in &all {
                s.record(*v);
            }
            all.sort_unstable();
            let (p50, p99, max) = s.quantiles(1.0);
            for (got, q) in [(p50, 0.5), (p99, 0.99)] {
                let want = brute(&all, q) as f64;
                assert!(
                    (got - want).abs() <= want * 1e-3 + 1.0,
                    "10^[{lo}, {hi}): quantile {q}: {got} against {want} by brute force"
                );
            }
            let want = *all.last().unwrap() as f64;
            assert!(
                (max - want).abs() <= want * 1e-3 + 1.0,
                "max {max} against {want}"
            );
            // the unit only scales: ns read as us are the same figures
            let (p50_us, p99_us, max_us) = s.quantiles(1e3);
            for (us, ns) in [(p50_us, p50), (p99_us, p99), (max_us, max)] {
                assert!(
                    (us * 1e3 - ns).abs() <= ns * 1e-12,
                    "{us} us against {ns} ns"
                );
            }
        }
    }

    #[test]
    fn ascending_and_descending_runs_agree_with_brute_force() {
        // a run whose every tick is slower than the last grows the range at each record;
        // one that starts with its slowest starts with the whole range
        let up: Vec<u64> = (0..=100)
            .map(|i| 10f64.powf(i as f64 / 10.0) as u64)
            .collect();
        let down: Vec<u64> = up.iter().rev().copied().collect();
        for values in [up, down] {
            let mut s = Samples::new();
            for v in &values {
                s.record(*v);
            }
            let mut sorted = values.clone();
            sorted.sort_unstable();
            let (p50, p99, max) = s.quantiles(1.0);
            for (got, want) in [
                (p50, brute(&sorted, 0.5)),
                (p99, brute(&sorted, 0.99)),
                (max, *sorted.last().unwrap()),
            ] {
                let want = want as f64;
                assert!(
                    (got - want).abs() <= want * 1e-3 + 1.0,
                    "{got} against {want} by brute force"
                );
            }
        }
    }

    #[test]
    fn a_range_grows_instead_of_clamping() {
        let mut s = Samples::new();
        s.record(250_000); // a 250 us tick, in ns
        let (p50, _, max) = s.quantiles(1e3);
        assert!(
            (p50 - 250.0).abs() < 0.25 && (max - 250.0).abs() < 0.25,
            "{p50} {max}"
        );
        assert_eq!(Samples::new().quantiles(1.0), (0.0, 0.0, 0.0));
    }
}
