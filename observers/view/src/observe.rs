//! The observer's loop, apart from any transport: frames arrive as bytes on a channel
//! (filled by a reader thread that only drains the transport), and one writer thread
//! decodes them and hands them to the live view / `run.rrd` ([`Scene`]) and `run.mcap`
//! ([`Bag`]). A frame of another build is refused by name; the first refusal ends the
//! observation with that message, since every later frame would be refused too.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;

use thiserror::Error;
use wire::telemetry::{Frame, FrameError, Reader, FRAME_FINAL};

use crate::scene::Scene;
use bag::{Bag, BagError};

/// Bytes of frames that may wait for the writer before the reader drops new ones: a slow
/// writer (a loaded machine) costs memory up to here, then frames, never the plant's time.
pub const QUEUE_BYTES: usize = 512 << 20;

/// Why the reader stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum End {
    /// the final frame came
    Final,
    /// SIGINT or SIGTERM
    Interrupted,
    /// the plant's process is gone without a final frame (it crashed or was killed)
    PlantGone,
    /// the transport failed
    Failed(String),
}

/// What the reader thread sends the writer.
#[derive(Debug)]
pub enum Msg {
    /// a frame's bytes
    Frame(Vec<u8>),
    /// no more frames
    End(End),
}

/// The reader's end of the queue: sends without ever blocking, dropping (and counting)
/// frames past [`QUEUE_BYTES`].
pub struct Queue {
    tx: Sender<Msg>,
    bytes: Arc<AtomicUsize>,
    /// frames dropped because the writer was too far behind
    pub dropped: u64,
}

/// The writer's end.
pub struct Drain {
    rx: Receiver<Msg>,
    bytes: Arc<AtomicUsize>,
}

/// A queue from a reader thread to the writer.
pub fn queue() -> (Queue, Drain) {
    let (tx, rx) = std::sync::mpsc::channel();
    let bytes = Arc::new(AtomicUsize::new(0));
    (
        Queue {
            tx,
            bytes: bytes.clone(),
            dropped: 0,
        },
        Drain { rx, bytes },
    )
}

impl Queue {
    /// Queues a frame; returns true when it was the final one (the reader may stop).
    pub fn frame(&mut self, bytes: Vec<u8>) -> bool {
        // the final flag sits at a fixed offset of the header: no decode on this thread
        let last = bytes.len() >= 12
            && u16::from_le_bytes([bytes[10], bytes[11]]) & FRAME_FINAL != 0
            && bytes[..4] == wire::telemetry::MAGIC;
        let len = bytes.len();
        if !last && self.bytes.load(Ordering::Relaxed) + len > QUEUE_BYTES {
            self.dropped += 1;
            return false;
        }
        self.bytes.fetch_add(len, Ordering::Relaxed);
        let _ = self.tx.send(Msg::Frame(bytes));
        last
    }

    /// Ends the stream.
    pub fn end(&self, why: End) {
        let _ = self.tx.send(Msg::End(why));
    }
}

/// Why observing failed.
#[derive(Debug, Error)]
pub enum ObserveError {
    /// A frame of another build, or no frame at all.
    #[error("{0}")]
    Frame(#[from] FrameError),
    /// Writing `run.mcap` failed.
    #[error("run.mcap: {0}")]
    Bag(#[from] BagError),
    /// Rerun refused a log call.
    #[error("rerun: {0}")]
    Rerun(String),
}

/// What an observation saw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outcome {
    /// frames written
    pub frames: u64,
    /// frames the plant could not hand over (seq gaps)
    pub missed_frames: u64,
    /// events that scrolled out of every frame this observer got
    pub missed_events: u64,
    /// events written
    pub events: u64,
    /// first and last simulated time written
    pub span: Option<(f64, f64)>,
    /// the plant's count of frames some observer did not get, in the last frame
    pub plant_dropped: u64,
    /// how the stream ended
    pub end: Option<End>,
}

/// Where frames go.
pub struct Writers {
    /// the live view and/or `run.rrd`
    pub scene: Option<Scene>,
    /// `run.mcap`
    pub bag: Option<Bag>,
}

/// Writes every frame of `drain` until the end of the stream; a frame the plant sent
/// twice (the final one repeats a stopped run's last tick) is written once.
pub fn write_all(drain: Drain, writers: &mut Writers) -> Result<Outcome, ObserveError> {
    let mut reader = Reader::default();
    let mut out = Outcome::default();
    let mut last_tick: Option<u64> = None;
    while let Ok(msg) = drain.rx.recv() {
        let bytes = match msg {
            Msg::Frame(b) => b,
            Msg::End(e) => {
                out.end = Some(e);
                break;
            }
        };
        drain.bytes.fetch_sub(bytes.len(), Ordering::Relaxed);
        let frame = Frame::parse(&bytes)?;
        let events = reader.take(&frame);
        out.plant_dropped = frame.header.dropped;
        if last_tick == Some(frame.header.tick) && events.is_empty() {
            continue;
        }
        last_tick = Some(frame.header.tick);
        if let Some(scene) = &mut writers.scene {
            scene
                .frame(&frame, &events)
                .map_err(|e| ObserveError::Rerun(e.to_string()))?;
        }
        if let Some(bag) = &mut writers.bag {
            bag.frame(&frame, &events)?;
        }
        out.frames += 1;
        out.events += events.len() as u64;
        let t = frame.header.t;
        out.span = Some(out.span.map_or((t, t), |(a, _)| (a, t)));
        if frame.header.flags & FRAME_FINAL != 0 {
            out.end = Some(End::Final);
            break;
        }
    }
    out.missed_frames = reader.missed_frames;
    out.missed_events = reader.missed_events;
    Ok(out)
}
