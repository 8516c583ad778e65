//! Message bytes that may share one decompressed chunk buffer: a cloud is not copied out of
//! its chunk, the chunk stays alive while any of its messages does.

use std::ops::{Deref, Range};
use std::sync::Arc;

/// Immutable message payload (derefs to `[u8]`).
#[derive(Clone)]
pub struct Payload {
    buf: Arc<Vec<u8>>,
    range: Range<usize>,
}

impl Payload {
    /// `range` of a shared buffer; an out-of-bounds range is clamped to the buffer (callers
    /// pass ranges they have checked).
    pub(crate) fn shared(buf: &Arc<Vec<u8>>, range: Range<usize>) -> Self {
        let end = range.end.min(buf.len());
        Payload {
            buf: buf.clone(),
            range: range.start.min(end)..end,
        }
    }
}

impl From<Vec<u8>> for Payload {
    fn from(v: Vec<u8>) -> Self {
        let n = v.len();
        Payload {
            buf: Arc::new(v),
            range: 0..n,
        }
    }
}

impl Deref for Payload {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.buf.get(self.range.clone()).unwrap_or(&[])
    }
}

impl PartialEq for Payload {
    fn eq(&self, o: &Self) -> bool {
        **self == **o
    }
}

impl std::fmt::Debug for Payload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Payload({} bytes)", self.len())
    }
}
