//! `run.mcap`: the run as a ROS 2 bag (MCAP, `ros2msg` schemas, CDR messages), which
//! Foxglove and Lichtblick open and `ros2 bag play` replays into RViz. Topics, all in the
//! frame `world`, stamped with simulated time from 0 (what a simulator's `/clock` gives):
//!
//! - `/clock` (`rosgraph_msgs/msg/Clock`)
//! - `/formation/agents` (`geometry_msgs/msg/PoseArray`, index = agent id, 0 = leader:
//!   the agents' positions with the identity orientation, or under `model = "quadrotor"`
//!   their vehicles' positions and attitudes)
//! - `/formation/markers` (`visualization_msgs/msg/MarkerArray`: agents, desired
//!   positions, the graph's edges, labels)
//! - `/formation/agent_<i>/odom` (`nav_msgs/msg/Odometry`: the true state, of the agent
//!   or of its quadrotor; the pose in `world`, the twist in the child frame `agent-<i>`,
//!   the body: a vehicle's `R^T v` and body rates, a double integrator's velocity, whose
//!   frame has the world's axes)
//! - `/formation/agent_<i>/input` (`geometry_msgs/msg/Vector3Stamped`: `sat(u_i)`)
//! - `/formation/agent_<i>/internal` (`std_msgs/msg/Float64MultiArray`, labelled
//!   `error,gamma_hat,alpha,u_cmd_inf`; alpha NaN for the static protocol and the leader)
//! - `/rosout` (`rcl_interfaces/msg/Log`: faults, epochs, refused edits)

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use thiserror::Error;
use wire::telemetry::{EventRecord, Frame, HEALTH_ALIVE};

use crate::ros::*;

/// Why the bag could not be written.
#[derive(Debug, Error)]
pub enum BagError {
    /// The file could not be created.
    #[error("{path}: {source}")]
    Create {
        /// the file
        path: PathBuf,
        /// why
        source: std::io::Error,
    },
    /// The MCAP writer failed (a full disk, most likely).
    #[error("{path}: {source}")]
    Mcap {
        /// the file
        path: PathBuf,
        /// why
        source: mcap::McapError,
    },
    /// A message did not serialise (a bug).
    #[error("CDR encoding: {0}")]
    Cdr(#[from] cdr_encoding::Error),
}

/// The frame every message is in.
pub const FRAME_ID: &str = "world";

/// The colour of agent `i` (0 = leader), the same in the bag and the live view.
pub fn color(i: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 10] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
        [188, 189, 34],
        [127, 127, 127],
        [174, 199, 232],
    ];
    if i == 0 {
        [214, 39, 40]
    } else {
        PALETTE[(i - 1) % PALETTE.len()]
    }
}

fn rgba(c: [u8; 3], a: f32) -> ColorRGBA {
    ColorRGBA {
        r: f32::from(c[0]) / 255.0,
        g: f32::from(c[1]) / 255.0,
        b: f32::from(c[2]) / 255.0,
        a,
    }
}

fn point(p: &[f64]) -> Point {
    Point {
        x: p.first().copied().unwrap_or(0.0),
        y: p.get(1).copied().unwrap_or(0.0),
        z: p.get(2).copied().unwrap_or(0.0),
    }
}

fn quaternion(q: &[f64; 4]) -> Quaternion {
    // the frame's is scalar first, ROS's scalar last
    Quaternion {
        x: q[1],
        y: q[2],
        z: q[3],
        w: q[0],
    }
}

/// Agent `i`'s pose: its vehicle's position and attitude when quadrotors fly, else the
/// agent's position with the identity (a point has no attitude).
fn pose(f: &Frame, i: usize) -> Pose {
    match f.vehicle(i) {
        Some(v) => Pose {
            position: point(&v.p),
            orientation: quaternion(&v.q),
        },
        None => Pose {
            position: point(f.position(i)),
            orientation: Quaternion::default(),
        },
    }
}

/// Agent `i`'s twist in its own frame (`nav_msgs/Odometry`'s twist is in the child
/// frame): a vehicle's body-frame velocity `R^T v` and body rates `w`; a double
/// integrator's velocity (its frame has the world's axes) and no rotation; nothing for a
/// single integrator.
fn twist(f: &Frame, i: usize) -> Twist {
    if let Some(v) = f.vehicle(i) {
        return Twist {
            linear: point(&v.body_velocity()),
            angular: point(&v.w),
        };
    }
    let dim = usize::from(f.header.dim);
    let double = f.header.flags & wire::telemetry::FRAME_DOUBLE_INTEGRATOR != 0;
    let v = if double {
        &f.agents[i].x[dim..2 * dim]
    } else {
        &[][..]
    };
    Twist {
        linear: point(v),
        angular: Vector3::default(),
    }
}

struct Channels {
    clock: u16,
    agents: u16,
    markers: u16,
    rosout: u16,
    odom: Vec<u16>,
    input: Vec<u16>,
    internal: Vec<u16>,
}

