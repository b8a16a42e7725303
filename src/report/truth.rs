//! `report --truth`: the truth fields of a rendered (`shockdic synth`) experiment at the
//! material points a `process` run measured, so that every statistic can be computed from
//! both and compared.
//!
//! Reads only files — `EXPDIR/truth/fields` (or `fields.h5`: `x`, `y`, `t`, `Vx`, `Vy`, `Vz` on
//! a regular grid of the renderer's specimen frame), `EXPDIR/truth/rig.json` (specimen → cam0
//! of the true cameras) and `OUT/process.json` (`specimen_to_cam0` of the measured frame) —
//! and never calls the renderer. A measured point's reference position `X` is mapped through
//! cam0 into the renderer's frame, `X_t = R_tᵀ (R_s X + T_s − T_t)`, the truth is interpolated
//! bilinearly there, and truth vectors are rotated into the measured frame by `R_sᵀ R_t`, so
//! calibration errors count as errors. The truth is sampled every frame at every point that is
//! valid in the measurement (and inside the truth grid).

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

use super::input::read_json;
use crate::io::bundle::open_bundle;
use crate::meso::Fields;
use crate::{Error, Result};

fn mat(v: &serde_json::Value, path: &Path, what: &str) -> Result<Matrix3<f64>> {
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = v[i][j]
                .as_f64()
                .ok_or_else(|| Error::format(path, format!("{what}: expected a 3×3 rotation")))?;
        }
    }
    Ok(m)
}

fn vec3(v: &serde_json::Value, path: &Path, what: &str) -> Result<Vector3<f64>> {
    let g = |i: usize| {
        v[i].as_f64()
            .ok_or_else(|| Error::format(path, format!("{what}: expected 3 numbers")))
    };
    Ok(Vector3::new(g(0)?, g(1)?, g(2)?))
}

/// Where the truth of a `process` folder is: `--truth DIR` when given, else the `truth/`
/// folder beside `OUT` (the default `EXPDIR/process/` layout), else `EXPDIR/truth` of the
/// experiment path recorded in the fields bundle.
pub fn find_truth(out: &Path, given: Option<&Path>) -> Result<PathBuf> {
    if let Some(d) = given {
        return if d.join("rig.json").is_file() {
            Ok(d.to_path_buf())
        } else if d.join("truth").join("rig.json").is_file() {
            Ok(d.join("truth"))
        } else {
            Err(Error::format(
                d,
                "no truth here: expected rig.json and fields/ as `shockdic synth` writes them in EXPDIR/truth",
            ))
        };
    }
    let mut candidates = Vec::new();
    if let Some(p) = out.parent() {
        candidates.push(p.join("truth"));
    }
    if let Ok(b) = super::input::process_bundle(out) {
        if let Some(crate::io::AttrValue::Text(e)) = b.attribute("experiment") {
            candidates.push(PathBuf::from(e).join("truth"));
        }
    }
    candidates
        .into_iter()
        .find(|c| c.join("rig.json").is_file())
        .ok_or_else(|| {
            Error::format(
                out,
                "--truth: no truth/ folder beside this results folder nor in the experiment it was processed from; give it as --truth EXPDIR/truth",
            )
        })
}

