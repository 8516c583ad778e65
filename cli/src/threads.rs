//! `--threads N`: the size of the one rayon pool every parallel stage uses (default: one per
//! core). `mmslam run` also has a reader, a back-end and an input-digest thread beside it.
//! Results never depend on either (stages use fixed-size chunks and ordered reductions, and the
//! run's threads see the sweeps in order).

use anyhow::{Context, Result};

pub fn init(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
        anyhow::ensure!(n >= 1, "--threads must be at least 1");
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .thread_name(|i| format!("mmslam-worker-{i}"))
        .build_global()
        .context("setting up the worker threads")?;
    Ok(())
}
