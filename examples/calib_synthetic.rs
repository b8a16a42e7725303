//! Render a synthetic stereo calibration set, calibrate it, print the errors against the
//! truth, and dump the detected dot centres for an independent check with OpenCV.
//!
//! ```text
//! cargo run --release --example calib_synthetic -- study 20 [dump.json]
//! cargo run --release --example calib_synthetic -- moderate 12 [dump.json]
//! ```
//! Environment: `WRITE_DIR=dir` also writes the views as TIFFs (dir/cam0, dir/cam1);
//! `SEED` (pose seed, default 7), `MIN_TILT`, `MAX_TILT` (degrees), `NOISE` (fraction of full scale), `CLEAN` (no
//! vignetting, 16-bit); `--mirrored` views the target from behind.
//! ```text
//! ```
use std::time::Instant;

use shockdic::calibration::{self, detect_views, CalibrationConfig, Target};
use shockdic::synthetic::dots::{self, DotsRenderConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("study");
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(20);
    let dump = args.get(3);
    let behind = args.iter().any(|a| a == "--mirrored");
    let seed: u64 = std::env::var("SEED")
        .ok()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(7);
    let mut rig = match which {
        "study" => dots::study_like_rig(seed),
        "moderate" => dots::moderate_rig(seed),
        other => anyhow::bail!("unknown rig {other} (study | moderate)"),
    };
    rig.sampling.from_behind = behind;
    if let Ok(t) = std::env::var("MAX_TILT") {
        rig.sampling.max_tilt_deg = t.parse()?;
    }
    if let Ok(t) = std::env::var("MIN_TILT") {
        rig.sampling.min_tilt_deg = t.parse()?;
    }
    let target = Target::load(std::path::Path::new("calib/targets/grid-9x9-2mm.toml"))?;
    let poses = dots::random_poses(&target, &rig.cameras, n, &rig.sampling)?;
    let t0 = Instant::now();
    let mut rcfg = DotsRenderConfig::default();
    if let Ok(t) = std::env::var("NOISE") {
        rcfg.noise_sigma = t.parse()?;
    }
    if std::env::var("CLEAN").is_ok() {
        rcfg.vignetting = 0.0;
        rcfg.light_gradient = 0.0;
        rcfg.bit_depth = 16;
    }
    let views = dots::render_views(&rig.cameras, &poses, &target, &rcfg)?;
    if let Ok(dir) = std::env::var("WRITE_DIR") {
        // Write the views as 8-bit TIFFs for `shockdic calibrate DIR`.
        for v in &views {
            for (c, f) in v.frames.iter().enumerate() {
                let d = std::path::Path::new(&dir).join(format!("cam{c}"));
                std::fs::create_dir_all(&d)?;
                shockdic::io::write_frame_tiff(d.join(&v.name), f)?;
            }
        }
    }
    eprintln!(
        "rendered {} views in {:.1} s",
        views.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut cfg = CalibrationConfig::default();
    if which == "study" {
        cfg.bundle.free_distortion = [true, false, false, false, false];
    }
    cfg.bundle.fix_principal_point = std::env::var("FIX_PP").is_ok();
    let t0 = Instant::now();
    let out = calibration::calibrate(&views, &target, &cfg)?;
    eprintln!(
        "calibrated in {:.1} s: {}",
        t0.elapsed().as_secs_f64(),
        out.solver
    );
    for w in out.skipped.iter().chain(&out.warnings) {
        eprintln!("warning: {w}");
    }
    let truth_s = rig.cameras[1].1;
    let est_s = out
        .stereo_pose()?
        .ok_or_else(|| anyhow::anyhow!("no stereo"))?;
    for (c, (tc, _)) in rig.cameras.iter().enumerate() {
        let e = &out.cameras[c];
        println!(
            "cam{c}: fx rel err {:+.2e}, fy rel err {:+.2e}, pp err {:.3} px, dist {:?} (true {:?}), σfx {:.2}",
            e.fx / tc.fx - 1.0,
            e.fy / tc.fy - 1.0,
            ((e.cx - tc.cx).powi(2) + (e.cy - tc.cy).powi(2)).sqrt(),
            e.dist,
            tc.dist,
            out.std.cameras[c].fx
        );
    }
    let rot_err = (est_s.rotation * truth_s.rotation.inverse())
        .angle()
        .to_degrees();
    println!(
        "stereo: |T| rel err {:+.2e}, rotation err {:.2e} deg, angle {:.4} deg; RMS {:.4} px",
        est_s.translation.norm() / truth_s.translation.norm() - 1.0,
        rot_err,
        out.stereo_angle_deg.unwrap_or(0.0),
        out.rms_px
    );
    if let Some(path) = dump {
        let pts = detect_views(&views, &target, &cfg.detect);
        let obj: Vec<[f64; 3]> = target.points().iter().map(|p| [p.x, p.y, p.z]).collect();
        let img: Vec<Vec<Vec<[f64; 2]>>> = pts
            .iter()
            .map(|v| {
                v.points
                    .iter()
                    .map(|p| {
                        p.as_ref()
                            .map(|q| q.iter().map(|u| [u.x, u.y]).collect())
                            .unwrap_or_default()
                    })
                    .collect()
            })
            .collect();
        // The same centres with their perspective bias removed (shockdic's final estimate),
        // to compare the adjustments alone.
        let stereo = out.stereo_pose()?.unwrap_or_default();
        let mut corrected = Vec::new();
        let mut k = 0;
        for v in &pts {
            if v.points.iter().any(|p| p.is_err()) {
                corrected.push(Vec::new());
                continue;
            }
            let r = &out.views[k];
            k += 1;
            let pose = calibration::Pose::from_rvec(r.rvec_rad.into(), r.tvec_m.into());
            let mut cams = Vec::new();
            for (c, p) in v.points.iter().enumerate() {
                let p = p.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?;
                let pc = if c == 0 { pose } else { stereo.compose(&pose) };
                let mut q = Vec::new();
                for (d, uv) in p.iter().enumerate() {
                    let b = shockdic::calibration::detect::centroid_bias_px(
                        &out.cameras[c],
                        &pc,
                        &target.points()[d],
                        target.diameter_of(d) / 2.0,
                    )
                    .ok_or_else(|| anyhow::anyhow!("bias"))?;
                    q.push([uv.x - b.x, uv.y - b.y]);
                }
                cams.push(q);
            }
            corrected.push(cams);
        }
        let truth: Vec<serde_json::Value> = rig
            .cameras
            .iter()
            .map(|(c, _)| serde_json::to_value(c))
            .collect::<Result<_, _>>()?;
        let j = serde_json::json!({
            "object_points": obj,
            "image_points": img,
            "image_points_corrected": corrected,
            "size": [rig.cameras[0].0.width, rig.cameras[0].0.height],
            "truth": {"cameras": truth, "stereo": calibration::StereoExtrinsics::from_pose(&truth_s)},
            "shockdic": out,
        });
        std::fs::write(path, serde_json::to_string(&j)?)?;
    }
    Ok(())
}
