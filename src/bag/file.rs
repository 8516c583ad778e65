//! Positioned reads of a bag file. Bags can be far larger than memory, so nothing maps or
//! slurps the whole file; each read is bounds-checked against the file length first, so a
//! corrupt length field can never make us allocate more than the file holds. The reads can
//! also feed a BLAKE3 digest of the file ([`RandomAccess::start_digest`]): a run that reads a
//! bag in order then hashes it without reading it twice.

use super::bag_err;
use crate::error::{Error, Result};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub(crate) struct RandomAccess {
    path: PathBuf,
    inner: Mutex<Inner>,
    len: u64,
}

struct Inner {
    file: File,
    /// The digest of the bytes read so far, in file order ([`RandomAccess::start_digest`]).
    digest: Option<Digest>,
}

/// A gap this small between the bytes digested and a read ahead of them is read and digested
/// on the spot (a ROS 1 chunk's index records, an MCAP chunk's message index); a larger one
/// (an index at the end of the file, read while opening) waits for [`RandomAccess::finish_digest`].
const GAP_FILL_BYTES: u64 = 1 << 20;

/// BLAKE3 of a file's prefix `0..next`, fed by the reads that continue it.
struct Digest {
    hasher: blake3::Hasher,
    next: u64,
}

impl Digest {
    /// Takes the bytes `buf`, just read at `offset`, where they continue the prefix (after
    /// reading a small gap before them).
    fn take(&mut self, file: &mut File, offset: u64, buf: &[u8]) -> std::io::Result<()> {
        let end = offset + buf.len() as u64;
        if end <= self.next || offset.saturating_sub(self.next) > GAP_FILL_BYTES {
            return Ok(());
        }
        if offset > self.next {
            self.read_to(file, offset)?;
        }
        let skip = usize::try_from(self.next - offset).unwrap_or(usize::MAX);
        self.hasher.update(buf.get(skip..).unwrap_or_default());
        self.next = end;
        Ok(())
    }

    /// Reads and digests `next..end`.
    fn read_to(&mut self, file: &mut File, end: u64) -> std::io::Result<()> {
        if end <= self.next {
            return Ok(());
        }
        file.seek(SeekFrom::Start(self.next))?;
        let want = end - self.next;
        let n = crate::io::hash_from(&mut self.hasher, file, want)?;
        self.next += n;
        if n < want {
            return Err(std::io::Error::new(
                std::io::ErrorKind::UnexpectedEof,
                "file shrank while reading",
            ));
        }
        Ok(())
    }
}

impl RandomAccess {
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        Ok(RandomAccess {
            path: path.to_path_buf(),
            inner: Mutex::new(Inner { file, digest: None }),
            len,
        })
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, Inner>> {
        self.inner
            .lock()
            .map_err(|_| bag_err(&self.path, "file handle poisoned by an earlier panic"))
    }

    /// `n` bytes at `offset`, or an error naming the offset when they are not in the file.
    pub fn read(&self, offset: u64, n: u64, what: &str) -> Result<Vec<u8>> {
        let end = offset.checked_add(n).filter(|&e| e <= self.len);
        if end.is_none() {
            return Err(bag_err(
                &self.path,
                format!(
                    "{what} at byte {offset} needs {n} bytes but the file ends at byte {}",
                    self.len
                ),
            ));
        }
        let mut buf = Vec::with_capacity(n as usize);
        let mut inner = self.lock()?;
        let Inner { file, digest } = &mut *inner;
        // `take` + `read_to_end` fills the buffer without zeroing it first.
        file.seek(SeekFrom::Start(offset))
            .and_then(|_| file.take(n).read_to_end(&mut buf))
            .map_err(|e| Error::io(&self.path, e))?;
        if buf.len() as u64 != n {
            return Err(bag_err(
                &self.path,
                format!("{what} at byte {offset}: file shrank while reading"),
            ));
        }
        if let Some(d) = digest {
            d.take(file, offset, &buf)
                .map_err(|e| Error::io(&self.path, e))?;
        }
        Ok(buf)
    }

    /// From now on, reads that continue the file from its start feed a BLAKE3 digest of it, so
    /// that a run reading the file in order hashes it without reading it a second time.
    pub fn start_digest(&self) -> Result<()> {
        let mut inner = self.lock()?;
        inner.digest.get_or_insert_with(|| Digest {
            hasher: blake3::Hasher::new(),
            next: 0,
        });
        Ok(())
    }

    /// The file's length and BLAKE3 digest (hex): the bytes the reads did not cover are read
    /// now. `None` without [`RandomAccess::start_digest`].
    pub fn finish_digest(&self) -> Result<Option<(u64, String)>> {
        let mut inner = self.lock()?;
        let Inner { file, digest } = &mut *inner;
        let Some(d) = digest.as_mut() else {
            return Ok(None);
        };
        d.read_to(file, self.len)
            .map_err(|e| Error::io(&self.path, e))?;
        Ok(Some((self.len, d.hasher.finalize().to_hex().to_string())))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests may unwrap
    use super::*;

    /// Reads in any order, overlapping, with small gaps (filled on the spot) and large ones
    /// (left to the end), or none: the digest is always the file's.
    #[test]
    fn digest_of_reads_in_any_order_is_the_file_digest() {
        let dir = tempfile::tempdir().unwrap();
        let data: Vec<u8> = (0..(3u32 << 20) + 777)
            .map(|i| (i.wrapping_mul(2654435761) >> 11) as u8)
            .collect();
        let path = dir.path().join("bag.bin");
        std::fs::write(&path, &data).unwrap();
        let whole = (data.len() as u64, blake3::hash(&data).to_hex().to_string());
        let patterns: [&[(u64, u64)]; 5] = [
            &[],
            &[(0, 10), (5, 100), (200, 100), (1000, 5000)],
            // an index near the end first (a gap too large to fill), then the start
            &[
                (3 << 20, 700),
                (0, 4096),
                (4096, 1 << 20),
                ((1 << 20) + 4096, 1 << 20),
            ],
            // a block ahead (filled), then the one before it (already digested)
            &[(100, 1000), (5000, 1000), (1100, 3900)],
            &[(0, data.len() as u64)],
        ];
        for reads in patterns {
            let file = RandomAccess::open(&path).unwrap();
            assert!(file.finish_digest().unwrap().is_none());
            file.start_digest().unwrap();
            for &(offset, n) in reads {
                let got = file.read(offset, n, "test").unwrap();
                assert_eq!(got, &data[offset as usize..(offset + n) as usize]);
            }
            assert_eq!(
                file.finish_digest().unwrap(),
                Some(whole.clone()),
                "{reads:?}"
            );
        }
    }
}