/// The bag being written.
pub struct Bag {
    path: PathBuf,
    out: mcap::Writer<BufWriter<File>>,
    ch: Channels,
    seq: u32,
    /// messages written
    pub messages: u64,
}

impl Bag {
    /// Creates `path` for a swarm of `n` followers.
    pub fn create(path: &Path, n: usize) -> Result<Self, BagError> {
        let create = |source| BagError::Create {
            path: path.to_path_buf(),
            source,
        };
        let mcap_err = |source| BagError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(create)?;
        // zstd chunks, rosbag2's own default for MCAP ("zstd_fast" preset aside)
        let mut out = mcap::WriteOptions::new()
            .profile("ros2")
            .library("formation swarm-view")
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let mut ids = BTreeMap::new();
        for (name, text) in schemas() {
            let id = out
                .add_schema(name, "ros2msg", text.as_bytes())
                .map_err(mcap_err)?;
            ids.insert(name, id);
        }
        let no_meta = BTreeMap::new();
        let mut channel = |topic: &str, ty: &str| {
            out.add_channel(ids[ty], topic, "cdr", &no_meta)
                .map_err(mcap_err)
        };
        let clock = channel("/clock", "rosgraph_msgs/msg/Clock")?;
        let agents = channel("/formation/agents", "geometry_msgs/msg/PoseArray")?;
        let markers = channel("/formation/markers", "visualization_msgs/msg/MarkerArray")?;
        let rosout = channel("/rosout", "rcl_interfaces/msg/Log")?;
        let (mut odom, mut input, mut internal) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..=n {
            odom.push(channel(
                &format!("/formation/agent_{i}/odom"),
                "nav_msgs/msg/Odometry",
            )?);
            input.push(channel(
                &format!("/formation/agent_{i}/input"),
                "geometry_msgs/msg/Vector3Stamped",
            )?);
            internal.push(channel(
                &format!("/formation/agent_{i}/internal"),
                "std_msgs/msg/Float64MultiArray",
            )?);
        }
        Ok(Self {
            path: path.to_path_buf(),
            out,
            ch: Channels {
                clock,
                agents,
                markers,
                rosout,
                odom,
                input,
                internal,
            },
            seq: 0,
            messages: 0,
        })
    }

