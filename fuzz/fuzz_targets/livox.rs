//! `livox_ros_driver2/msg/CustomMsg` payloads: the first input byte picks the wire format (even: CDR, odd: ROS 1),
//! the rest is the message.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Some((enc, payload)) = mmslam_fuzz::encoding_and_payload(data) {
        mmslam_fuzz::decode_payload(payload, "livox_ros_driver2/msg/CustomMsg", &enc);
    }
});
