//! Inputs the fuzz targets of `fuzz/` (and the review of the parsers they drive) turned up:
//! each once panicked, exhausted memory or was silently accepted; each must now be an `Err`
//! naming the problem. See docs/DEVELOPMENT.md, "Fuzzing".
use std::path::Path;

use shockdic::calibration::{CalibrationFile, Target};
use shockdic::synthetic::scene::RenderScene;

/// A valid stereo calib.json (what `synth` writes for a 32×24 rig at 15.6°).
const CALIB: &str = r#"{
  "cameras": [
    {"fx": 13660.7, "fy": 13660.7, "cx": 15.5, "cy": 11.5, "skew": 0.0,
     "dist": [0.0, 0.0, 0.0, 0.0, 0.0], "width": 32, "height": 24},
    {"fx": 13660.7, "fy": 13660.7, "cx": 15.5, "cy": 11.5, "skew": 0.0,
     "dist": [0.0, 0.0, 0.0, 0.0, 0.0], "width": 32, "height": 24}
  ],
  "stereo": {
    "R": [[0.9631625667976583, 0.0, 0.26891982061526576],
          [0.0, 1.0, 0.0],
          [-0.26891982061526576, 0.0, 0.9631625667976581]],
    "T": [-0.2571545784633479, 0.0, 0.035225795499739476]
  },
  "rms_px": 0.0,
  "views": [],
  "std": {"cameras": []},
  "stereo_angle_deg": 15.6
}"#;

const R_LINE: &str = r#""R": [[0.9631625667976583, 0.0, 0.26891982061526576],
          [0.0, 1.0, 0.0],
          [-0.26891982061526576, 0.0, 0.9631625667976581]]"#;

fn calib(text: &str) -> shockdic::Result<CalibrationFile> {
    CalibrationFile::parse(text, Path::new("calib.json"))
}

#[test]
fn the_reference_calib_json_parses() {
    let c = calib(CALIB).unwrap();
    assert!(c.stereo_pose().unwrap().is_some());
}

/// det(R) = 1 but R is a stretch, not a rotation: once taken as the stereo pose.
#[test]
fn a_stereo_r_that_is_not_orthogonal_is_refused() {
    assert!(CALIB.contains(R_LINE));
    let text = CALIB.replace(
        R_LINE,
        r#""R": [[2.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]]"#,
    );
    let e = calib(&text).unwrap_err().to_string();
    assert!(e.contains("calib.json") && e.contains("stereo.R"), "{e}");
}

/// A baseline of 1e999 (beyond f64): refused by the JSON reader, not read as infinity
/// (`to_pose` also refuses a non-finite T built in code).
#[test]
fn a_stereo_t_out_of_range_is_refused() {
    let text = CALIB.replace("-0.2571545784633479", "-1e999");
    let e = calib(&text).unwrap_err().to_string();
    assert!(e.contains("calib.json"), "{e}");
}

fn target(rows: &str, cols: &str, markers: &str) -> String {
    format!(
        "rows = {rows}\ncols = {cols}\nspacing = 1e-3\ndot_diameter = 0.5e-3\ndark_dots = true\n\
         marker_diameter = 0.7e-3\nmarkers = {markers}\n"
    )
}

#[test]
fn the_reference_target_parses() {
    let t = Target::parse(
        &target("7", "7", "[[2, 2], [2, 4], [5, 2]]"),
        Path::new("t.toml"),
    );
    assert_eq!(t.unwrap().points().len(), 49);
}

/// rows × cols overflowing usize (2^33 × 2^31): the marker list was indexed out of bounds
/// (a panic in `marker_set`); grids of 10^6 × 10^6 and 10^4 × 10^4 dots exhausted memory
/// (both replayed on the fuzz target built before the fix).
#[test]
fn a_target_too_large_to_hold_is_refused() {
    for (rows, cols) in [
        ("8589934592", "2147483648"),
        ("1000000", "1000000"),
        ("10000", "10000"),
        ("3", "1001"),
    ] {
        let text = target(rows, cols, "[[0, 0], [0, 2], [2, 0]]");
        let e = Target::parse(&text, Path::new("t.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("dots a side"), "{e}");
    }
}

/// width × height overflowing usize wrapped to a small number and passed the 16 Mpx limit.
#[test]
fn a_scene_whose_image_size_overflows_is_refused() {
    let scene = "[cameras]\ncount = 1\nwidth_px = 4294967296\nheight_px = 4294967296\n\
                 scale_m_per_px = 70e-6\n[speckle]\nsize_px = 5.0\ndensity = 0.03\n\
                 [frames]\ncount = 3\ninterval_s = 100e-9\nfirst_frame_time_s = 0.0\n\
                 [motion]\nsource = \"plane_wave\"\nplateau_mps = 500.0\n\
                 arrival_time_s = 0.4e-6\nrise_time_s = 200e-9\n";
    let e = RenderScene::parse(scene, Path::new("scene.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("16 Mpx"), "{e}");
    let ok = scene.replace("4294967296", "64");
    RenderScene::parse(&ok, Path::new("scene.toml")).unwrap();
}