    fn put<T: serde::Serialize>(&mut self, channel: u16, t: Time, msg: &T) -> Result<(), BagError> {
        let data = cdr(msg)?;
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: t.nanos(),
            publish_time: t.nanos(),
        };
        self.seq = self.seq.wrapping_add(1);
        self.messages += 1;
        self.out
            .write_to_known_channel(&header, &data)
            .map_err(|source| BagError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Writes a frame and the events first seen with it.
    pub fn frame(&mut self, f: &Frame, events: &[EventRecord]) -> Result<(), BagError> {
        let stamp = Time::from_secs(f.header.t);
        let header = Header {
            stamp,
            frame_id: FRAME_ID.into(),
        };
        let dim = usize::from(f.header.dim);
        let n = f.agents.len();
        self.put(self.ch.clock, stamp, &Clock { clock: stamp })?;
        let poses = PoseArray {
            header: header.clone(),
            poses: (0..n).map(|i| pose(f, i)).collect(),
        };
        self.put(self.ch.agents, stamp, &poses)?;
        self.put(self.ch.markers, stamp, &markers(f, &header))?;
        for (i, a) in f.agents.iter().enumerate() {
            let odom = Odometry {
                header: header.clone(),
                child_frame_id: wire::member_name(i),
                pose: PoseWithCovariance {
                    pose: pose(f, i),
                    covariance: Covariance::default(),
                },
                twist: TwistWithCovariance {
                    twist: twist(f, i),
                    covariance: Covariance::default(),
                },
            };
            self.put(self.ch.odom[i], stamp, &odom)?;
            let input = Vector3Stamped {
                header: header.clone(),
                vector: point(&a.u[..dim]),
            };
            self.put(self.ch.input[i], stamp, &input)?;
            let u_cmd = a.u_cmd[..dim].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let internal = Float64MultiArray {
                layout: MultiArrayLayout {
                    dim: vec![MultiArrayDimension {
                        label: "error,gamma_hat,alpha,u_cmd_inf".into(),
                        size: 4,
                        stride: 4,
                    }],
                    data_offset: 0,
                },
                data: vec![a.error, a.gamma_hat, a.alpha, u_cmd],
            };
            self.put(self.ch.internal[i], stamp, &internal)?;
        }
        for e in events {
            let t = Time::from_secs(e.t);
            let log = Log {
                stamp: t,
                level: e.level,
                name: "plant-sim".into(),
                msg: e.text(),
                ..Log::default()
            };
            self.put(self.ch.rosout, t.max_with(stamp), &log)?;
        }
        Ok(())
    }

    /// Writes the summary and index: without it readers must scan the whole file.
    pub fn finish(mut self) -> Result<u64, BagError> {
        self.out.finish().map_err(|source| BagError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.messages)
    }
}

impl Time {
    /// The later of two times: an event raised between two frames is logged at the frame
    /// that carried it, so that log times never go backwards in the bag.
    fn max_with(self, other: Time) -> Time {
        if self.nanos() >= other.nanos() {
            self
        } else {
            other
        }
    }
}

/// The formation as markers: agents (grey when dead or silent), desired positions, edges
/// (parent to child), labels.
fn markers(f: &Frame, header: &Header) -> MarkerArray {
    let n = f.agents.len();
    let base = |ns: &str, id: i32, kind: i32, scale: f64| Marker {
        header: header.clone(),
        ns: ns.into(),
        id,
        kind,
        action: 0,
        pose: Pose::default(),
        scale: Point {
            x: scale,
            y: scale,
            z: scale,
        },
        color: rgba([255, 255, 255], 1.0),
        ..Marker::default()
    };
    let mut agents = base("agents", 0, Marker::SPHERE_LIST, 0.15);
    for (i, a) in f.agents.iter().enumerate() {
        agents.points.push(point(f.position(i)));
        let c = if a.health == HEALTH_ALIVE {
            color(i)
        } else {
            [160, 160, 160]
        };
        agents.colors.push(rgba(c, 1.0));
    }
    let mut desired = base("desired", 1, Marker::SPHERE_LIST, 0.08);
    for i in 1..n {
        desired.points.push(point(&f.desired(i)));
        desired.colors.push(rgba(color(i), 0.5));
    }
    let mut edges = base("edges", 2, Marker::LINE_LIST, 0.02);
    edges.color = rgba([90, 90, 90], 0.8);
    for [from, to] in f.edges() {
        edges.points.push(point(f.position(from)));
        edges.points.push(point(f.position(to)));
    }
    let mut out = vec![agents, desired, edges];
    for i in 0..n {
        let mut label = base("labels", i as i32, Marker::TEXT_VIEW_FACING, 0.2);
        label.pose.position = point(f.position(i));
        label.pose.position.z += 0.2;
        label.text = wire::member_name(i);
        label.color = rgba(color(i), 1.0);
        out.push(label);
    }
    MarkerArray { markers: out }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::telemetry::{
        AgentRecord, FrameHeader, VehicleRecord, FRAME_DOUBLE_INTEGRATOR, FRAME_VEHICLES, MAGIC,
        TELEMETRY_LAYOUT,
    };

    fn frame(flags: u16) -> Frame {
        let a = AgentRecord {
            x: [1.0, 2.0, 0.5, -0.5, 0.0, 0.0],
            u: [0.0; 3],
            u_cmd: [0.0; 3],
            gamma_hat: 1.0,
            alpha: f64::NAN,
            offset: [0.0; 3],
            error: 0.0,
            parents: [0; 4],
            health: 0,
            cut_off: 0,
            reserved: [0; 6],
            vehicle: VehicleRecord::ABSENT,
        };
        Frame {
            header: FrameHeader {
                magic: MAGIC,
                layout: TELEMETRY_LAYOUT,
                dim: 2,
                n: 0,
                flags,
                epoch: 0,
                seq: 0,
                tick: 0,
                t: 0.0,
                gamma: 1.0,
                delta: 3.0,
                dropped: 0,
                events_total: 0,
                events: 0,
            },
            agents: vec![a],
            events: Vec::new(),
        }
    }

    #[test]
    fn a_point_agent_has_the_identity_and_its_world_velocity() {
        let f = frame(FRAME_DOUBLE_INTEGRATOR);
        let p = pose(&f, 0);
        assert_eq!(p.orientation, Quaternion::default());
        assert_eq!((p.position.x, p.position.y, p.position.z), (1.0, 2.0, 0.0));
        let t = twist(&f, 0);
        assert_eq!((t.linear.x, t.linear.y, t.linear.z), (0.5, -0.5, 0.0));
        assert_eq!(t.angular, Vector3::default());
    }

    #[test]
    fn a_vehicle_has_its_attitude_its_body_velocity_and_its_body_rates() {
        let mut f = frame(FRAME_DOUBLE_INTEGRATOR | FRAME_VEHICLES);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // yawed by +90 degrees, flying along world x: along body -y
        f.agents[0].vehicle = VehicleRecord {
            p: [1.1, 2.1, 1.0],
            v: [2.0, 0.0, 0.0],
            q: [h, 0.0, 0.0, h],
            w: [0.1, 0.2, 0.3],
            p_ref: [1.0, 2.0, 1.0],
        };
        let p = pose(&f, 0);
        assert_eq!(
            (p.position.x, p.position.y, p.position.z),
            (1.1, 2.1, 1.0),
            "the vehicle's position, not the agent's"
        );
        assert_eq!(
            p.orientation,
            Quaternion {
                x: 0.0,
                y: 0.0,
                z: h,
                w: h
            }
        );
        let t = twist(&f, 0);
        assert!(t.linear.x.abs() < 1e-15 && (t.linear.y + 2.0).abs() < 1e-15);
        assert_eq!((t.angular.x, t.angular.y, t.angular.z), (0.1, 0.2, 0.3));
    }
}
