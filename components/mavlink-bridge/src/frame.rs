//! MAVLink framing, checked by us so that every bad packet is counted.
//!
//! The `mavlink` crate's readers skip frames with a bad checksum or an unknown message
//! id without saying so; a bridge must count them (a wrong dialect or a noisy radio
//! shows up there first). [`FrameParser`] takes bytes as they arrive (a UDP datagram,
//! or any chunk of a TCP or serial stream), finds MAVLink 1 and 2 frames, checks each
//! checksum with the ardupilotmega dialect's CRC extra, and decodes the payload with
//! the `mavlink` crate. Encoding is the crate's (`write_v2_msg`).

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

/// Longest MAVLink 2 frame: 10 header bytes, 255 payload, 2 checksum, 13 signature.
pub const MAX_FRAME_BYTES: usize = 280;
/// Bytes kept while waiting for the rest of a frame (a stream's partial frame).
pub const BUFFER_BYTES: usize = 4 * MAX_FRAME_BYTES;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const SIGNED_FLAG: u8 = 0x01;

/// What the parser has refused so far, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Frames decoded.
    pub frames: u64,
    /// Frames whose checksum did not match (corrupt, or a different dialect's CRC extra).
    pub bad_checksum: u64,
    /// Frames with a message id the ardupilotmega dialect does not define.
    pub unknown_message: u64,
    /// The last unknown message id seen.
    pub last_unknown_id: Option<u32>,
    /// MAVLink 1 frames (this bridge speaks MAVLink 2; they are decoded all the same).
    pub v1_frames: u64,
    /// Frames whose payload the dialect refused (bad enum value, wrong length).
    pub bad_payload: u64,
    /// Bytes outside any frame (noise, another protocol on the link).
    pub garbage_bytes: u64,
}

impl FrameCounts {
    /// Packets refused, all reasons.
    pub fn refused(&self) -> u64 {
        self.bad_checksum + self.unknown_message + self.bad_payload
    }
}

/// One decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub header: MavHeader,
    pub message: MavMessage,
}

/// Incremental MAVLink frame finder and checker (bounded memory).
#[derive(Debug, Clone, Default)]
pub struct FrameParser {
    buf: Vec<u8>,
    counts: FrameCounts,
}

enum Step {
    /// Not enough bytes for the frame at the start of the buffer.
    NeedMore,
    /// A frame (or a refused candidate) of this many bytes at the start.
    Consumed(usize, Option<Box<Frame>>),
    /// The start of the buffer is not a valid frame: drop one byte.
    Skip,
}

impl FrameParser {
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn counts(&self) -> &FrameCounts {
        &self.counts
    }

    /// Feeds bytes; calls `f` with each frame completed by them, in order.
    pub fn push(&mut self, bytes: &[u8], mut f: impl FnMut(Frame)) {
        self.buf.extend_from_slice(bytes);
        self.scan(&mut f);
    }

    /// Feeds one datagram (UDP): a frame never spans two, so whatever is left
    /// incomplete at its end is garbage; frames inside it are still found.
    pub fn push_datagram(&mut self, bytes: &[u8], mut f: impl FnMut(Frame)) {
        self.push(bytes, &mut f);
        while !self.buf.is_empty() {
            self.counts.garbage_bytes += 1;
            self.buf.remove(0);
            self.scan(&mut f);
        }
    }

    fn scan(&mut self, f: &mut impl FnMut(Frame)) {
        let mut start = 0;
        loop {
            // Find the next start marker.
            match self.buf[start..]
                .iter()
                .position(|b| *b == STX_V1 || *b == STX_V2)
            {
                Some(p) => {
                    self.counts.garbage_bytes += p as u64;
                    start += p;
                }
                None => {
                    self.counts.garbage_bytes += (self.buf.len() - start) as u64;
                    start = self.buf.len();
                    break;
                }
            }
            match self.step(start) {
                Step::NeedMore => break,
                Step::Consumed(n, frame) => {
                    start += n;
                    if let Some(fr) = frame {
                        f(*fr);
                    }
                }
                Step::Skip => {
                    self.counts.garbage_bytes += 1;
                    start += 1;
                }
            }
        }
        self.buf.drain(..start);
        if self.buf.len() > BUFFER_BYTES {
            // Cannot happen for a well-formed stream (a frame is at most
            // MAX_FRAME_BYTES); keep memory bounded whatever comes.
            let drop = self.buf.len() - BUFFER_BYTES;
            self.counts.garbage_bytes += drop as u64;
            self.buf.drain(..drop);
        }
    }

