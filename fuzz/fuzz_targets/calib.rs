//! `calib.json`: parsing and validation, then the stereo pose `process` builds from it.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use shockdic::calibration::CalibrationFile;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(calib) = CalibrationFile::parse(text, Path::new("calib.json")) {
        let _ = calib.stereo_pose();
    }
});
