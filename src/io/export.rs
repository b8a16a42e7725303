//! Per-frame tables of a results bundle, as Vic-3D and MATLAB users read them.
//!
//! [`csv_per_frame`] writes one CSV per frame, `frame_0000.csv` … (four digits, more when
//! there are more than 10 000 frames), each with one row per grid point in the bundle's
//! order (row by row of the `[ny, nx]` grid: row 0 first, x growing along a row) and the
//! header
//!
//! ```text
//! x_m,y_m,z_m,U_m,V_m,W_m,Vx_mps,Vy_mps,Vz_mps,status
//! ```
//!
//! `x_m, y_m, z_m` are the point's reference position in the specimen frame (the `x`, `y`,
//! `z` maps), `U_m, V_m, W_m` its displacement and `Vx_mps, Vy_mps, Vz_mps` its velocity at
//! that frame, `status` the point-frame's code (0 ok; see the README's status table). A value
//! that is not a number (a failed point-frame) is written `NaN`, which MATLAB's `readtable`
//! and `readmatrix`, pandas and NumPy's `genfromtxt` read as NaN in a numeric column.
//! Numbers are written in the shortest form that reads back to the same `f64`.

use std::io::Write;
use std::path::{Path, PathBuf};

use ndarray::ArrayD;

use super::bundle::Bundle;
use crate::error::{Error, Result};

/// The header of every per-frame file.
pub const FRAME_CSV_HEADER: &str = "x_m,y_m,z_m,U_m,V_m,W_m,Vx_mps,Vy_mps,Vz_mps,status";

/// Write `dir/frame_NNNN.csv` for every frame of `bundle` (created if missing); returns the
/// files written. `progress` is called after each frame with (done, total).
pub fn csv_per_frame(
    bundle: &Bundle,
    dir: &Path,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<PathBuf>> {
    let read = |name: &str| -> Result<ArrayD<f64>> { bundle.read_f64(name) };
    let maps = [read("x")?, read("y")?, read("z")?];
    let fields = [
        read("U")?,
        read("V")?,
        read("W")?,
        read("Vx")?,
        read("Vy")?,
        read("Vz")?,
        read("status")?,
    ];
    let npts = maps[0].len();
    let shape = fields[0].shape().to_vec();
    if shape.len() != 3 || shape[1] * shape[2] != npts {
        return Err(Error::format(
            bundle.path(),
            format!(
                "fields of shape {shape:?} do not match the {:?} maps: not a `process` bundle",
                maps[0].shape()
            ),
        ));
    }
    for (i, f) in fields.iter().enumerate() {
        if f.shape() != shape.as_slice() {
            return Err(Error::format(
                bundle.path(),
                format!(
                    "field {} has shape {:?}, U has {shape:?}",
                    ["U", "V", "W", "Vx", "Vy", "Vz", "status"][i],
                    f.shape()
                ),
            ));
        }
    }
    for m in &maps {
        if m.len() != npts {
            return Err(Error::format(
                bundle.path(),
                "the x, y, z maps differ in size",
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let nt = shape[0];
    let digits = nt.saturating_sub(1).to_string().len().max(4);
    let flat = |a: &ArrayD<f64>| a.iter().copied().collect::<Vec<f64>>();
    let maps: Vec<Vec<f64>> = maps.iter().map(flat).collect();
    let fields: Vec<Vec<f64>> = fields.iter().map(flat).collect();
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v}")
        } else {
            "NaN".to_owned()
        }
    };
    let mut written = Vec::with_capacity(nt);
    for k in 0..nt {
        let path = dir.join(format!("frame_{k:0digits$}.csv"));
        super::safe::write_atomic_with(&path, |w| {
            writeln!(w, "{FRAME_CSV_HEADER}")?;
            for i in 0..npts {
                let j = k * npts + i;
                let mut row = String::with_capacity(160);
                for m in &maps {
                    row.push_str(&num(m[i]));
                    row.push(',');
                }
                for f in &fields[..6] {
                    row.push_str(&num(f[j]));
                    row.push(',');
                }
                row.push_str(&format!("{}", fields[6][j] as i64));
                writeln!(w, "{row}")?;
            }
            Ok(())
        })?;
        written.push(path);
        progress(k + 1, nt);
    }
    Ok(written)
}
