//! ROS 1 bag: the bag reader (open, messages, decode, roles, sensor stream) and the eval
//! reader of pose topics (`mmslam eval --bag`) on every topic of the bag.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = mmslam_fuzz::temp_file("input.bag", data);
    mmslam_fuzz::exercise_bag(&path);
    let mut topics: Vec<String> = match mmslam::bag::open(&path) {
        Ok(src) => src.topics().iter().map(|t| t.name.clone()).collect(),
        Err(_) => Vec::new(),
    };
    topics.push("/pose".into());
    for topic in &topics {
        let _ = mmslam::eval::bag::read_bag_topic(&path, topic);
    }
});
