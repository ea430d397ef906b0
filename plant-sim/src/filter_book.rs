//! What the followers' safety filters did (`[safety] filter = "cbf"`), from the bits each
//! command carries ([`wire::msg::CommandMsg::safety`]): how often each follower's input
//! was changed, how often no input could keep its barriers (the fallback), when, and the
//! most barrier rows binding at once. `summary.json` `safety_filter`.

use serde::{Deserialize, Serialize};
use wire::msg::{SAFETY_ACTIVE, SAFETY_FALLBACK, SAFETY_FILTERED};

/// `summary.json` `safety_filter`: absent without a filter.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FilterReport {
    /// per follower (index = id - 1): ticks whose applied input the filter changed
    pub filtered_ticks: Vec<u64>,
    /// per follower: ticks flown on the fallback (no input kept every barrier)
    pub fallback_ticks: Vec<u64>,
    /// the first tick any input was changed or fell back, s
    pub first_t: Option<f64>,
    /// the last one, s
    pub last_t: Option<f64>,
    /// the most barrier rows binding at one follower's input
    pub max_active: u32,
}

/// The book the recorder keeps, tick by tick.
#[derive(Debug, Clone)]
pub struct FilterBook {
    report: FilterReport,
}

impl FilterBook {
    /// A book for followers `1..=n`.
    pub fn new(n: usize) -> Self {
        Self {
            report: FilterReport {
                filtered_ticks: vec![0; n],
                fallback_ticks: vec![0; n],
                ..FilterReport::default()
            },
        }
    }

    /// Folds in tick `t`'s bits, index = agent id (the leader's, 0, is never filtered).
    pub fn observe(&mut self, t: f64, bits: &[u32]) {
        let r = &mut self.report;
        let mut any = false;
        for (i, &b) in bits.iter().enumerate().skip(1) {
            if b & SAFETY_FALLBACK != 0 {
                r.fallback_ticks[i - 1] += 1;
                any = true;
            } else if b & SAFETY_FILTERED != 0 {
                r.filtered_ticks[i - 1] += 1;
                any = true;
            }
            r.max_active = r.max_active.max(b & SAFETY_ACTIVE);
        }
        if any {
            r.first_t.get_or_insert(t);
            r.last_t = Some(t);
        }
    }

    /// The report.
    pub fn report(&self) -> FilterReport {
        self.report.clone()
    }
}

impl FilterReport {
    /// The console's line.
    pub fn line(&self) -> String {
        let filtered: u64 = self.filtered_ticks.iter().sum();
        let fallback: u64 = self.fallback_ticks.iter().sum();
        let who: Vec<String> = (0..self.filtered_ticks.len())
            .filter(|&i| self.filtered_ticks[i] + self.fallback_ticks[i] > 0)
            .map(|i| (i + 1).to_string())
            .collect();
        match (self.first_t, self.last_t) {
            (Some(a), Some(b)) => format!(
                "safety filter: changed {filtered} and fell back on {fallback} follower-ticks, from t = {a:.3} s to {b:.3} s (followers {}), at most {} barriers binding at once",
                who.join(", "),
                self.max_active
            ),
            _ => "safety filter: never changed the law's input".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_book_counts_each_follower_and_the_span() {
        let mut b = FilterBook::new(3);
        b.observe(0.0, &[0, 0, 0, 0]);
        b.observe(0.1, &[0, SAFETY_FILTERED | 2, 0, SAFETY_FALLBACK]);
        b.observe(0.2, &[0, SAFETY_FILTERED | 1, 0, 0]);
        b.observe(0.3, &[0, 0, 0, 0]);
        let r = b.report();
        assert_eq!(r.filtered_ticks, [2, 0, 0]);
        assert_eq!(r.fallback_ticks, [0, 0, 1]);
        assert_eq!(
            (r.first_t, r.last_t, r.max_active),
            (Some(0.1), Some(0.2), 2)
        );
        assert!(r.line().contains("followers 1, 3"), "{}", r.line());
        assert!(FilterBook::new(2).report().line().contains("never"));
    }
}
