//! The allocator tuning of `cli/src/malloc.rs`: glibc accepts both settings, and a
//! `GLIBC_TUNABLES` that tunes malloc itself is left alone.
#![cfg(all(target_os = "linux", target_env = "gnu"))]
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

mod common;

use common::testdata;
use std::process::Command;

/// `mmslam topics` on a small bag with debug logging; its stderr.
fn topics_log(glibc_tunables: Option<&str>) -> String {
    let bag = testdata("fixtures/ros1_lz4.bag");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mmslam"));
    cmd.args(["topics", bag.to_str().unwrap()])
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "debug")
        .env_remove("GLIBC_TUNABLES");
    if let Some(t) = glibc_tunables {
        cmd.env("GLIBC_TUNABLES", t);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success());
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn malloc_thresholds_are_set_unless_the_environment_tunes_malloc() {
    let log = topics_log(None);
    assert!(
        log.contains("malloc: mmap threshold 33554432 B, trim threshold 268435456 B (set)"),
        "{log}"
    );
    let log = topics_log(Some("glibc.malloc.arena_max=2"));
    assert!(
        log.contains("GLIBC_TUNABLES sets malloc tunables; glibc's settings kept"),
        "{log}"
    );
    // other tunables do not count as tuning malloc
    let log = topics_log(Some("glibc.pthread.mutex_spin_count=100"));
    assert!(log.contains("(set)"), "{log}");
}
