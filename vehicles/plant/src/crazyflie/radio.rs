//! Crazyflies by Crazyradio (`radio://`) and USB (`usb://`), through Bitcraze's own
//! `crazyflie-link`: one link context for the whole process (several vehicles share a
//! radio, which `crazyflie-link` multiplexes), on one thread running a tokio runtime, and
//! per vehicle a [`RadioPort`] that the rest of the link uses as it uses a UDP socket:
//! packets in, packets out, without async code anywhere else.
//!
//! `usb://N` with a small decimal `N` is the N-th Crazyflie on USB, as cflib counts them
//! (in the order `crazyflie-link` scans them); anything else after `usb://` is a serial,
//! as `crazyflie-link` names a device.
//!
//! A link that `crazyflie-link` closes (a radio that got no acknowledgement within its
//! timeout of a second, a USB cable pulled) is opened again every [`REOPEN`] for as long
//! as its vehicle's port is held: meanwhile nothing comes from it, which the sequence sees
//! as a silent link, and once it is back the sequence makes its log blocks again.
//!
//! The way out is bounded: at most [`QUEUE`] packets wait for the link; more are dropped
//! (a setpoint is superseded by the next one, and the sequence sends again what goes
//! unanswered), so that what a vehicle gets never lags behind a radio that cannot keep up.

use std::sync::mpsc;
use std::sync::OnceLock;
use std::time::Duration;

use crtp::Packet;

/// How often a link that `crazyflie-link` closed is opened again.
pub const REOPEN: Duration = Duration::from_millis(500);
/// The most packets that wait for a vehicle's link.
pub const QUEUE: usize = 32;

/// One vehicle's end of its radio or USB link.
pub struct RadioPort {
    out: tokio::sync::mpsc::Sender<Packet>,
    incoming: mpsc::Receiver<Packet>,
}

impl RadioPort {
    /// Queues `p` for the vehicle; `false` when the queue is full or the link is gone.
    pub fn send(&self, p: &Packet) -> bool {
        self.out.try_send(p.clone()).is_ok()
    }

    /// The next packet from the vehicle, waiting at most `timeout`; `None` after the
    /// timeout (a link that has ended waits the timeout too: no busy loop).
    pub fn recv(&self, timeout: Duration) -> Option<Packet> {
        match self.incoming.recv_timeout(timeout) {
            Ok(p) => Some(p),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                std::thread::sleep(timeout);
                None
            }
        }
    }

    /// A sender for other threads (the streaming thread).
    pub fn sender(&self) -> RadioSender {
        RadioSender(self.out.clone())
    }
}

/// Another thread's way to send on a [`RadioPort`].
#[derive(Clone)]
pub struct RadioSender(tokio::sync::mpsc::Sender<Packet>);

impl RadioSender {
    /// Queues `p` for the vehicle; `false` when the queue is full or the link is gone.
    pub fn send(&self, p: &Packet) -> bool {
        self.0.try_send(p.clone()).is_ok()
    }
}

/// An open request to the hub: the URI and where the answer goes.
type Request = (String, mpsc::Sender<Result<RadioPort, String>>);

/// The hub's request queue, started with the first radio or USB vehicle.
static HUB: OnceLock<Result<tokio::sync::mpsc::UnboundedSender<Request>, String>> = OnceLock::new();