    fn step(&mut self, at: usize) -> Step {
        let b = &self.buf[at..];
        let (version, header_len) = match b[0] {
            STX_V2 => (MavlinkVersion::V2, 10usize),
            _ => (MavlinkVersion::V1, 6usize),
        };
        if b.len() < header_len {
            return Step::NeedMore;
        }
        let len = b[1] as usize;
        let signed = version == MavlinkVersion::V2 && b[2] & SIGNED_FLAG != 0;
        let total = header_len + len + 2 + if signed { 13 } else { 0 };
        if version == MavlinkVersion::V2 && b[2] & !SIGNED_FLAG != 0 {
            // Unknown incompatibility flags: not a frame we may parse.
            return Step::Skip;
        }
        if b.len() < total {
            return Step::NeedMore;
        }
        let (sequence, system_id, component_id, msgid) = match version {
            MavlinkVersion::V2 => (
                b[4],
                b[5],
                b[6],
                u32::from(b[7]) | u32::from(b[8]) << 8 | u32::from(b[9]) << 16,
            ),
            MavlinkVersion::V1 => (b[2], b[3], b[4], u32::from(b[5])),
        };
        if MavMessage::default_message_from_id(msgid).is_none() {
            // Without the dialect's CRC extra the checksum cannot be checked: a wrong
            // dialect, or noise that looked like a marker. Skip the marker only, in
            // case a real frame starts inside.
            self.counts.unknown_message += 1;
            self.counts.last_unknown_id = Some(msgid);
            return Step::Skip;
        }
        let crc_at = header_len + len;
        let want = u16::from_le_bytes([b[crc_at], b[crc_at + 1]]);
        let got = mavlink::calculate_crc(&b[1..crc_at], MavMessage::extra_crc(msgid));
        if want != got {
            self.counts.bad_checksum += 1;
            return Step::Skip;
        }
        let payload = &b[header_len..crc_at];
        match MavMessage::parse(version, msgid, payload) {
            Ok(message) => {
                self.counts.frames += 1;
                if version == MavlinkVersion::V1 {
                    self.counts.v1_frames += 1;
                }
                Step::Consumed(
                    total,
                    Some(Box::new(Frame {
                        version,
                        header: MavHeader {
                            system_id: u32::from(system_id),
                            component_id,
                            sequence,
                        },
                        message,
                    })),
                )
            }
            Err(_) => {
                self.counts.bad_payload += 1;
                Step::Consumed(total, None)
            }
        }
    }
}

/// Encodes `message` as one MAVLink 2 frame.
pub fn encode(header: MavHeader, message: &MavMessage) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    // Writing to a Vec cannot fail, and every message of the dialect encodes.
    let _ = mavlink::write_v2_msg(&mut out, header, message);
    out
}

/// Encodes `message` as one MAVLink 1 frame (tests: a peer speaking the old version).
pub fn encode_v1(header: MavHeader, message: &MavMessage) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    let _ = mavlink::write_v1_msg(&mut out, header, message);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, HEARTBEAT_DATA};

    fn hdr(sys: u32) -> MavHeader {
        MavHeader {
            system_id: sys,
            component_id: 1,
            sequence: 7,
        }
    }

    fn attitude(t: u32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t,
            roll: 0.25,
            pitch: -0.05,
            yaw: 1.5,
            ..Default::default()
        })
    }

    #[test]
    fn frames_round_trip_across_any_split() {
        let mut bytes = encode(hdr(1), &attitude(1000));
        bytes.extend(encode(
            hdr(1),
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        ));
        for split in 0..bytes.len() {
            let mut p = FrameParser::new();
            let mut got = Vec::new();
            p.push(&bytes[..split], |f| got.push(f));
            p.push(&bytes[split..], |f| got.push(f));
            assert_eq!(got.len(), 2, "split at {split}");
            assert_eq!(got[0].message, attitude(1000));
            assert_eq!(got[0].header, hdr(1));
            assert_eq!(p.counts().refused(), 0);
            assert_eq!(p.counts().garbage_bytes, 0);
        }
    }

    #[test]
    fn corrupt_unknown_and_noise_are_counted_and_the_next_frame_still_decodes() {
        let good = encode(hdr(1), &attitude(20));
        let mut corrupt = good.clone();
        corrupt[12] ^= 0x40; // a payload bit: checksum no longer matches
        let mut unknown = good.clone();
        unknown[7] = 0x37; // message id 0x37 low byte...
        unknown[8] = 0xAB; // ...43 831: not in the dialect
        let mut p = FrameParser::new();
        let mut got = Vec::new();
        let mut stream = vec![0x11, 0x22, 0x33];
        stream.extend(&corrupt);
        stream.extend(&unknown);
        stream.extend(&good);
        p.push(&stream, |f| got.push(f));
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].message, attitude(20));
        let c = p.counts();
        assert_eq!(c.bad_checksum, 1);
        assert_eq!(c.unknown_message, 1);
        assert_eq!(c.last_unknown_id, Some(0xAB37));
        assert!(c.garbage_bytes >= 3);
    }

    #[test]
    fn mavlink1_frames_decode_and_are_counted() {
        let mut p = FrameParser::new();
        let mut got = Vec::new();
        p.push(&encode_v1(hdr(3), &attitude(40)), |f| got.push(f));
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].version, MavlinkVersion::V1);
        assert_eq!(p.counts().v1_frames, 1);
    }

    #[test]
    fn memory_stays_bounded_on_endless_partial_frames() {
        let mut p = FrameParser::new();
        // A marker announcing a long frame, then never its end, many times over.
        for _ in 0..1000 {
            p.push(&[STX_V2, 255, 0, 0, 0, 1, 1, 30, 0, 0], |_| {});
            p.push(&[0u8; 100], |_| {});
        }
        assert!(p.buf.len() <= BUFFER_BYTES);
    }
}
