//! Small file readers that are not bags, the temporary spill file for keyframe clouds, and the
//! buffered read that feeds a file's bytes to a BLAKE3 digest.

pub mod pointfile;
pub mod spill;

use std::io::Read;

/// Bytes per read of [`hash_from`]: a buffer that stays in the L2 cache (with 8 MiB the
/// kernel's copy and the hash each went through memory, and reading the 662 MB office bag cost
/// 0.83 s CPU instead of 0.35 s).
const HASH_BUFFER_BYTES: usize = 128 << 10;

/// Feeds the next `limit` bytes of `r` (fewer where it ends) to `hasher`; returns how many.
pub(crate) fn hash_from(
    hasher: &mut blake3::Hasher,
    r: &mut impl Read,
    limit: u64,
) -> std::io::Result<u64> {
    // a gap between two bag chunks is a few hundred bytes: no larger buffer than it needs
    let size = usize::try_from(limit).map_or(HASH_BUFFER_BYTES, |l| l.min(HASH_BUFFER_BYTES));
    let mut buf = vec![0u8; size];
    let mut done = 0u64;
    while done < limit {
        let want = usize::try_from(limit - done).map_or(buf.len(), |w| w.min(buf.len()));
        let n = r.read(buf.get_mut(..want).unwrap_or_default())?;
        if n == 0 {
            break;
        }
        hasher.update(buf.get(..n).unwrap_or_default());
        done += n as u64;
    }
    Ok(done)
}
