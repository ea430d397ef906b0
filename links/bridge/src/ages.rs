//! The age of another host's data on arrival here, in µs: the bridge's one latency
//! histogram per source host, for its report (`remote_age_ms`) and this host's latch
//! (`set_host_age`). Fixed memory whatever the run's length: an HdrHistogram to three
//! significant digits whose range grows with the largest age recorded.
//!
//! Why a type of its own: every sample comes in through [`Ages::record`], which never
//! drops one, and its percentiles are checked against brute force over ages from 1 µs to
//! 10 s (`links/bridge/tests/ages.rs`, which compiles this file on its own: the bridge binary
//! has no test target of its own, it would link Zenoh's tree).

use hdrhistogram::Histogram;

/// The ages of one source host's samples, µs.
#[derive(Debug, Clone)]
pub struct Ages {
    hist: Histogram<u64>,
    /// samples recorded clamped to the histogram's largest value (see [`Ages::record`])
    clamped: u64,
}

impl Default for Ages {
    fn default() -> Self {
        Self::new()
    }
}

impl Ages {
    /// No samples yet; the range grows as they come.
    pub fn new() -> Self {
        Self {
            hist: Histogram::new(3).expect("3 significant digits is a valid histogram"),
            clamped: 0,
        }
    }

    /// Records an age of `us` µs (under 1 µs as 1: the histogram's lowest value, finer
    /// than two hosts' clocks agree anyway).
    ///
    /// The histogram is auto-resizing: `record` grows its range to hold the value, and
    /// fails only when the range cannot grow (its counts would not fit a `usize` length;
    /// with hdrhistogram 7.5 on a 64-bit machine not even `u64::MAX` does that). Such a
    /// sample is still recorded, clamped to the largest value the range holds, and
    /// counted ([`Ages::clamped`]): the sample count and every percentile below it stay
    /// right, and the bridge says how many there were. `saturating_record` alone would
    /// not do: it clamps to the range the histogram has now instead of growing it, and the
    /// range starts at [1, 2], so every age would read 2 µs.
    pub fn record(&mut self, us: u64) {
        let us = us.max(1);
        if self.hist.record(us).is_err() {
            self.hist.saturating_record(us);
            self.clamped += 1;
        }
    }

    /// Whether no age was recorded.
    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    /// Ages recorded clamped to the histogram's range (0 unless the range could not grow).
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    /// The age at quantile `q` (0..=1), µs: the smallest recorded age with at least a
    /// fraction `q` of the ages at or below it, to three significant digits.
    pub fn quantile(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q)
    }

    /// The largest age recorded, µs (to three significant digits).
    pub fn max(&self) -> u64 {
        self.hist.max()
    }

    /// p50, p99 and the largest age in µs as the latch holds them (`u32`, saturating at
    /// `u32::MAX`, about 71 minutes).
    pub fn latch(&self) -> [u32; 3] {
        let us = |v: u64| v.min(u64::from(u32::MAX)) as u32;
        [
            us(self.quantile(0.5)),
            us(self.quantile(0.99)),
            us(self.max()),
        ]
    }

    /// The report's figures: p50, p99 and max in ms, `null` when no age was recorded.
    pub fn percentiles_ms(&self) -> serde_json::Value {
        if self.is_empty() {
            return serde_json::Value::Null;
        }
        let ms = |us: u64| us as f64 / 1000.0;
        serde_json::json!({
            "p50": ms(self.quantile(0.5)),
            "p99": ms(self.quantile(0.99)),
            "max": ms(self.max()),
        })
    }
}
