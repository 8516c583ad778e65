//! `mmslam.toml` parsing and validation, and printing a parsed config back.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mmslam::config::Config;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = Config::from_toml_str(text) {
        let _ = cfg.to_toml_string();
    }
});
