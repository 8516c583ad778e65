//! MCAP container (ROS 1 or CDR payloads): open, read every message, decode by topic type,
//! detect roles, iterate the sensor stream.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = mmslam_fuzz::temp_file("input.mcap", data);
    mmslam_fuzz::exercise_bag(&path);
});
