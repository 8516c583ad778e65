//! Trajectory files for `mmslam eval`: TUM, KITTI (with a times file) and EuRoC CSV.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mmslam::eval::read;

fuzz_target!(|data: &[u8]| {
    let path = mmslam_fuzz::temp_file("input.txt", data);
    let _ = read::read_tum(&path);
    let _ = read::read_euroc_csv(&path);
    if let Ok(k) = read::read_kitti(&path, None) {
        let _ = read::read_times(&path, k.poses.len());
    }
});
