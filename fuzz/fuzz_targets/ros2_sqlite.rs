//! rosbag2 sqlite3 storage: a bare `.db3` file through the bag reader.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = mmslam_fuzz::temp_file("input.db3", data);
    mmslam_fuzz::exercise_bag(&path);
});
