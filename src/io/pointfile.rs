//! Minimal readers for point files used as fixtures and references: binary little-endian PLY,
//! PCD (`ascii` or `binary`, not `binary_compressed`) and whitespace/comma-separated text (first
//! three numeric columns; a non-numeric first line is a header). Only x, y, z are returned.

use crate::error::{Error, Result};
use nalgebra::Vector3;
use std::path::Path;

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::Input(format!("{}: {}", path.display(), msg.into()))
}

/// Reads x, y, z of every point of a PLY, PCD or text file (chosen by extension).
pub fn read_xyz(path: &Path) -> Result<Vec<Vector3<f64>>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    match path.extension().and_then(|e| e.to_str()) {
        Some("ply") => read_ply(path, &bytes),
        Some("pcd") => read_pcd(path, &bytes),
        _ => read_text(path, &bytes),
    }
}

/// Splits a header that ends with the line starting with `end` from the body.
fn split_header<'a>(path: &Path, bytes: &'a [u8], end: &str) -> Result<(Vec<String>, &'a [u8])> {
    let mut lines = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        let nl = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        let line = String::from_utf8_lossy(&bytes[pos..nl]).trim().to_string();
        pos = (nl + 1).min(bytes.len());
        let done = line.starts_with(end);
        lines.push(line);
        if done {
            return Ok((lines, &bytes[pos..]));
        }
        if lines.len() > 200 {
            break;
        }
    }
    Err(bad(path, format!("no `{end}` line in the header")))
}

/// Size in bytes of a PLY or PCD scalar type name.
fn type_size(t: &str) -> Option<usize> {
    Some(match t {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

/// Reads little-endian f32/f64 at `off` of a record.
fn read_float(rec: &[u8], off: usize, size: usize) -> Option<f64> {
    match size {
        4 => rec
            .get(off..off.checked_add(4)?)?
            .try_into()
            .ok()
            .map(|b| f64::from(f32::from_le_bytes(b))),
        8 => rec
            .get(off..off.checked_add(8)?)?
            .try_into()
            .ok()
            .map(f64::from_le_bytes),
        _ => None,
    }
}

/// Unpacks fixed-size records given the byte offset and size of x, y and z.
fn unpack(
    path: &Path,
    body: &[u8],
    n: usize,
    stride: usize,
    xyz: [(usize, usize); 3],
) -> Result<Vec<Vector3<f64>>> {
    if stride == 0 {
        return Err(bad(path, "point records of 0 bytes"));
    }
    if n.checked_mul(stride).is_none_or(|need| body.len() < need) {
        return Err(bad(
            path,
            format!(
                "{} points of {stride} bytes announced, {} bytes present",
                n,
                body.len()
            ),
        ));
    }
    let mut out = Vec::with_capacity(n);
    for rec in body.chunks_exact(stride).take(n) {
        let v = |k: usize| read_float(rec, xyz[k].0, xyz[k].1);
        match (v(0), v(1), v(2)) {
            (Some(x), Some(y), Some(z)) => out.push(Vector3::new(x, y, z)),
            _ => return Err(bad(path, "x, y, z must be float or double")),
        }
    }
    Ok(out)
}

fn read_ply(path: &Path, bytes: &[u8]) -> Result<Vec<Vector3<f64>>> {
    let (header, body) = split_header(path, bytes, "end_header")?;
    if !header
        .iter()
        .any(|l| l == "format binary_little_endian 1.0")
    {
        return Err(bad(path, "only binary_little_endian PLY is supported"));
    }
    let (mut n, mut stride, mut xyz, mut in_vertex) =
        (0usize, 0usize, [(usize::MAX, 0usize); 3], false);
    for l in &header {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.as_slice() {
            ["element", name, count] => {
                in_vertex = *name == "vertex";
                if in_vertex {
                    n = count
                        .parse()
                        .map_err(|_| bad(path, format!("bad vertex count `{count}`")))?;
                }
            }
            ["property", ty, name] if in_vertex => {
                let size =
                    type_size(ty).ok_or_else(|| bad(path, format!("unknown PLY type `{ty}`")))?;
                if let Some(k) = ["x", "y", "z"].iter().position(|a| a == name) {
                    xyz[k] = (stride, size);
                }
                stride = stride
                    .checked_add(size)
                    .ok_or_else(|| bad(path, "vertex record too large"))?;
            }
            _ => {}
        }
    }
    if xyz.iter().any(|(o, _)| *o == usize::MAX) {
        return Err(bad(path, "vertex element without x, y, z"));
    }
    unpack(path, body, n, stride, xyz)
}

fn read_pcd(path: &Path, bytes: &[u8]) -> Result<Vec<Vector3<f64>>> {
    let (header, body) = split_header(path, bytes, "DATA")?;
    let field = |key: &str| -> Vec<String> {
        header
            .iter()
            .find(|l| l.starts_with(key))
            .map(|l| l.split_whitespace().skip(1).map(str::to_string).collect())
            .unwrap_or_default()
    };
    let (names, sizes, counts) = (field("FIELDS"), field("SIZE"), field("COUNT"));
    let n: usize = field("POINTS")
        .first()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad(path, "no POINTS"))?;
    let data = field("DATA").first().cloned().unwrap_or_default();
    if data == "ascii" {
        return read_text(path, body);
    }
    if data != "binary" {
        return Err(bad(path, format!("PCD DATA {data} is not supported")));
    }
    let (mut stride, mut xyz) = (0usize, [(usize::MAX, 0usize); 3]);
    for (i, name) in names.iter().enumerate() {
        let size: usize = sizes
            .get(i)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad(path, "bad SIZE"))?;
        let count: usize = counts.get(i).and_then(|s| s.parse().ok()).unwrap_or(1);
        if let Some(k) = ["x", "y", "z"].iter().position(|a| a == name) {
            xyz[k] = (stride, size);
        }
        stride = size
            .checked_mul(count)
            .and_then(|b| stride.checked_add(b))
            .ok_or_else(|| bad(path, "SIZE * COUNT too large"))?;
    }
    if xyz.iter().any(|(o, _)| *o == usize::MAX) {
        return Err(bad(path, "PCD without x, y, z fields"));
    }
    unpack(path, body, n, stride, xyz)
}

fn read_text(path: &Path, bytes: &[u8]) -> Result<Vec<Vector3<f64>>> {
    let text = String::from_utf8_lossy(bytes);
    let mut out = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let vals: Vec<f64> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map_while(|s| s.parse().ok())
            .collect();
        if vals.len() >= 3 {
            out.push(Vector3::new(vals[0], vals[1], vals[2]));
        } else if !(line.trim().is_empty() || (lineno == 0 && out.is_empty())) {
            return Err(bad(
                path,
                format!("line {}: fewer than three numbers", lineno + 1),
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ply_and_text_roundtrip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.ply");
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty float i\nend_header\n".to_vec();
        for v in [1.0f32, 2.0, 3.0, 9.0, 4.0, 5.0, 6.0, 9.0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        std::fs::write(&p, &b).unwrap();
        let pts = read_xyz(&p).unwrap();
        assert_eq!(
            pts,
            vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0)]
        );
        let c = dir.path().join("a.csv");
        std::fs::write(&c, "x,y,z\n1 , 2 , 3 , 7\n4,5,6\n").unwrap();
        assert_eq!(read_xyz(&c).unwrap().len(), 2);
        std::fs::write(&p, &b[..b.len() - 4]).unwrap();
        assert!(read_xyz(&p).is_err());
    }
}
