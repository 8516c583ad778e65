//! Positioned reads of a bag file. Bags can be far larger than memory, so nothing maps or
//! slurps the whole file; each read is bounds-checked against the file length first, so a
//! corrupt length field can never make us allocate more than the file holds.

use super::bag_err;
use crate::error::{Error, Result};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub(crate) struct RandomAccess {
    path: PathBuf,
    file: Mutex<File>,
    len: u64,
}

impl RandomAccess {
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        Ok(RandomAccess {
            path: path.to_path_buf(),
            file: Mutex::new(file),
            len,
        })
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn path(&self) -> &Path {
        &self.path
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
        let mut f = self
            .file
            .lock()
            .map_err(|_| bag_err(&self.path, "file handle poisoned by an earlier panic"))?;
        // `take` + `read_to_end` fills the buffer without zeroing it first.
        f.seek(SeekFrom::Start(offset))
            .and_then(|_| (&mut *f).take(n).read_to_end(&mut buf))
            .map_err(|e| Error::io(&self.path, e))?;
        if buf.len() as u64 != n {
            return Err(bag_err(
                &self.path,
                format!("{what} at byte {offset}: file shrank while reading"),
            ));
        }
        Ok(buf)
    }
}
