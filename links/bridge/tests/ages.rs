//! The bridge's latency histogram (`links/bridge/src/ages.rs`) against percentiles computed by
//! brute force from the same samples, over ages from 1 µs to 10 s. The module is compiled
//! into this test on its own: the bridge binary has no test target (it would link Zenoh's
//! tree), and the module depends on nothing of the bridge's.

#[path = "../src/ages.rs"]
mod ages;

use ages::Ages;

/// A small deterministic generator (splitmix64): the bridge has no random-number crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The value at quantile `q` by brute force: the smallest sample with at least a fraction
/// `q` of the samples at or below it (HdrHistogram's definition).
fn brute(sorted: &[u64], q: f64) -> u64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// `got` within three significant digits (and one unit) of `want`.
fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= want * 1e-3 + 1.0
}

/// Records `values` and checks p50, p99, max, the latch's figures and the report's
/// against brute force.
fn check(values: &[u64], what: &str) {
    let mut a = Ages::new();
    for v in values {
        a.record(*v);
    }
    let mut sorted: Vec<u64> = values.iter().map(|v| (*v).max(1)).collect();
    sorted.sort_unstable();
    let max = *sorted.last().unwrap();
    for q in [0.5, 0.9, 0.99, 0.999] {
        let (got, want) = (a.quantile(q) as f64, brute(&sorted, q) as f64);
        assert!(
            close(got, want),
            "{what}: quantile {q}: {got} us against {want} us by brute force"
        );
    }
    assert!(
        close(a.max() as f64, max as f64),
        "{what}: max {} against {max}",
        a.max()
    );
    // the latch's u32 figures are the same, in µs, below u32::MAX
    let [p50, p99, top] = a.latch();
    for (got, want) in [
        (p50, brute(&sorted, 0.5)),
        (p99, brute(&sorted, 0.99)),
        (top, max),
    ] {
        assert!(
            close(f64::from(got), want as f64),
            "{what}: latch {got} against {want}"
        );
    }
    // the report's, in ms
    let r = a.percentiles_ms();
    for (key, want) in [
        ("p50", brute(&sorted, 0.5)),
        ("p99", brute(&sorted, 0.99)),
        ("max", max),
    ] {
        let got = r[key].as_f64().unwrap() * 1000.0;
        assert!(
            close(got, want as f64),
            "{what}: report {key} {got} us against {want}"
        );
    }
    assert_eq!(a.clamped(), 0, "{what}: nothing is clamped");
}

#[test]
fn percentiles_agree_with_brute_force_from_1_us_to_10_s() {
    let mut rng = Rng(29);
    // what a bridge sees: tens of µs on a quiet link, ms under load, seconds across a cut
    // link; narrow and wide spreads, the last one the whole range 1 µs .. 10 s
    let spreads: [(f64, f64); 6] = [
        (1.0, 2.0),
        (1.5, 4.0),
        (3.0, 3.1),
        (0.0, 3.0),
        (4.0, 7.0),
        (0.0, 7.0),
    ];
    for (lo, hi) in spreads {
        let values: Vec<u64> = (0..20_000)
            .map(|_| 10f64.powf(rng.uniform(lo, hi)) as u64)
            .collect();
        check(&values, &format!("10^[{lo}, {hi}) us"));
    }
    // mostly quiet, a few stalls of seconds: the tail must be the stalls
    let mut values: Vec<u64> = (0..10_000)
        .map(|_| 10f64.powf(rng.uniform(1.5, 2.0)) as u64)
        .collect();
    values.extend((0..200).map(|_| 10f64.powf(rng.uniform(6.0, 7.0)) as u64));
    check(&values, "quiet with stalls");
}

#[test]
fn ascending_and_descending_runs_agree_with_brute_force() {
    // ages that grow at every sample grow the range at each record; a run that starts
    // with its largest starts with the whole range
    let up: Vec<u64> = (0..=140)
        .map(|i| 10f64.powf(i as f64 / 20.0) as u64)
        .collect();
    let down: Vec<u64> = up.iter().rev().copied().collect();
    check(&up, "ascending 1 us .. 10 s");
    check(&down, "descending 10 s .. 1 us");
}

#[test]
fn the_range_grows_instead_of_clamping_and_nothing_is_dropped() {
    let mut a = Ages::new();
    assert!(a.is_empty());
    assert_eq!(a.percentiles_ms(), serde_json::Value::Null);
    // a first sample far above the initial range [1, 2]
    a.record(250_000);
    assert!(
        close(a.quantile(0.5) as f64, 250_000.0),
        "{}",
        a.quantile(0.5)
    );
    // under 1 µs reads 1 µs
    let mut z = Ages::new();
    z.record(0);
    assert_eq!(z.quantile(0.5), 1);
    // the largest ages a u64 holds still fit a grown range: recorded, not clamped
    a.record(u64::MAX / 2);
    a.record(u64::MAX);
    assert_eq!(a.clamped(), 0);
    assert!(a.max() >= u64::MAX / 2);
    // the latch saturates at u32::MAX µs
    assert_eq!(a.latch()[2], u32::MAX);
}
