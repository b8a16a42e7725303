//! Calibration-target TOML, then the dot positions and marker layout `calibrate` derives.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use shockdic::calibration::Target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(target) = Target::parse(text, Path::new("target.toml")) {
        let _ = target.points();
        let _ = target.marker_set();
        let _ = target.symmetries();
        for i in 0..target.len().min(4) {
            let _ = target.diameter_of(i);
        }
    }
});
