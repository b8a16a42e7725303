//! Image readers: any bytes as a frame file. `read_frame` and `FrameStack` take paths, so the
//! bytes go to a per-process file on /dev/shm (or in the temporary folder), removed after
//! each input.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use shockdic::io::{read_frame, FrameStack};

/// Frames decoded from one stack at most (each decode re-reads the file).
const MAX_FRAMES: usize = 4;

/// The scratch folder: /dev/shm where it exists (a RAM disk), else the temporary folder.
fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        if std::path::Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        }
    })
}

fuzz_target!(|data: &[u8]| {
    // The first byte picks the file name's extension (a reader may dispatch on it).
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let ext = ["tif", "tiff", "png", "jpg", "bmp"][usize::from(pick) % 5];
    // One file per process (libFuzzer's fork mode runs several), removed after each input.
    let path = scratch().join(format!("shockdic-fuzz-image-{}.{ext}", std::process::id()));
    std::fs::write(&path, bytes).expect("write scratch file");
    let _ = read_frame(&path);
    if let Ok(stack) = FrameStack::open(&path) {
        for i in 0..stack.len().min(MAX_FRAMES) {
            let _ = stack.frame(i);
        }
        for frame in stack.iter().take(MAX_FRAMES) {
            let _ = frame;
        }
    }
    let _ = std::fs::remove_file(&path);
});
