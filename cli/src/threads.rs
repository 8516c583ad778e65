//! `--threads N`: the size of the one rayon pool every parallel stage uses. Results never depend
//! on it (stages use fixed-size chunks and ordered reductions).

use anyhow::{Context, Result};

pub fn init(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
        anyhow::ensure!(n >= 1, "--threads must be at least 1");
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting up the worker threads")?;
    }
    Ok(())
}
