//! Reading the folders `report` reduces: a `process` results folder or a `simulate` output
//! folder, into a [`meso::Fields`](crate::meso::Fields), the macroscale profile and its
//! metrics.
//!
//! - `process`: `OUT/fields/` (or `OUT/fields.h5`) with `t`, `x`, `y`, `Vz`, `status` and,
//!   when present, `Vz_filtered`, `Vx`, `Vy`; `OUT/profile.csv` (`t,ufs`); `OUT/report.json`.
//!   A point-frame is valid where `status` is 0 and Vz is finite.
//! - `simulate`: the folder is itself a bundle with `free_surface` `[times, nodes, 4]`
//!   (v_normal, v_transverse, u_normal, u_transverse), `time_s`, `surface_x0_m`;
//!   `profile.csv`; `summary.json` with the profile's metrics under `metrics`. The free
//!   surface is a line of points (`grid = [1, nodes]`), its transverse velocity is `Vx`.
//!
//! Only the arrays the statistics use are read, each moved out of the bundle without a copy,
//! so the peak memory stays well below the bundle's size on disk.

use std::path::{Path, PathBuf};

use ndarray::ArrayD;

use crate::io::bundle::{open_bundle, ArrayData, Bundle};
use crate::io::Table;
use crate::meso::Fields;
use crate::metrics::ShockMetrics;
use crate::{Error, Result};

/// What produced a results folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    /// `shockdic process` (measured or rendered frames through the DIC chain).
    Process,
    /// `shockdic simulate` (the 2-D solver's free surface).
    Simulate,
}

/// One results folder, read.
#[derive(Debug, Clone)]
pub struct Source {
    /// The folder.
    pub dir: PathBuf,
    /// A short name for tables (the folder's name, or its parent's for `…/process`).
    pub name: String,
    /// What produced it.
    pub kind: SourceKind,
    /// The velocity fields.
    pub fields: Fields,
    /// Macroscale profile: times, s.
    pub profile_t_s: Vec<f64>,
    /// Macroscale profile: normal free-surface velocity, m/s.
    pub profile_ufs_mps: Vec<f64>,
    /// The profile's metrics (`report.json`, or `summary.json`'s `metrics`).
    pub metrics: ShockMetrics,
    /// The same metrics as written, for `stats.json` (keys kept as they are on disk).
    pub metrics_json: serde_json::Value,
}

/// A JSON file, its errors naming the file.
pub(crate) fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::format(path, format!("not valid JSON: {e}")))
}

/// An array as a flat row-major `f64` vector and its shape, moved out of the bundle.
fn take_f64(b: &Bundle, name: &str) -> Result<(Vec<f64>, Vec<usize>)> {
    let a = b.read(name)?;
    let shape = a.shape().to_vec();
    let flat = |a: ArrayD<f64>| -> Vec<f64> {
        if a.is_standard_layout() {
            a.into_raw_vec_and_offset().0
        } else {
            a.iter().copied().collect()
        }
    };
    let v = match a {
        ArrayData::F64(a) => flat(a),
        other => flat(other.to_f64()),
    };
    Ok((v, shape))
}

fn expect_shape(b: &Bundle, name: &str, got: &[usize], want: &[usize]) -> Result<()> {
    if got != want {
        return Err(Error::format(
            b.path(),
            format!("dataset `{name}` has shape {got:?}, expected {want:?}"),
        ));
    }
    Ok(())
}

fn profile(path: &Path) -> Result<(Vec<f64>, Vec<f64>)> {
    let table = Table::read(path)?;
    let t = table.column_f64("t").map_err(|e| e.in_file(path))?;
    let u = table.column_f64("ufs").map_err(|e| e.in_file(path))?;
    Ok((t, u))
}

fn metrics_from(value: &serde_json::Value, path: &Path) -> Result<ShockMetrics> {
    serde_json::from_value(value.clone()).map_err(|e| {
        Error::format(
            path,
            format!("not the metrics of `shockdic metrics --json`: {e}"),
        )
    })
}

pub(crate) fn source_name(dir: &Path) -> String {
    let base = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    match base(dir) {
        Some(n) if n == "process" || n == "out" => dir
            .parent()
            .and_then(base)
            .map_or(n.clone(), |p| format!("{p}/{n}")),
        Some(n) => n,
        None => dir.display().to_string(),
    }
}

/// Open the fields bundle of a `process` folder (`fields/` or `fields.h5`).
pub fn process_bundle(dir: &Path) -> Result<Bundle> {
    let npy = dir.join("fields");
    let h5 = dir.join("fields.h5");
    if npy.is_dir() {
        open_bundle(&npy)
    } else if h5.is_file() {
        open_bundle(&h5)
    } else {
        Err(Error::format(
            dir,
            "no fields bundle (fields/ or fields.h5): not a `shockdic process` results folder",
        ))
    }
}

/// Read a `process` or `simulate` results folder.
pub fn load(dir: &Path) -> Result<Source> {
    if !dir.is_dir() {
        return Err(Error::format(
            dir,
            "not a folder: give a `shockdic process` or `shockdic simulate` output folder",
        ));
    }
    if dir.join("report.json").is_file()
        || dir.join("fields").is_dir()
        || dir.join("fields.h5").is_file()
    {
        load_process(dir)
    } else if dir.join("summary.json").is_file() {
        load_simulate(dir)
    } else {
        Err(Error::format(
            dir,
            "neither a `shockdic process` results folder (fields/, profile.csv, report.json) nor a \
             `shockdic simulate` output folder (free_surface.npy, profile.csv, summary.json)",
        ))
    }
}

