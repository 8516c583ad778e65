//! Bounds-checked primitive reader shared by the CDR (ROS 2) and ROS 1 flavours.
//!
//! CDR aligns every primitive to its own size, counted from the byte after the 4-byte
//! encapsulation header; ROS 1 serialization has no alignment at all. Both are little-endian in
//! practice, but CDR may declare big-endian in its header, so the byte order is a field here.
//! Every length read from the payload is checked against the remaining bytes *before* anything
//! is allocated, so absurd lengths fail fast instead of exhausting memory.

use std::fmt;

/// A payload decoding failure with the byte offset (into the message payload) where known.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodeError {
    pub offset: Option<usize>,
    pub message: String,
}

impl DecodeError {
    pub fn at(offset: usize, message: impl Into<String>) -> Self {
        DecodeError {
            offset: Some(offset),
            message: message.into(),
        }
    }

    pub fn msg(message: impl Into<String>) -> Self {
        DecodeError {
            offset: None,
            message: message.into(),
        }
    }

    /// Attach file, topic and message time: the library-level error.
    pub fn into_error(
        self,
        path: &std::path::Path,
        topic: &str,
        time: crate::time::Stamp,
    ) -> crate::Error {
        crate::Error::Decode {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            time,
            message: self.to_string(),
        }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.offset {
            Some(o) => write!(f, "{} (payload byte {o})", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

pub type DecodeResult<T> = std::result::Result<T, DecodeError>;

/// Serialization flavour of a payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flavour {
    /// ROS 2 CDR: aligned primitives, strings with a trailing NUL, Header without `seq`.
    Cdr,
    /// ROS 1: packed primitives, strings without NUL, Header with `seq`.
    Ros1,
}

/// Cursor over one message payload.
#[derive(Clone, Debug)]
pub struct WireReader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Alignment origin (byte after the CDR encapsulation header; 0 for ROS 1).
    origin: usize,
    big_endian: bool,
    flavour: Flavour,
}

impl<'a> WireReader<'a> {
    /// A CDR payload: checks the 4-byte encapsulation header (`00 01` little-endian CDR,
    /// `00 00` big-endian CDR); parameter-list and XCDR2 encodings are rejected.
    pub fn cdr(buf: &'a [u8]) -> DecodeResult<Self> {
        let Some(head) = buf.get(0..4) else {
            return Err(DecodeError::at(
                0,
                format!(
                    "CDR payload of {} bytes has no encapsulation header",
                    buf.len()
                ),
            ));
        };
        let big_endian = match (head[0], head[1]) {
            (0, 0) => true,
            (0, 1) => false,
            (a, b) => {
                return Err(DecodeError::at(
                    0,
                    format!(
                        "unsupported CDR encapsulation id 0x{a:02x}{b:02x} (only CDR_BE 0x0000 and CDR_LE 0x0001)"
                    ),
                ));
            }
        };
        Ok(WireReader {
            buf,
            pos: 4,
            origin: 4,
            big_endian,
            flavour: Flavour::Cdr,
        })
    }

    /// A ROS 1 payload (little-endian, unaligned).
    pub fn ros1(buf: &'a [u8]) -> Self {
        WireReader {
            buf,
            pos: 0,
            origin: 0,
            big_endian: false,
            flavour: Flavour::Ros1,
        }
    }

    pub fn flavour(&self) -> Flavour {
        self.flavour
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    /// Multi-byte values are big-endian (big-endian CDR).
    pub fn big_endian(&self) -> bool {
        self.big_endian
    }

    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    /// Skip padding so the next primitive of `size` bytes is aligned (CDR only).
    pub fn align(&mut self, size: usize) {
        if self.flavour == Flavour::Cdr && size > 1 {
            let rel = self.pos - self.origin;
            self.pos += (size - rel % size) % size;
        }
    }

    /// The next `n` raw bytes (no alignment).
    pub fn bytes(&mut self, n: usize, what: &str) -> DecodeResult<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        let Some(end) = end else {
            return Err(DecodeError::at(
                self.pos,
                format!(
                    "{what}: need {n} bytes, only {} left of {}",
                    self.remaining(),
                    self.buf.len()
                ),
            ));
        };
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> DecodeResult<[u8; N]> {
        self.align(N);
        let s = self.bytes(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    pub fn u8(&mut self, what: &str) -> DecodeResult<u8> {
        Ok(self.array::<1>(what)?[0])
    }

    pub fn bool(&mut self, what: &str) -> DecodeResult<bool> {
        Ok(self.u8(what)? != 0)
    }

    pub fn u16(&mut self, what: &str) -> DecodeResult<u16> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    pub fn u32(&mut self, what: &str) -> DecodeResult<u32> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    pub fn i32(&mut self, what: &str) -> DecodeResult<i32> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    pub fn u64(&mut self, what: &str) -> DecodeResult<u64> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    pub fn f32(&mut self, what: &str) -> DecodeResult<f32> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }

    pub fn f64(&mut self, what: &str) -> DecodeResult<f64> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    /// Three f64 (geometry_msgs/Vector3, or the vector part of a quaternion).
    pub fn vec3(&mut self, what: &str) -> DecodeResult<[f64; 3]> {
        Ok([self.f64(what)?, self.f64(what)?, self.f64(what)?])
    }

    /// Element count of a sequence whose elements take at least `min_elem_bytes` each; rejected
    /// when the remaining payload cannot hold that many (so no allocation follows from a lie).
    pub fn seq_len(&mut self, min_elem_bytes: usize, what: &str) -> DecodeResult<usize> {
        let at = self.pos;
        let n = self.u32(what)? as usize;
        let need = n.saturating_mul(min_elem_bytes.max(1));
        if min_elem_bytes > 0 && need > self.remaining() {
            return Err(DecodeError::at(
                at,
                format!(
                    "{what}: length {n} needs at least {need} bytes, only {} left",
                    self.remaining()
                ),
            ));
        }
        Ok(n)
    }

    /// A string: CDR counts the trailing NUL in its length, ROS 1 does not have one.
    pub fn string(&mut self, what: &str) -> DecodeResult<String> {
        let n = self.seq_len(1, what)?;
        let s = self.bytes(n, what)?;
        let s = match (self.flavour, s.split_last()) {
            (Flavour::Cdr, Some((0, head))) => head,
            _ => s,
        };
        Ok(String::from_utf8_lossy(s).into_owned())
    }

    /// `std_msgs/Header`: (stamp, frame_id). ROS 1 has a leading `uint32 seq`.
    pub fn header(&mut self) -> DecodeResult<(crate::time::Stamp, String)> {
        if self.flavour == Flavour::Ros1 {
            self.u32("header.seq")?;
        }
        let sec = match self.flavour {
            Flavour::Cdr => i64::from(self.i32("header.stamp.sec")?),
            Flavour::Ros1 => i64::from(self.u32("header.stamp.secs")?),
        };
        let nsec = i64::from(self.u32("header.stamp.nsec")?);
        let frame = self.string("header.frame_id")?;
        Ok((crate::time::Stamp::from_sec_nsec(sec, nsec), frame))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_alignment_is_relative_to_the_header() {
        // header, u8 = 7, pad 3, u32 = 5, pad 0, u64 = 9 (aligned to 8 relative to origin 4)
        let mut b = vec![0, 1, 0, 0, 7, 0, 0, 0, 5, 0, 0, 0];
        b.extend_from_slice(&9u64.to_le_bytes());
        let mut r = WireReader::cdr(&b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u32("b").unwrap(), 5);
        assert_eq!(r.u64("c").unwrap(), 9);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn big_endian_cdr_and_bounds() {
        let b = [0, 0, 0, 0, 0, 0, 1, 2];
        let mut r = WireReader::cdr(&b).unwrap();
        assert_eq!(r.u32("x").unwrap(), 0x0102);
        let e = r.u32("y").unwrap_err();
        assert_eq!(e.offset, Some(8));
        assert!(WireReader::cdr(&[0, 6, 0, 0]).is_err());
        assert!(WireReader::cdr(&[0, 1]).is_err());
    }

    #[test]
    fn absurd_sequence_length_is_rejected_before_allocating() {
        let mut b = vec![0, 1, 0, 0];
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        let mut r = WireReader::cdr(&b).unwrap();
        let e = r.seq_len(1, "data").unwrap_err();
        assert!(e.message.contains("4294967295"), "{e}");
    }

    #[test]
    fn strings_in_both_flavours() {
        let cdr = [0, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', 0];
        assert_eq!(WireReader::cdr(&cdr).unwrap().string("s").unwrap(), "ab");
        let r1 = [2, 0, 0, 0, b'a', b'b'];
        assert_eq!(WireReader::ros1(&r1).string("s").unwrap(), "ab");
    }
}
