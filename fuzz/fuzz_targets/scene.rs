//! Scene TOML: the solver's `Scene` and the renderer's `RenderScene` (the same file feeds
//! both), then the derived quantities `synth` computes right after loading.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use shockdic::solver::scene::Scene;
use shockdic::synthetic::scene::RenderScene;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = Scene::from_toml_str(text);
    if let Ok(scene) = RenderScene::parse(text, Path::new("scene.toml")) {
        let _ = scene.frame_times();
        let _ = scene.fx_px();
    }
});
