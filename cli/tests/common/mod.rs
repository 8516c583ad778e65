//! Helpers shared by the `mmslam` binary's integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // each test uses a subset

use std::path::PathBuf;
use std::process::{Command, Output};

/// A file under the repository's `testdata/`.
pub fn testdata(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../testdata")
        .join(rel)
}

/// Runs the binary (no colour in its log output).
pub fn mmslam_output(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mmslam"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .unwrap()
}

/// Runs the binary: (exit code, stdout, stderr). A panic exits 101; a signal (abort, OOM
/// kill) has no code and gives -1.
pub fn mmslam(args: &[&str]) -> (i32, String, String) {
    let out = mmslam_output(args);
    let s = |b: Vec<u8>| String::from_utf8_lossy(&b).into_owned();
    (
        out.status.code().unwrap_or(-1),
        s(out.stdout),
        s(out.stderr),
    )
}