/// Starts the hub's thread and runtime (once).
fn hub() -> Result<&'static tokio::sync::mpsc::UnboundedSender<Request>, String> {
    HUB.get_or_init(|| {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<Request>();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .map_err(|e| format!("cannot start the radio's runtime: {e}"))?;
        std::thread::Builder::new()
            .name("cf-radio".into())
            .spawn(move || {
                rt.block_on(async move {
                    let ctx = std::sync::Arc::new(crazyflie_link::LinkContext::new());
                    while let Some((uri, answer)) = rx.recv().await {
                        tokio::spawn(serve(ctx.clone(), uri, answer));
                    }
                });
            })
            .map_err(|e| format!("cannot start the radio's thread: {e}"))?;
        Ok(tx)
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// The Crazyradio's USB ids (Bitcraze's Crazyradio PA and 2.0).
const CRAZYRADIO: (u16, u16) = (0x1915, 0x7777);
/// A Crazyflie's own USB ids.
const CRAZYFLIE_USB: (u16, u16) = (0x0483, 0x5740);

/// What must be on the USB bus for `uri`, looked at before `crazyflie-link` is asked:
/// its libraries panic where USB cannot be started at all (no `/dev/bus/usb`), and a
/// panic ends this process, so that case, and a missing dongle, are errors here.
fn precheck(uri: &str) -> Result<(), String> {
    use rusb::UsbContext;
    let ctx = rusb::Context::new().map_err(|e| {
        format!("USB cannot be used on this machine (libusb: {e}): a Crazyradio or a USB Crazyflie needs /dev/bus/usb (in a container, pass the device through)")
    })?;
    let devices = ctx
        .devices()
        .map_err(|e| format!("cannot list the USB devices (libusb: {e})"))?;
    let count = |(vid, pid): (u16, u16)| {
        devices
            .iter()
            .filter(|d| {
                d.device_descriptor()
                    .is_ok_and(|dd| dd.vendor_id() == vid && dd.product_id() == pid)
            })
            .count()
    };
    if let Some(rest) = uri.strip_prefix("radio://") {
        let n: usize = rest
            .split('/')
            .next()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        let found = count(CRAZYRADIO);
        if n >= found {
            return Err(format!("Crazyradio {n} is not plugged in ({found} found): is a Crazyradio plugged in, and may this user open it (udev rules: docs/crazyflie.md \"Deploying real Crazyflies\")?"));
        }
    } else if uri.starts_with("usb://") && count(CRAZYFLIE_USB) == 0 {
        return Err(
            "no Crazyflie on USB: is it plugged in and on, and may this user open it?".into(),
        );
    }
    Ok(())
}

/// Opens `uri` on the process's radio hub, waiting at most `timeout` for the link; the
/// error says why, in `crazyflie-link`'s words where it refused.
pub fn open(uri: &str, timeout: Duration) -> Result<RadioPort, String> {
    precheck(uri)?;
    let (answer, result) = mpsc::channel();
    hub()?
        .send((uri.to_string(), answer))
        .map_err(|_| "the radio's thread has stopped".to_string())?;
    result
        .recv_timeout(timeout)
        .map_err(|_| format!("no link within {:.1} s", timeout.as_secs_f64()))?
}

/// The URI `crazyflie-link` opens for `uri`: a `usb://N` index becomes the N-th scanned
/// USB Crazyflie's serial.
async fn resolve(ctx: &crazyflie_link::LinkContext, uri: &str) -> Result<String, String> {
    let Some(rest) = uri.strip_prefix("usb://") else {
        return Ok(uri.to_string());
    };
    let Ok(n) = rest.parse::<usize>() else {
        return Ok(uri.to_string());
    };
    if rest.len() > 2 {
        return Ok(uri.to_string());
    }
    let found = ctx
        .scan([0xE7; 5])
        .await
        .map_err(|e| format!("cannot scan for Crazyflies on USB: {e}"))?;
    let usb: Vec<String> = found
        .into_iter()
        .filter(|u| u.starts_with("usb://"))
        .collect();
    usb.get(n).cloned().ok_or_else(|| {
        format!(
            "usb://{n}: {} Crazyflie(s) on USB{}",
            usb.len(),
            if usb.is_empty() {
                String::new()
            } else {
                format!(" ({})", usb.join(", "))
            }
        )
    })
}

/// Opens `uri` (a `usb://N` index resolved) in `crazyflie-link`'s words.
async fn open_link(
    ctx: &crazyflie_link::LinkContext,
    uri: &str,
) -> Result<crazyflie_link::Connection, String> {
    let u = resolve(ctx, uri).await?;
    ctx.open_link(&u).await.map_err(|e| match e {
        crazyflie_link::Error::CrazyradioError(_) | crazyflie_link::Error::USBSubsystemError(_) => {
            format!("{e} (is a Crazyradio plugged in, and may this user open it? udev rules: docs/crazyflie.md \"Deploying real Crazyflies\")")
        }
        e => e.to_string(),
    })
}

/// Packets both ways on `conn` until either end closes; `true` when the vehicle's port
/// was dropped (the run is over), `false` when the link closed.
async fn pump(
    conn: &crazyflie_link::Connection,
    out_rx: &mut tokio::sync::mpsc::Receiver<Packet>,
    in_tx: &mpsc::Sender<Packet>,
) -> bool {
    loop {
        tokio::select! {
            p = out_rx.recv() => match p {
                Some(p) => {
                    let q = crazyflie_link::Packet::new(p.port, p.channel, p.data);
                    if conn.send_packet(q).await.is_err() {
                        return false;
                    }
                }
                None => return true,
            },
            r = conn.recv_packet() => match r {
                Ok(q) => {
                    let p = Packet { port: q.get_port(), channel: q.get_channel(), data: q.get_data().clone() };
                    if in_tx.send(p).is_err() {
                        return true;
                    }
                }
                Err(_) => return false,
            },
        }
    }
}

/// One vehicle's link: opened, then packets both ways, opened again after each close,
/// until the vehicle's port is dropped.
async fn serve(
    ctx: std::sync::Arc<crazyflie_link::LinkContext>,
    uri: String,
    answer: mpsc::Sender<Result<RadioPort, String>>,
) {
    let mut conn = match open_link(&ctx, &uri).await {
        Ok(c) => c,
        Err(e) => {
            let _ = answer.send(Err(e));
            return;
        }
    };
    let (out, mut out_rx) = tokio::sync::mpsc::channel::<Packet>(QUEUE);
    let (in_tx, incoming) = mpsc::channel();
    if answer.send(Ok(RadioPort { out, incoming })).is_err() {
        return;
    }
    loop {
        let done = pump(&conn, &mut out_rx, &in_tx).await;
        conn.close().await;
        if done {
            return;
        }
        tracing::warn!(
            "{uri}: the link closed (no acknowledgement within its timeout); opening it again"
        );
        conn = loop {
            tokio::time::sleep(REOPEN).await;
            // the run may have ended meanwhile; what was queued for a closed link is stale
            while out_rx.try_recv().is_ok() {}
            if out_rx.is_closed() {
                return;
            }
            if let Ok(c) = open_link(&ctx, &uri).await {
                tracing::info!("{uri}: the link is open again");
                break c;
            }
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A radio index and a USB index no machine has (this one has no USB at all; a
    /// ground station has a Crazyradio 0): a clear error with what to look at, at once,
    /// and no panic from the USB libraries (which would end vehicle-plant).
    #[test]
    fn a_missing_radio_is_a_clear_error_at_once() {
        for uri in ["radio://9/80/2M/E7E7E7E701", "usb://99"] {
            let t = std::time::Instant::now();
            match open(uri, Duration::from_secs(10)) {
                Err(e) => assert!(
                    e.contains("USB cannot be used on this machine")
                        || e.contains("Crazyradio 9 is not plugged in")
                        || e.contains("no Crazyflie on USB")
                        || e.contains("usb://99: "),
                    "{uri}: {e}"
                ),
                Ok(_) => panic!("{uri}: opened a link that cannot exist"),
            }
            assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
        }
    }
}
