//! Registers two point files with our GICP and prints the result as JSON (used by
//! `scripts/compare_small_gicp.py`).
//!
//! `cargo run --release --example gicp_pair -- TARGET SOURCE [--voxel 0.25] [--max-corr 1.0]
//!  [--schedule] [--init "16 numbers, row-major"]`
//! Without `--schedule` one stage at `--voxel` (the small_gicp reference setting); with it the
//! default coarse-to-fine schedule of `GicpParams`.

use mmslam::io::pointfile::read_xyz;
use mmslam::registration::gicp::{self, GicpParams, Stage};
use nalgebra::{Matrix4, Rotation3, Translation3, UnitQuaternion};
use std::path::Path;

fn parse_init(s: &str) -> anyhow::Result<mmslam::geom::Pose> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    anyhow::ensure!(v.len() == 16, "--init needs 16 numbers");
    let m = Matrix4::from_row_slice(&v);
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Ok(mmslam::geom::Pose::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(args.len() >= 2, "usage: gicp_pair TARGET SOURCE [options]");
    let (mut voxel, mut max_corr, mut schedule, mut init) =
        (0.25, 1.0, false, mmslam::geom::Pose::identity());
    let mut i = 2;
    while i < args.len() {
        let val = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--voxel" => voxel = val.parse()?,
            "--max-corr" => max_corr = val.parse()?,
            "--init" => init = parse_init(&val)?,
            "--schedule" => {
                schedule = true;
                i -= 1;
            }
            other => anyhow::bail!("unknown option {other}"),
        }
        i += 2;
    }
    let target = read_xyz(Path::new(&args[0]))?;
    let source = read_xyz(Path::new(&args[1]))?;
    let mut params = GicpParams::default();
    if !schedule {
        params.stages = vec![Stage {
            voxel_size_m: voxel,
            max_correspondence_distance_m: max_corr,
        }];
    }
    let r = gicp::align(&target, &source, &init, &params)?;
    let m = r.target_from_source.to_homogeneous();
    let rows: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| m[(i, j)]).collect())
        .collect();
    let out = serde_json::json!({
        "T_target_source": rows,
        "converged": r.converged,
        "iterations": r.iterations,
        "num_inliers": r.num_inliers,
        "fitness": r.fitness,
        "rmse_m": r.rmse_m,
        "min_eigenvalue": r.min_eigenvalue,
        "condition_number": r.condition_number,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
