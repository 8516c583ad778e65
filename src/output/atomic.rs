//! Crash-safe file output: everything is written to a temporary file in the destination's
//! directory and renamed over the destination only after it was completely written and synced.
//! A crash or error therefore leaves either the old file or the new one, never half a file
//! (rename is atomic within one file system on POSIX).

use crate::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

fn output_error(path: &Path, message: impl std::fmt::Display) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// The temporary name beside `path`: `.<name>.tmp-<pid>`, so concurrent processes do not clash.
fn temp_path(path: &Path) -> Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| output_error(path, "not a file path"))?;
    let tmp = format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id());
    Ok(path.with_file_name(tmp))
}

/// Creates the parent directory of `path` if needed.
fn ensure_parent(path: &Path) -> Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
        }
        _ => Ok(()),
    }
}

/// Calls `fill` with a buffered writer on a temporary file, then syncs and renames it to `path`.
/// On any error the temporary file is removed and `path` is untouched.
pub fn write_with<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<()>,
{
    ensure_parent(path)?;
    let tmp = temp_path(path)?;
    let result = write_temp(&tmp, fill).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|e| output_error(path, format!("rename: {e}")))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn write_temp<F>(tmp: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<()>,
{
    let file = File::create(tmp).map_err(|e| Error::io(tmp, e))?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    fill(&mut w)?;
    w.flush().map_err(|e| Error::io(tmp, e))?;
    let file = w.into_inner().map_err(|e| Error::io(tmp, e.into_error()))?;
    file.sync_all().map_err(|e| Error::io(tmp, e))
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_with(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// For writers that need a path (the `las` crate picks LAZ compression from the extension):
/// `fill` writes the temporary path (which keeps the extension), then it is renamed to `path`.
pub fn write_via_path<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&Path) -> Result<()>,
{
    ensure_parent(path)?;
    let name = path
        .file_name()
        .ok_or_else(|| output_error(path, "not a file path"))?
        .to_string_lossy();
    let tmp = path.with_file_name(format!(".tmp-{}-{name}", std::process::id()));
    let result = fill(&tmp).and_then(|()| {
        File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| output_error(path, format!("rename: {e}")))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
