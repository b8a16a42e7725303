//! Results of `shockdic simulate`, written to a folder:
//!
//! - `profile.csv`: `t,ufs` — time from impact (s) and mean normal free-surface velocity (m/s);
//! - `free_surface.npy`: f64 array `[times, nodes, 4]` with, per free-surface node,
//!   normal velocity, transverse velocity, normal and transverse displacement (SI);
//!   `free_surface_t.npy` (times, s) and `free_surface_x0.npy` (initial node x, m);
//! - `snapshots/snapshot_NNN.npy`: f64 array `[rows, cols, fields]` of zone fields
//!   ([`super::SNAPSHOT_FIELDS`], flyer rows first) and `snapshots/index.json`;
//! - `inclusions.csv`: `x_m,y_m,radius_m` of the placed circles (target frame);
//! - `summary.json`: [`super::RunSummary`] plus the shock metrics of the mean profile.

use std::path::Path;

use ndarray::{Array1, Array3};
use ndarray_npy::write_npy;

use super::mesh::Mesh;
use super::{SimulationResult, Snapshot, FREE_SURFACE_FIELDS, SNAPSHOT_FIELDS};
use crate::{Error, Result};

/// Take a snapshot of every zone; node positions are rewound by `dt_next` to time `t`.
pub fn snapshot(mesh: &Mesh, t: f64, dt_next: f64) -> Snapshot {
    let l = mesh.layout;
    let ncols = l.ncols();
    let nf = SNAPSHOT_FIELDS.len();
    let mut data = Vec::with_capacity(mesh.zones.len() * nf);
    for jz in 0..l.nzrows() {
        let r = l.top_row(jz);
        for i in 0..l.nx {
            let z = &mesh.zones[jz * l.nx + i];
            let c = [
                &mesh.nodes[r * ncols + i],
                &mesh.nodes[r * ncols + i + 1],
                &mesh.nodes[(r + 1) * ncols + i + 1],
                &mesh.nodes[(r + 1) * ncols + i],
            ];
            let (mut x, mut y, mut vx, mut vy) = (0.0, 0.0, 0.0, 0.0);
            for n in c {
                x += 0.25 * (n.x - n.vx * dt_next);
                y += 0.25 * (n.y - n.vy * dt_next);
                vx += 0.25 * n.vcx;
                vy += 0.25 * n.vcy;
            }
            data.extend_from_slice(&[
                x,
                y,
                vx,
                vy,
                z.p,
                z.q,
                z.sxx,
                z.syy,
                z.sxy,
                z.syy - z.p - z.q,
                z.rho,
                z.eps_p,
                f64::from(z.mat),
            ]);
        }
    }
    Snapshot {
        time_s: t,
        rows: l.nzrows(),
        cols: l.nx,
        data,
    }
}

fn npy<D: ndarray::Dimension>(path: &Path, a: &ndarray::Array<f64, D>) -> Result<()> {
    write_npy(path, a).map_err(|e| Error::format(path, e.to_string()))
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Write all results into `dir` (created if needed). `metrics` is serialised under the
/// key `metrics` of `summary.json` (or `null`).
pub fn write(res: &SimulationResult, dir: &Path, metrics: serde_json::Value) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut csv = String::from("t,ufs\n");
    for (t, u) in res.times_s.iter().zip(&res.ufs_mps) {
        csv.push_str(&format!("{t:.9e},{u:.6}\n"));
    }
    write_text(&dir.join("profile.csv"), &csv)?;

    let nt = res.times_s.len();
    let nf = FREE_SURFACE_FIELDS.len();
    let fs = Array3::from_shape_vec((nt, res.surface_nodes, nf), res.free_surface.clone())
        .map_err(|e| Error::invalid("free-surface record", e.to_string()))?;
    npy(&dir.join("free_surface.npy"), &fs)?;
    npy(
        &dir.join("free_surface_t.npy"),
        &Array1::from(res.times_s.clone()),
    )?;
    npy(
        &dir.join("free_surface_x0.npy"),
        &Array1::from(res.surface_x0_m.clone()),
    )?;

    let snapdir = dir.join("snapshots");
    if !res.snapshots.is_empty() {
        std::fs::create_dir_all(&snapdir).map_err(|e| Error::io(&snapdir, e))?;
    }
    let mut index = Vec::new();
    for (k, s) in res.snapshots.iter().enumerate() {
        let name = format!("snapshot_{k:03}.npy");
        let a = Array3::from_shape_vec((s.rows, s.cols, SNAPSHOT_FIELDS.len()), s.data.clone())
            .map_err(|e| Error::invalid("snapshot", e.to_string()))?;
        npy(&snapdir.join(&name), &a)?;
        index.push(serde_json::json!({"file": name, "time_s": s.time_s}));
    }
    if !res.snapshots.is_empty() {
        let idx = serde_json::json!({
            "fields": SNAPSHOT_FIELDS,
            "materials": res.materials,
            "snapshots": index,
        });
        write_text(
            &snapdir.join("index.json"),
            &serde_json::to_string_pretty(&idx)
                .map_err(|e| Error::invalid("snapshot index", e.to_string()))?,
        )?;
    }

    let mut inc = String::from("x_m,y_m,radius_m\n");
    for &(x, y) in &res.inclusion_centres_m {
        inc.push_str(&format!("{x:.9e},{y:.9e},{:.9e}\n", res.inclusion_radius_m));
    }
    write_text(&dir.join("inclusions.csv"), &inc)?;

    let mut summary =
        serde_json::to_value(&res.summary).map_err(|e| Error::invalid("summary", e.to_string()))?;
    if let Some(o) = summary.as_object_mut() {
        o.insert(
            "free_surface_fields".into(),
            serde_json::json!(FREE_SURFACE_FIELDS),
        );
        o.insert("materials".into(), serde_json::json!(res.materials));
        o.insert("metrics".into(), metrics);
    }
    write_text(
        &dir.join("summary.json"),
        &serde_json::to_string_pretty(&summary)
            .map_err(|e| Error::invalid("summary", e.to_string()))?,
    )
}
