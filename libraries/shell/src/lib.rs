//! The shell every swarm process shares, whatever it flies: logging, which CPU it runs
//! on ([`placement`]), what a real-time process asks of the kernel ([`realtime`]), the
//! command-line durations, and the start-up of a member process ([`member`]: claim the
//! node, open the host's link, run the protocol). The process binaries (`agent`, `leader`,
//! `plant-sim`, `vehicle-plant`, `swarm-bridge`, `swarm-view`) are thin `main`s over it, so
//! that the link crate stays a link and every process starts the same way. The panic hook
//! and exit codes every binary shares, `topology`'s own included, are `topology::process`.

#![warn(missing_docs)]

pub mod member;
pub mod placement;
pub mod realtime;

use std::path::Path;
use std::time::Duration;

/// Sets up `tracing` for a process: to `log` when given (no colours), else to stderr.
/// `RUST_LOG` filters as usual; the default is `info`.
pub fn init_logging(log: Option<&Path>) -> std::io::Result<()> {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    match log {
        Some(path) => {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)?;
            builder
                .with_ansi(false)
                .with_writer(std::sync::Mutex::new(file))
                .init();
        }
        None => builder.with_writer(std::io::stderr).init(),
    }
    Ok(())
}

/// The longest wait a command line may ask for: a week (`scripts/swarm.sh` gives the
/// members twice the plant's wait). Longer is a typo (`1e20`), and `Duration` cannot hold
/// every `f64` anyway.
pub const MAX_WAIT_S: f64 = 604_800.0;

/// A wait in seconds from the command line (`--startup-timeout 30`): finite, not negative,
/// at most [`MAX_WAIT_S`], as a `Duration`. A clap value parser, so that a bad value is a
/// usage error that names the flag.
pub fn startup_timeout(s: &str) -> Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && (0.0..=MAX_WAIT_S).contains(&x) => Ok(Duration::from_secs_f64(x)),
        _ => Err(format!(
            "{s:?} is no wait: give seconds from 0 to {MAX_WAIT_S} (a week), such as 30"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_is_finite_seconds_up_to_a_week() {
        assert_eq!(startup_timeout("30"), Ok(Duration::from_secs(30)));
        assert_eq!(startup_timeout("0"), Ok(Duration::ZERO));
        for bad in ["inf", "1e20", "-1", "NaN", "x", "604800.5"] {
            assert!(startup_timeout(bad).is_err(), "{bad}");
        }
    }
}
