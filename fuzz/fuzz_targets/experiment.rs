//! `experiment.toml`: parsing, then the plausibility guards `process` applies to it.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use shockdic::pipeline::ExperimentInfo;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("experiment.toml");
    if let Ok(info) = ExperimentInfo::parse(text, path) {
        let _ = info.check_plausible(path);
    }
});
