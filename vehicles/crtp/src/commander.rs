//! The generic commander (port 7) and the legacy RPYT setpoint (port 3): the setpoints a
//! Crazyflie flies. Encoders as cflib's `Commander`, decoders as the firmware's
//! `crtp_commander_generic.c` and `crtp_commander_rpyt.c`.

use crate::packet::{Packet, Port};
use crate::{CrtpError, Reader};

/// Channel 0 of the generic commander: one typed setpoint a packet.
pub const SETPOINT: u8 = 0;
/// Channel 1: meta commands (the setpoint-stop notice).
pub const META: u8 = 1;

/// `TYPE_STOP`: motors off, the setpoint stream ends.
pub const TYPE_STOP: u8 = 0;
/// `TYPE_FULL_STATE`: position, velocity, acceleration, attitude and rates.
pub const TYPE_FULL_STATE: u8 = 6;
/// `TYPE_POSITION`: a position and a yaw in degrees.
pub const TYPE_POSITION: u8 = 7;
/// The meta command `TYPE_META_COMMAND_NOTIFY_SETPOINT_STOP`.
pub const META_NOTIFY_SETPOINT_STOP: u8 = 0;

/// A full-state setpoint in SI units (m, m/s, m/s^2, rad/s), world frame; the attitude a
/// quaternion `[x, y, z, w]` as cflib takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FullState {
    /// position, m
    pub p: [f64; 3],
    /// velocity, m/s
    pub v: [f64; 3],
    /// acceleration, m/s^2
    pub a: [f64; 3],
    /// attitude `[x, y, z, w]`
    pub q: [f64; 4],
    /// roll, pitch and yaw rates, rad/s
    pub rates: [f64; 3],
}

/// A decoded setpoint packet of the generic commander or the legacy port.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setpoint {
    /// motors off
    Stop,
    /// [`FullState`] as the firmware decodes it (millimetres back to metres, the
    /// attitude decompressed)
    FullState(FullState),
    /// a position and a yaw, degrees
    Position {
        /// m
        p: [f32; 3],
        /// degrees
        yaw_deg: f32,
    },
    /// the setpoint-stop notice: the high-level commander may take over after
    /// `remain_valid_ms`
    NotifySetpointStop {
        /// how long the last setpoint stays valid, ms
        remain_valid_ms: u32,
    },
    /// the legacy attitude setpoint; a thrust of 0 stops the motors
    Rpyt {
        /// degrees
        roll: f32,
        /// degrees
        pitch: f32,
        /// degrees/s
        yaw_rate: f32,
        /// 0 to 65535
        thrust: u16,
    },
    /// a generic-commander type this vehicle does not fly (velocity, hover, ...)
    Other(u8),
}

/// cflib's `int(v * 1000)` into an int16: truncation toward zero, and an error where
/// cflib's `struct.pack('<h')` raises one.
fn milli(what: &'static str, value: f64) -> Result<i16, CrtpError> {
    let m = (value * 1000.0).trunc();
    if !(m.is_finite() && (i16::MIN as f64..=i16::MAX as f64).contains(&m)) {
        return Err(CrtpError::Range {
            what,
            value,
            field: "int16 in thousandths",
        });
    }
    Ok(m as i16)
}

