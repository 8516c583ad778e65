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

/// Runs `testdata/tiny/tiny.mcap` (its rig) with `config` on a pool of `threads`, writes the
/// outputs into `dir` and returns the run and every written file's bytes by name.
pub fn run_tiny(
    config: &mmslam::config::Config,
    threads: usize,
    dir: &std::path::Path,
) -> (
    mmslam::pipeline::RunOutput,
    std::collections::BTreeMap<String, Vec<u8>>,
) {
    use mmslam::bag::{RoleOverrides, SensorStream};
    use mmslam::output::run::{RunContext, write_all};
    use mmslam::pipeline::{RunOptions, run};
    use mmslam::report::Reporter;
    let bag = testdata("tiny/tiny.mcap");
    let rig = mmslam::calib::Rig::load(&testdata("tiny/rig.toml")).unwrap();
    let options = RunOptions::default();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let out = pool.install(|| {
        let mut reporter = Reporter::new();
        let stream =
            SensorStream::open(&bag, Some(&rig), &RoleOverrides::default(), &mut reporter).unwrap();
        let out = run(&stream, config, &options, &mut reporter, &mut |_| {}).unwrap();
        let input_digest = mmslam::output::run::input_digest(&stream.source().files()).unwrap();
        let ctx = RunContext {
            input: &bag,
            input_digest: &input_digest,
            source: stream.source(),
            config,
            options: &options,
            reporter: &reporter,
            with_timings: false,
        };
        let written = write_all(dir, &out, &ctx).unwrap();
        assert!(written.iter().all(|p| p.exists()));
        out
    });
    let files = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    (out, files)
}

/// `<$env or data/<default>>/<name>/` when it holds the bag and its ground truth.
pub fn scenario_dir(env: &str, default: &str, name: &str) -> Option<PathBuf> {
    let root = std::env::var(env)
        .map(PathBuf::from)
        .unwrap_or_else(|_| repo_dir().join("data").join(default));
    let dir = root.join(name);
    let found = dir.join(format!("{name}.bag")).is_file() && dir.join("gt.tum").is_file();
    if !found {
        eprintln!(
            "notice: no simulator scenario {} (bash scripts/gen_scenarios.sh)",
            dir.display()
        );
    }
    found.then_some(dir)
}
