//! Image readers: any bytes as a frame file. `read_frame` and `FrameStack` take paths, so the
//! bytes go to a file in a per-process temporary folder (on /dev/shm where it exists).
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use shockdic::io::{read_frame, FrameStack};

/// Frames decoded from one stack at most (each decode re-reads the file).
const MAX_FRAMES: usize = 4;

fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        let dir = base.join(format!("shockdic-fuzz-image-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch folder");
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    // The first byte picks the file name's extension (a reader may dispatch on it).
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let ext = ["tif", "tiff", "png", "jpg", "bmp"][usize::from(pick) % 5];
    let path = scratch().join(format!("frame.{ext}"));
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
});
