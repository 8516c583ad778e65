//! Length checks for MCAP record bodies before the `mcap` crate parses them. The crate (via
//! binrw) reserves whatever a string or byte-array length prefix claims: a fuzzed channel record
//! whose topic claimed 2.9 GB made it allocate 2.9 GB from a 20 kB file. Every length-prefixed
//! field of every record type (MCAP spec, "Records") is checked here against the bytes that
//! remain in its record (or map) first.

/// A cursor over one record body (or one map inside it).
struct Fields<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Fields { buf, at: 0 }
    }

    fn left(&self) -> usize {
        self.buf.len().saturating_sub(self.at)
    }

    fn skip(&mut self, n: usize) -> Option<()> {
        (n <= self.left()).then(|| self.at += n)
    }

    fn u32(&mut self) -> Option<usize> {
        let b = self.buf.get(self.at..self.at + 4)?;
        self.at += 4;
        usize::try_from(u32::from_le_bytes(b.try_into().ok()?)).ok()
    }

    fn u64(&mut self) -> Option<usize> {
        let b = self.buf.get(self.at..self.at + 8)?;
        self.at += 8;
        usize::try_from(u64::from_le_bytes(b.try_into().ok()?)).ok()
    }

    /// A `uint32` length, then that many bytes (strings and `uint32`-prefixed byte arrays).
    fn bytes32(&mut self) -> Option<()> {
        let n = self.u32()?;
        self.skip(n)
    }

    fn bytes64(&mut self) -> Option<()> {
        let n = self.u64()?;
        self.skip(n)
    }

    /// A map or array: a `uint32` byte length, then entries that must tile it exactly.
    fn group32(&mut self, entry: impl Fn(&mut Fields<'a>) -> Option<()>) -> Option<()> {
        let n = self.u32()?;
        let inner = self.buf.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        let mut f = Fields::new(inner);
        while f.left() > 0 {
            entry(&mut f)?;
        }
        Some(())
    }
}

fn string_map(f: &mut Fields<'_>) -> Option<()> {
    f.group32(|e| {
        e.bytes32()?;
        e.bytes32()
    })
}

/// Whether every length field of a record body with opcode `op` fits inside the body. Unknown
/// opcodes pass (the crate skips them without parsing).
pub(crate) fn fields_fit(op: u8, body: &[u8]) -> bool {
    let mut f = Fields::new(body);
    let ok = match op {
        // Header: profile, library.
        0x01 => f.bytes32().and_then(|_| f.bytes32()),
        // Schema: id u16, name, encoding, data.
        0x03 => f
            .skip(2)
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes32()),
        // Channel: id u16, schema id u16, topic, message encoding, metadata map.
        0x04 => f
            .skip(4)
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes32())
            .and_then(|_| string_map(&mut f)),
        // Chunk: start, end, uncompressed size (u64 each), crc u32, compression, records u64.
        0x06 => f
            .skip(28)
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes64()),
        // Message index: channel u16, array of (u64, u64).
        0x07 => f.skip(2).and_then(|_| f.group32(|e| e.skip(16))),
        // Chunk index: 4 x u64, map<u16, u64>, u64, compression, 2 x u64.
        0x08 => f
            .skip(32)
            .and_then(|_| f.group32(|e| e.skip(10)))
            .and_then(|_| f.skip(8))
            .and_then(|_| f.bytes32())
            .and_then(|_| f.skip(16)),
        // Attachment: 2 x u64, name, media type, data (u64 length), crc u32.
        0x09 => f
            .skip(16)
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes64())
            .and_then(|_| f.skip(4)),
        // Attachment index: 5 x u64, name, media type.
        0x0A => f
            .skip(40)
            .and_then(|_| f.bytes32())
            .and_then(|_| f.bytes32()),
        // Statistics: u64, u16, 4 x u32, 2 x u64, map<u16, u64>.
        0x0B => f.skip(42).and_then(|_| f.group32(|e| e.skip(10))),
        // Metadata: name, map.
        0x0C => f.bytes32().and_then(|_| string_map(&mut f)),
        // Metadata index: 2 x u64, name.
        0x0D => f.skip(16).and_then(|_| f.bytes32()),
        _ => Some(()),
    };
    ok.is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn channel(topic_len_claim: Option<u32>) -> Vec<u8> {
        let mut b = vec![1, 0, 2, 0];
        let mut topic = string("/velodyne_points");
        if let Some(n) = topic_len_claim {
            topic[..4].copy_from_slice(&n.to_le_bytes());
        }
        b.extend(topic);
        b.extend(string("cdr"));
        let mut map = string("k");
        map.extend(string("v"));
        b.extend((map.len() as u32).to_le_bytes());
        b.extend(map);
        b
    }

    #[test]
    fn channel_lengths_are_checked() {
        assert!(fields_fit(0x04, &channel(None)));
        assert!(!fields_fit(0x04, &channel(Some(0xAB00_0000))));
        // One byte short: the map's last string runs past the record.
        let c = channel(None);
        assert!(!fields_fit(0x04, &c[..c.len() - 1]));
    }

    #[test]
    fn map_entries_must_tile_the_map() {
        // Statistics with a map<u16, u64> of 11 bytes (not a multiple of 10).
        let mut b = vec![0u8; 42];
        b.extend(11u32.to_le_bytes());
        b.extend([0u8; 11]);
        assert!(!fields_fit(0x0B, &b));
        let mut ok = vec![0u8; 42];
        ok.extend(10u32.to_le_bytes());
        ok.extend([0u8; 10]);
        assert!(fields_fit(0x0B, &ok));
    }
}