/// The truth at the measured points of `measured` (a `process` folder's fields): same grid,
/// times and validity, Vz/Vx/Vy from the truth, no filtered field.
pub fn truth_fields(measured: &Fields, out: &Path, truth: &Path) -> Result<Fields> {
    let ppath = out.join("process.json");
    let summary = read_json(&ppath)?;
    let rs = mat(
        &summary["specimen_to_cam0"]["R"],
        &ppath,
        "specimen_to_cam0.R",
    )?;
    let ts = vec3(
        &summary["specimen_to_cam0"]["T"],
        &ppath,
        "specimen_to_cam0.T",
    )?;
    let rig_path = truth.join("rig.json");
    let rig = read_json(&rig_path)?;
    let rt = mat(&rig["cameras"][0]["R"], &rig_path, "cameras[0].R")?;
    let tt = vec3(&rig["cameras"][0]["T"], &rig_path, "cameras[0].T")?;
    let to_measured = rs.transpose() * rt;
    let fpath = if truth.join("fields").is_dir() {
        truth.join("fields")
    } else {
        truth.join("fields.h5")
    };
    let b = open_bundle(&fpath)?;
    let gx = b.read_f64("x")?.iter().copied().collect::<Vec<f64>>();
    let gy = b.read_f64("y")?.iter().copied().collect::<Vec<f64>>();
    let gt = b.read_f64("t")?.iter().copied().collect::<Vec<f64>>();
    let nt = measured.frames();
    if gt.len() != nt
        || gt
            .iter()
            .zip(&measured.t_s)
            .any(|(a, b)| (a - b).abs() > 1e-6 * (b.abs() + 1e-9))
    {
        return Err(Error::format(
            &fpath,
            format!(
                "the truth has {} frame times that are not the measured record's {nt}: not the experiment these results come from",
                gt.len()
            ),
        ));
    }
    let (tnx, tny) = (gx.len(), gy.len());
    if tnx < 2 || tny < 2 {
        return Err(Error::format(
            &fpath,
            "the truth grid needs at least 2 × 2 points",
        ));
    }
    let read3 = |name: &str| -> Result<Vec<f64>> {
        let a = b.read_f64(name)?;
        if a.shape() != [nt, tny, tnx] {
            return Err(Error::format(
                &fpath,
                format!(
                    "`{name}` has shape {:?}, expected [{nt}, {tny}, {tnx}]",
                    a.shape()
                ),
            ));
        }
        Ok(a.iter().copied().collect())
    };
    let tv = [read3("Vx")?, read3("Vy")?, read3("Vz")?];
    let np = measured.points();
    // Bilinear weights of each measured point in the truth grid (None outside it).
    let dx = (gx[tnx - 1] - gx[0]) / (tnx - 1) as f64;
    let dy = (gy[tny - 1] - gy[0]) / (tny - 1) as f64;
    let weights: Vec<Option<(usize, usize, f64, f64)>> = (0..np)
        .map(|p| {
            let (x, y) = (measured.x_m[p], measured.y_m[p]);
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
            let z = 0.0; // the reference surface is the specimen plane
            let xm = Vector3::new(x, y, z);
            let xt = rt.transpose() * (rs * xm + ts - tt);
            let fi = (xt.x - gx[0]) / dx;
            let fj = (xt.y - gy[0]) / dy;
            if !(fi >= 0.0 && fj >= 0.0 && fi <= (tnx - 1) as f64 && fj <= (tny - 1) as f64) {
                return None;
            }
            let i = (fi.floor() as usize).min(tnx - 2);
            let j = (fj.floor() as usize).min(tny - 2);
            Some((i, j, fi - i as f64, fj - j as f64))
        })
        .collect();
    let mut out_v = [
        vec![f64::NAN; nt * np],
        vec![f64::NAN; nt * np],
        vec![f64::NAN; nt * np],
    ];
    let mut valid = vec![false; nt * np];
    for k in 0..nt {
        for (p, w) in weights.iter().enumerate() {
            let Some((i, j, a, c)) = *w else { continue };
            if !measured.valid[k * np + p] {
                continue;
            }
            let at = |f: &Vec<f64>| {
                let base = k * tny * tnx;
                let v00 = f[base + j * tnx + i];
                let v10 = f[base + j * tnx + i + 1];
                let v01 = f[base + (j + 1) * tnx + i];
                let v11 = f[base + (j + 1) * tnx + i + 1];
                (1.0 - c) * ((1.0 - a) * v00 + a * v10) + c * ((1.0 - a) * v01 + a * v11)
            };
            let v = to_measured * Vector3::new(at(&tv[0]), at(&tv[1]), at(&tv[2]));
            let q = k * np + p;
            out_v[0][q] = v.x;
            out_v[1][q] = v.y;
            out_v[2][q] = v.z;
            valid[q] = v.iter().all(|c| c.is_finite());
        }
    }
    let [vx, vy, vz] = out_v;
    let fields = Fields {
        t_s: measured.t_s.clone(),
        grid: measured.grid,
        x_m: measured.x_m.clone(),
        y_m: measured.y_m.clone(),
        vz_mps: vz,
        vz_filtered_mps: None,
        vx_mps: Some(vx),
        vy_mps: Some(vy),
        valid,
    };
    fields.validate().map_err(|e| e.in_file(&fpath))?;
    Ok(fields)
}

/// The window of the macroscale profile (`process.json`'s `window.extent_m`: x0, x1, y0, y1).
pub fn window_extent(out: &Path) -> Result<[f64; 4]> {
    let ppath = out.join("process.json");
    let summary = read_json(&ppath)?;
    let e = &summary["window"]["extent_m"];
    let g = |i: usize| {
        e[i].as_f64()
            .ok_or_else(|| Error::format(&ppath, "window.extent_m: expected 4 numbers"))
    };
    Ok([g(0)?, g(1)?, g(2)?, g(3)?])
}
