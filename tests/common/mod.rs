//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The crate root (where `Cargo.toml` and `testdata/` are).
pub fn repo_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `testdata/<rel>` inside the repository.
pub fn testdata(rel: &str) -> PathBuf {
    repo_dir().join("testdata").join(rel)
}

/// The shared real-data folder: `$MMSLAM_REALDATA`, else `../shared/realdata` beside the checkout
/// (CI), else `../../shared/realdata` (developer worktrees). `None` (and a notice) when absent:
/// tests that need it skip.
pub fn realdata() -> Option<PathBuf> {
    let mut candidates = Vec::new();
    if let Ok(p) = std::env::var("MMSLAM_REALDATA") {
        candidates.push(PathBuf::from(p));
    }
    candidates.push(repo_dir().join("../shared/realdata"));
    candidates.push(repo_dir().join("../../shared/realdata"));
    let found = candidates.into_iter().find(|p| p.is_dir());
    if found.is_none() {
        eprintln!(
            "notice: shared/realdata not found beside the checkout; skipping real-data checks"
        );
    }
    found
}

/// `realdata()/<rel>`, or `None` with a notice.
pub fn realdata_file(rel: &str) -> Option<PathBuf> {
    realdata().map(|d| d.join(rel))
}

pub mod synth;