fn load_process(dir: &Path) -> Result<Source> {
    let b = process_bundle(dir)?;
    let (t, tshape) = take_f64(&b, "t")?;
    if tshape.len() != 1 {
        return Err(Error::format(
            b.path(),
            format!("`t` has shape {tshape:?}, expected [frames]"),
        ));
    }
    let (x, xshape) = take_f64(&b, "x")?;
    if xshape.len() != 2 {
        return Err(Error::format(
            b.path(),
            format!("`x` has shape {xshape:?}, expected [rows, columns]"),
        ));
    }
    let (ny, nx) = (xshape[0], xshape[1]);
    let (y, yshape) = take_f64(&b, "y")?;
    expect_shape(&b, "y", &yshape, &xshape)?;
    let nt = t.len();
    let want = [nt, ny, nx];
    let (vz, s) = take_f64(&b, "Vz")?;
    expect_shape(&b, "Vz", &s, &want)?;
    let status = b.read("status")?;
    expect_shape(&b, "status", status.shape(), &want)?;
    let valid: Vec<bool> = match &status {
        ArrayData::U8(a) => a
            .iter()
            .zip(&vz)
            .map(|(&s, v)| s == 0 && v.is_finite())
            .collect(),
        other => other
            .to_f64()
            .iter()
            .zip(&vz)
            .map(|(&s, v)| s == 0.0 && v.is_finite())
            .collect(),
    };
    drop(status);
    let optional = |name: &str| -> Result<Option<Vec<f64>>> {
        if b.info(name).is_err() {
            return Ok(None);
        }
        let (v, s) = take_f64(&b, name)?;
        expect_shape(&b, name, &s, &want)?;
        Ok(Some(v))
    };
    let fields = Fields {
        t_s: t,
        grid: [ny, nx],
        x_m: x,
        y_m: y,
        vz_mps: vz,
        vz_filtered_mps: optional("Vz_filtered")?,
        vx_mps: optional("Vx")?,
        vy_mps: optional("Vy")?,
        valid,
    };
    fields.validate().map_err(|e| e.in_file(b.path()))?;
    let ppath = dir.join("profile.csv");
    let (pt, pu) = profile(&ppath)?;
    let rpath = dir.join("report.json");
    let metrics_json = read_json(&rpath)?;
    let metrics = metrics_from(&metrics_json, &rpath)?;
    Ok(Source {
        dir: dir.to_path_buf(),
        name: source_name(dir),
        kind: SourceKind::Process,
        fields,
        profile_t_s: pt,
        profile_ufs_mps: pu,
        metrics,
        metrics_json,
    })
}

fn load_simulate(dir: &Path) -> Result<Source> {
    let b = open_bundle(dir)?;
    let (t, tshape) = take_f64(&b, "time_s")?;
    if tshape.len() != 1 {
        return Err(Error::format(
            b.path(),
            format!("`time_s` has shape {tshape:?}, expected [times]"),
        ));
    }
    let (x0, _) = take_f64(&b, "surface_x0_m")?;
    let (fs, shape) = take_f64(&b, "free_surface")?;
    expect_shape(&b, "free_surface", &shape, &[t.len(), x0.len(), 4])?;
    let nt = t.len();
    let np = x0.len();
    let mut vz = Vec::with_capacity(nt * np);
    let mut vx = Vec::with_capacity(nt * np);
    for rec in fs.chunks_exact(4) {
        vz.push(rec[0]);
        vx.push(rec[1]);
    }
    drop(fs);
    let valid = vz
        .iter()
        .zip(&vx)
        .map(|(a, b)| a.is_finite() && b.is_finite())
        .collect();
    let fields = Fields {
        t_s: t,
        grid: [1, np],
        x_m: x0,
        y_m: vec![0.0; np],
        vz_mps: vz,
        vz_filtered_mps: None,
        vx_mps: Some(vx),
        vy_mps: None,
        valid,
    };
    fields.validate().map_err(|e| e.in_file(b.path()))?;
    let ppath = dir.join("profile.csv");
    let (pt, pu) = profile(&ppath)?;
    let spath = dir.join("summary.json");
    let summary = read_json(&spath)?;
    let metrics_json = summary
        .get("metrics")
        .cloned()
        .unwrap_or(serde_json::Value::Null);
    if metrics_json.is_null() {
        let why = summary
            .get("metrics_error")
            .and_then(|v| v.as_str())
            .unwrap_or("no `metrics` key");
        return Err(Error::format(
            &spath,
            format!(
                "the simulation's profile has no shock metrics ({why}): nothing to report against"
            ),
        ));
    }
    let metrics = metrics_from(&metrics_json, &spath)?;
    Ok(Source {
        dir: dir.to_path_buf(),
        name: source_name(dir),
        kind: SourceKind::Simulate,
        fields,
        profile_t_s: pt,
        profile_ufs_mps: pu,
        metrics,
        metrics_json,
    })
}
