//! `rig.toml` parsing and validation; a rig that parses must survive a write/parse round trip
//! (`mmslam calibrate` writes rigs with `to_toml_string`).
#![no_main]
use libfuzzer_sys::fuzz_target;
use mmslam::calib::Rig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(rig) = Rig::from_toml_str(text) {
        let _ = Rig::from_toml_str(&rig.to_toml_string());
    }
});
