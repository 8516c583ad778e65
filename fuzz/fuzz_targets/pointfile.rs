//! Point files (`mmslam eval` map references): the first input byte picks PLY, PCD or text.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    let name = ["input.ply", "input.pcd", "input.xyz"][usize::from(sel % 3)];
    let path = mmslam_fuzz::temp_file(name, rest);
    let _ = mmslam::io::pointfile::read_xyz(&path);
});