/// cflib's `send_full_state_setpoint`: type 6, then p (mm), v (mm/s), a (mm/s^2) as int16,
/// the compressed attitude as uint32, and the rates (mrad/s) as int16, all little-endian.
pub fn full_state(s: &FullState) -> Result<Packet, CrtpError> {
    let mut d = vec![TYPE_FULL_STATE];
    let groups: [(&'static str, [f64; 3]); 3] = [("p", s.p), ("v", s.v), ("a", s.a)];
    for (what, x) in groups {
        for c in x {
            d.extend_from_slice(&milli(what, c)?.to_le_bytes());
        }
    }
    let q = try_compress_quaternion(s.q).ok_or(CrtpError::Range {
        what: "q",
        value: s.q.iter().map(|c| c * c).sum::<f64>().sqrt(),
        field: "compressed attitude (a quaternion of a length to divide by)",
    })?;
    d.extend_from_slice(&q.to_le_bytes());
    for c in s.rates {
        d.extend_from_slice(&milli("rates", c)?.to_le_bytes());
    }
    Ok(Packet::new(Port::CommanderGeneric, SETPOINT, d))
}

/// cflib's `send_position_setpoint(x, y, z, yaw)`: type 7, four float32 (yaw in degrees).
pub fn position(p: [f32; 3], yaw_deg: f32) -> Packet {
    let mut d = vec![TYPE_POSITION];
    for x in [p[0], p[1], p[2], yaw_deg] {
        d.extend_from_slice(&x.to_le_bytes());
    }
    Packet::new(Port::CommanderGeneric, SETPOINT, d)
}

/// cflib's `send_stop_setpoint`.
pub fn stop() -> Packet {
    Packet::new(Port::CommanderGeneric, SETPOINT, vec![TYPE_STOP])
}

/// cflib's `send_notify_setpoint_stop(remain_valid_milliseconds)`: on the meta channel.
pub fn notify_setpoint_stop(remain_valid_ms: u32) -> Packet {
    let mut d = vec![META_NOTIFY_SETPOINT_STOP];
    d.extend_from_slice(&remain_valid_ms.to_le_bytes());
    Packet::new(Port::CommanderGeneric, META, d)
}

/// The setpoint a packet carries, `Err(Kind)` for a packet of another port or channel.
pub fn decode(p: &Packet) -> Result<Setpoint, CrtpError> {
    if p.is(Port::Commander, 0) {
        let mut r = Reader::new(&p.data, "RPYT setpoint");
        return Ok(Setpoint::Rpyt {
            roll: r.f32()?,
            pitch: r.f32()?,
            yaw_rate: r.f32()?,
            thrust: r.u16()?,
        });
    }
    if p.is(Port::CommanderGeneric, META) {
        let mut r = Reader::new(&p.data, "meta command");
        return match r.u8()? {
            META_NOTIFY_SETPOINT_STOP => Ok(Setpoint::NotifySetpointStop {
                remain_valid_ms: r.u32()?,
            }),
            _ => Err(CrtpError::Kind("setpoint-stop notice")),
        };
    }
    if !p.is(Port::CommanderGeneric, SETPOINT) {
        return Err(CrtpError::Kind("setpoint"));
    }
    let mut r = Reader::new(&p.data, "setpoint");
    Ok(match r.u8()? {
        TYPE_STOP => Setpoint::Stop,
        TYPE_FULL_STATE => {
            let three = |r: &mut Reader<'_>| -> Result<[f64; 3], CrtpError> {
                Ok([
                    f64::from(r.i16()?) / 1000.0,
                    f64::from(r.i16()?) / 1000.0,
                    f64::from(r.i16()?) / 1000.0,
                ])
            };
            let p = three(&mut r)?;
            let v = three(&mut r)?;
            let a = three(&mut r)?;
            let q = decompress_quaternion(r.u32()?);
            let rates = three(&mut r)?;
            Setpoint::FullState(FullState { p, v, a, q, rates })
        }
        TYPE_POSITION => Setpoint::Position {
            p: [r.f32()?, r.f32()?, r.f32()?],
            yaw_deg: r.f32()?,
        },
        other => Setpoint::Other(other),
    })
}

/// cflib's `compress_quaternion` (`cflib/utils/encoding.py`, the firmware's
/// `quatcompress.h`): the largest component's index in the top two bits, the other three
/// as a sign bit and 9 bits of magnitude over 1/sqrt(2), the smallest index first. A
/// quaternion cflib cannot compress (see [`try_compress_quaternion`]) gives 0.
pub fn compress_quaternion(q: [f64; 4]) -> u32 {
    try_compress_quaternion(q).unwrap_or(0)
}

/// [`compress_quaternion`], or `None` where cflib's raises (`int()` of a NaN or an
/// infinity): a quaternion of length 0 (or too short to square), or with a NaN or an
/// infinite component (but for one in the first place, which cflib passes) — which
/// cflib's `send_full_state_setpoint` refuses, and which would otherwise go out as 0 or
/// all ones, a half turn about x or garbage once the firmware decompresses it.
pub fn try_compress_quaternion(q: [f64; 4]) -> Option<u32> {
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    let q = q.map(|c| c / norm);
    let mut largest = 0;
    for i in 1..4 {
        if q[i].abs() > q[largest].abs() {
            largest = i;
        }
    }
    let negate = q[largest] < 0.0;
    // cflib's `1.0 / np.sqrt(2)`, one unit in the last place below FRAC_1_SQRT_2: with
    // that, a magnitude just at a rounding edge would round otherwise than cflib's
    let sqrt1_2 = 1.0 / 2f64.sqrt();
    let mut comp = largest as u32;
    for (i, c) in q.iter().enumerate() {
        if i != largest {
            if !c.is_finite() {
                return None;
            }
            let negbit = u32::from((*c < 0.0) ^ negate);
            let mag = ((((1u32 << 9) - 1) as f64) * (c.abs() / sqrt1_2) + 0.5) as u32;
            comp = (comp << 10) | (negbit << 9) | mag;
        }
    }
    Some(comp)
}

/// The firmware's `quatdecompress`: the three small components back, the largest from
/// the unit norm.
pub fn decompress_quaternion(mut comp: u32) -> [f64; 4] {
    let mask = (1u32 << 9) - 1;
    let largest = (comp >> 30) as usize;
    let mut q = [0.0; 4];
    let mut sum = 0.0;
    for i in (0..4).rev() {
        if i != largest {
            let mag = comp & mask;
            let neg = (comp >> 9) & 1 == 1;
            comp >>= 10;
            let c = std::f64::consts::FRAC_1_SQRT_2 * f64::from(mag) / f64::from(mask);
            q[i] = if neg { -c } else { c };
            sum += q[i] * q[i];
        }
    }
    q[largest] = (1.0 - sum).max(0.0).sqrt();
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_1_SQRT_2;

    fn hex(p: &Packet) -> String {
        p.to_bytes().iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn the_full_state_packet_is_cflibs_and_decodes_to_its_millimetres() {
        // cflib 0.1.34's bytes for these values (its send_full_state_setpoint)
        let s = FullState {
            p: [0.1234, -1.5, 0.3],
            v: [0.01, -0.2, 0.0],
            a: [0.5, -0.25, 9.9e-4],
            q: [0.0, 0.0, 0.0, 1.0],
            rates: [0.0; 3],
        };
        let p = full_state(&s).unwrap();
        assert_eq!(
            hex(&p),
            "7c067b0024fa2c010a0038ff0000f40106ff0000000000c0000000000000"
        );
        match decode(&p).unwrap() {
            Setpoint::FullState(d) => {
                assert_eq!(d.p, [0.123, -1.5, 0.3]);
                assert_eq!(d.a, [0.5, -0.25, 0.0]);
                assert_eq!(d.q, [0.0, 0.0, 0.0, 1.0]);
            }
            other => panic!("{other:?}"),
        }
        let far = FullState {
            p: [33.0, 0.0, 0.0],
            ..s
        };
        assert!(matches!(
            full_state(&far),
            Err(CrtpError::Range { what: "p", .. })
        ));
        let nan = FullState {
            v: [f64::NAN, 0.0, 0.0],
            ..s
        };
        assert!(full_state(&nan).is_err());
    }

    #[test]
    fn the_other_setpoints_are_cflibs() {
        assert_eq!(
            hex(&position([1.0, 2.0, 0.5], 90.0)),
            "7c070000803f000000400000003f0000b442"
        );
        assert_eq!(hex(&stop()), "7c00");
        assert_eq!(hex(&notify_setpoint_stop(100)), "7d0064000000");
        assert_eq!(
            decode(&notify_setpoint_stop(100)).unwrap(),
            Setpoint::NotifySetpointStop {
                remain_valid_ms: 100
            }
        );
        // cflib's close_link sends a zero legacy setpoint
        let close = Packet::from_bytes(&[0x3C, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]).unwrap();
        assert!(matches!(
            decode(&close).unwrap(),
            Setpoint::Rpyt { thrust: 0, .. }
        ));
        let velocity = Packet::from_bytes(&[0x7C, 8, 0, 0, 0, 0]).unwrap();
        assert_eq!(decode(&velocity).unwrap(), Setpoint::Other(8));
    }

    #[test]
    fn quaternions_compress_as_cflib_does_and_come_back() {
        // cflib 0.1.34's compress_quaternion of these
        assert_eq!(compress_quaternion([0.0, 0.0, 0.0, 1.0]), 0xC000_0000);
        assert_eq!(compress_quaternion([0.0, 0.0, 0.0, -1.0]), 0xE008_0200);
        assert_eq!(
            compress_quaternion([0.0, 0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2]),
            0x8000_01FF
        );
        assert_eq!(compress_quaternion([0.1, -0.2, 0.3, 0.9]), 0xC4AA_50DE);
        let q = [0.1, -0.2, 0.3, 0.9];
        let n = q.iter().map(|c: &f64| c * c).sum::<f64>().sqrt();
        let back = decompress_quaternion(compress_quaternion(q));
        for i in 0..4 {
            assert!((back[i] - q[i] / n).abs() < 2e-3, "{back:?}");
        }
    }
}
