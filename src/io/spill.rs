//! An append-only store of byte records in an anonymous temporary file, so data that grows with
//! the length of a recording (keyframe clouds kept for re-rendering and loop verification) does
//! not stay in RAM. Records are appended once and read back by index; the file is created on the
//! first append (in `$TMPDIR`, unlinked at once, so nothing is left behind even after a crash)
//! and freed when the store is dropped. What is read back is exactly what was written.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::PathBuf;

/// Byte records appended to an anonymous temporary file.
#[derive(Debug, Default)]
pub struct SpillFile {
    file: Option<File>,
    /// `(offset, length)` in bytes of every record, in append order.
    records: Vec<(u64, usize)>,
    end: u64,
}

/// The directory the spill file lives in, for error messages (the file itself has no name).
fn spill_dir() -> PathBuf {
    std::env::temp_dir()
}

impl SpillFile {
    pub fn new() -> Self {
        SpillFile::default()
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Total bytes written.
    pub fn bytes(&self) -> u64 {
        self.end
    }

    /// Appends one record; returns its index.
    pub fn push(&mut self, bytes: &[u8]) -> Result<usize> {
        let file = match &mut self.file {
            Some(f) => f,
            None => {
                let f = tempfile::tempfile().map_err(|e| spill_error("create", e))?;
                self.file.insert(f)
            }
        };
        file.seek(SeekFrom::Start(self.end))
            .and_then(|_| file.write_all(bytes))
            .map_err(|e| spill_error("write", e))?;
        self.records.push((self.end, bytes.len()));
        self.end += bytes.len() as u64;
        Ok(self.records.len() - 1)
    }

    /// Reads record `index` into `buf` (replacing its contents).
    pub fn read_into(&self, index: usize, buf: &mut Vec<u8>) -> Result<()> {
        let (offset, len) = *self.records.get(index).ok_or_else(|| Error::Output {
            path: spill_dir(),
            message: format!(
                "spill file: record {index} requested, {} stored",
                self.records.len()
            ),
        })?;
        buf.clear();
        buf.resize(len, 0);
        if len == 0 {
            return Ok(());
        }
        let Some(file) = &self.file else {
            return Err(spill_error("read", std::io::ErrorKind::NotFound.into()));
        };
        let mut f: &File = file;
        f.seek(SeekFrom::Start(offset))
            .and_then(|_| f.read_exact(buf))
            .map_err(|e| spill_error("read", e))
    }
}

fn spill_error(what: &str, e: std::io::Error) -> Error {
    Error::Output {
        path: spill_dir(),
        message: format!("temporary spill file (keyframe clouds): {what} failed: {e}"),
    }
}

/// Little-endian record encoding helpers (exact round trip of f32/f64/i64 bits).
pub mod codec {
    /// Appends the little-endian bytes of each value.
    pub fn put_f64(out: &mut Vec<u8>, v: f64) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_f32(out: &mut Vec<u8>, v: f32) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_i64(out: &mut Vec<u8>, v: i64) {
        out.extend_from_slice(&v.to_le_bytes());
    }

    /// Reads fixed-size little-endian values from a byte slice (a record of known layout).
    pub struct Reader<'a> {
        bytes: &'a [u8],
    }

    impl<'a> Reader<'a> {
        pub fn new(bytes: &'a [u8]) -> Self {
            Reader { bytes }
        }

        fn take<const N: usize>(&mut self) -> [u8; N] {
            let mut a = [0u8; N];
            if let Some((head, tail)) = self.bytes.split_at_checked(N) {
                a.copy_from_slice(head);
                self.bytes = tail;
            }
            a
        }

        pub fn f64(&mut self) -> f64 {
            f64::from_le_bytes(self.take())
        }
        pub fn f32(&mut self) -> f32 {
            f32::from_le_bytes(self.take())
        }
        pub fn i64(&mut self) -> i64 {
            i64::from_le_bytes(self.take())
        }
        pub fn u8(&mut self) -> u8 {
            u8::from_le_bytes(self.take())
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn records_read_back_exactly_in_any_order() {
        let mut s = SpillFile::new();
        let recs: Vec<Vec<u8>> = (0..50u8)
            .map(|k| (0..(k as usize * 37)).map(|i| (i as u8) ^ k).collect())
            .collect();
        for r in &recs {
            s.push(r).unwrap();
        }
        assert_eq!(s.len(), 50);
        let mut buf = Vec::new();
        for k in (0..50).rev() {
            s.read_into(k, &mut buf).unwrap();
            assert_eq!(buf, recs[k]);
        }
        assert!(s.read_into(50, &mut buf).is_err());
    }

    #[test]
    fn codec_round_trips_bits() {
        let mut b = Vec::new();
        codec::put_f64(&mut b, -0.1);
        codec::put_f32(&mut b, f32::MIN_POSITIVE);
        codec::put_i64(&mut b, i64::MIN + 3);
        b.push(7);
        let mut r = codec::Reader::new(&b);
        assert_eq!(r.f64().to_bits(), (-0.1f64).to_bits());
        assert_eq!(r.f32().to_bits(), f32::MIN_POSITIVE.to_bits());
        assert_eq!(r.i64(), i64::MIN + 3);
        assert_eq!(r.u8(), 7);
    }
}
