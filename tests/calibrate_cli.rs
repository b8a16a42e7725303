//! `shockdic calibrate` end to end: rendered views written as TIFFs to a temp dir.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;
use shockdic::calibration::{CalibrationFile, Target};
use shockdic::io::Frame;
use shockdic::synthetic::dots::{self, DotsRenderConfig};

fn target_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/grid-9x9-2mm.toml")
}

fn save(frame: &Frame, path: &Path) {
    shockdic::io::write_frame_tiff(path, frame).unwrap();
}

/// Render `n` study-like stereo views into `dir/cam0`, `dir/cam1`; returns the rig.
fn write_views(dir: &Path, n: usize, seed: u64) -> dots::StereoRig {
    write_views_bits(dir, n, seed, 8)
}

fn write_views_bits(dir: &Path, n: usize, seed: u64, bit_depth: u8) -> dots::StereoRig {
    let rig = dots::study_like_rig(seed);
    let t = Target::load(&target_path()).unwrap();
    let poses = dots::random_poses(&t, &rig.cameras, n, &rig.sampling).unwrap();
    let cfg = DotsRenderConfig {
        bit_depth,
        ..Default::default()
    };
    let views = dots::render_views(&rig.cameras, &poses, &t, &cfg).unwrap();
    for c in 0..2 {
        std::fs::create_dir_all(dir.join(format!("cam{c}"))).unwrap();
    }
    for v in &views {
        for (c, f) in v.frames.iter().enumerate() {
            save(f, &dir.join(format!("cam{c}")).join(&v.name));
        }
    }
    rig
}

fn calibrate(dir: &Path, out: &Path) -> Command {
    let mut cmd = Command::cargo_bin("shockdic").unwrap();
    cmd.arg("--quiet")
        .arg("calibrate")
        .arg(dir)
        .arg("--target")
        .arg(target_path())
        .arg("-o")
        .arg(out)
        .args(["--free-dist", "k1"]);
    cmd
}

/// fx from 8 views of the study-like rig: σ(fx)/fx ≈ 5e-4; 0.5 % leaves room for any seed.
const CLI_FX_REL: f64 = 5e-3;

#[test]
fn stereo_calibration_writes_calib_json_and_skips_a_blank_view() {
    let tmp = tempfile::tempdir().unwrap();
    let rig = write_views(tmp.path(), 8, 3);
    // A view with no grid in cam1: skipped with a warning naming it.
    let blank = Frame {
        data: vec![200.0; 400 * 250],
        ..Frame::zeros(400, 250, 8)
    };
    let t = Target::load(&target_path()).unwrap();
    let extra = dots::random_poses(&t, &rig.cameras, 1, &rig.sampling).unwrap()[0];
    let f0 = dots::render_view(
        &rig.cameras[0].0,
        &extra,
        &t,
        &DotsRenderConfig::default(),
        99,
    )
    .unwrap();
    save(&f0, &tmp.path().join("cam0/view_zz.tif"));
    save(&blank, &tmp.path().join("cam1/view_zz.tif"));
    let out = tmp.path().join("calib.json");
    calibrate(tmp.path(), &out)
        .assert()
        .success()
        .stderr(predicate::str::contains("view_zz.tif: skipped"));
    let text = std::fs::read_to_string(&out).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    // Fixed public keys.
    for k in ["fx", "fy", "cx", "cy", "skew", "dist", "width", "height"] {
        assert!(v["cameras"][0].get(k).is_some(), "missing cameras[0].{k}");
    }
    assert_eq!(v["cameras"][1]["dist"].as_array().unwrap().len(), 5);
    assert_eq!(v["stereo"]["R"].as_array().unwrap().len(), 3);
    assert_eq!(v["stereo"]["T"].as_array().unwrap().len(), 3);
    assert!(v["rms_px"].as_f64().unwrap() < 0.05);
    assert_eq!(v["views"].as_array().unwrap().len(), 8);
    assert_eq!(v["views"][0]["file"], "view_000.tif");
    assert_eq!(v["views"][0]["rms_px"].as_array().unwrap().len(), 2);
    let c = CalibrationFile::load(&out).unwrap();
    for k in 0..2 {
        let rel = c.cameras[k].fx / rig.cameras[k].0.fx - 1.0;
        assert!(rel.abs() < CLI_FX_REL, "cam{k} fx rel err {rel}");
    }
    let baseline = rig.cameras[1].1.translation.norm();
    assert!((c.stereo.unwrap().baseline_m() / baseline - 1.0).abs() < CLI_FX_REL);
}

#[test]
fn single_camera_has_no_stereo_block() {
    // 10-bit frames (16-bit TIFF samples with MaxSampleValue = 1023), as the HPV-X2 writes.
    let tmp = tempfile::tempdir().unwrap();
    let rig = write_views_bits(tmp.path(), 5, 4, 10);
    std::fs::remove_dir_all(tmp.path().join("cam1")).unwrap();
    let out = tmp.path().join("calib.json");
    calibrate(tmp.path(), &out)
        .args(["--cameras", "1"])
        .assert()
        .success();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["cameras"].as_array().unwrap().len(), 1);
    assert!(v.get("stereo").is_none());
    assert_eq!(v["views"][0]["rms_px"].as_array().unwrap().len(), 1);
    let fx = v["cameras"][0]["fx"].as_f64().unwrap();
    assert!(
        (fx / rig.cameras[0].0.fx - 1.0).abs() < CLI_FX_REL,
        "fx {fx}"
    );
}

#[test]
fn fewer_than_three_views_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    write_views(tmp.path(), 2, 5);
    calibrate(tmp.path(), &tmp.path().join("c.json"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("usable view"));
}

#[test]
fn unreadable_image_exits_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    write_views(tmp.path(), 3, 6);
    std::fs::write(tmp.path().join("cam1/view_001.tif"), b"not a tiff").unwrap();
    calibrate(tmp.path(), &tmp.path().join("c.json"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("view_001.tif"));
}

#[test]
fn differing_sizes_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    write_views(tmp.path(), 3, 8);
    save(
        &Frame::zeros(320, 250, 8),
        &tmp.path().join("cam0/view_002.tif"),
    );
    calibrate(tmp.path(), &tmp.path().join("c.json"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("view_002.tif").and(predicate::str::contains("320x250")));
}

/// `--free-dist auto` (the default) on the study-like rig, whose cameras have k1 = 0.3 and
/// −0.2 and no other distortion: the terms the views cannot determine (k2, p1, p2: at this
/// focal length each moves the image corner by well under its own σ) are fixed at 0 and
/// named, and the calibration stays within the same fx and baseline tolerance.
#[test]
fn free_dist_auto_fixes_the_undetermined_terms_and_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let rig = write_views(tmp.path(), 8, 3);
    let out = tmp.path().join("calib.json");
    let assert = Command::cargo_bin("shockdic")
        .unwrap()
        .arg("calibrate")
        .arg(tmp.path())
        .arg("--target")
        .arg(target_path())
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    let c = CalibrationFile::load(&out).unwrap();
    assert!(!c.notes.is_empty(), "no term fixed; stderr: {stderr}");
    for n in &c.notes {
        assert!(n.contains("--free-dist auto fixed"), "{n}");
        assert!(stderr.contains(n.as_str()), "note not on stderr: {n}");
    }
    // k2 is 0 in both true cameras and not determined by 8 views through a 1.7° field.
    assert!(
        !c.free_distortion.iter().any(|t| t == "k2"),
        "{:?}",
        c.free_distortion
    );
    for cam in &c.cameras {
        for k in 0..5 {
            let fixed = !c
                .free_distortion
                .iter()
                .any(|t| t == ["k1", "k2", "p1", "p2", "k3"][k]);
            if fixed {
                assert_eq!(cam.dist[k], 0.0);
            }
        }
    }
    assert!(
        !c.warnings.iter().any(|w| w.contains("poorly determined")),
        "{:?}",
        c.warnings
    );
    for k in 0..2 {
        let rel = c.cameras[k].fx / rig.cameras[k].0.fx - 1.0;
        assert!(rel.abs() < CLI_FX_REL, "cam{k} fx rel err {rel}");
    }
    let baseline = rig.cameras[1].1.translation.norm();
    assert!((c.stereo.unwrap().baseline_m() / baseline - 1.0).abs() < CLI_FX_REL);
}
