//! Results of `shockdic simulate`, written to a folder that is also an `.npy` results
//! bundle ([`crate::io::bundle`], `manifest.json` lists the arrays):
//!
//! - `profile.csv`: `t,ufs` — time from impact (s), mean normal free-surface velocity (m/s);
//! - `free_surface.npy`: f64 `[times, nodes, 4]`, per free-surface node: normal velocity
//!   (m/s), transverse velocity (m/s), normal displacement (m), transverse displacement (m);
//! - `time_s.npy` (output times), `surface_x0_m.npy` (initial x of each free-surface
//!   node), `ufs_mps.npy` (the mean profile again);
//! - `snapshot_NNN.npy`: f64 `[rows, cols, 13]` zone fields ([`super::SNAPSHOT_FIELDS`];
//!   flyer rows first, then target rows), the time in the bundle attribute
//!   `snapshot_NNN_time_s`;
//! - `inclusions.csv`: `x_m,y_m,radius_m` of the placed circles (target frame);
//! - `summary.json`: [`super::RunSummary`], the shock metrics of the mean profile
//!   ([`crate::metrics::analyze`]) under `metrics` (or `metrics_error`).

use std::path::Path;

use ndarray::{Array1, Array3};

use super::mesh::Mesh;
use super::{SimulationResult, Snapshot, FREE_SURFACE_FIELDS, SNAPSHOT_FIELDS};
use crate::io::{create_bundle, write_csv, AttrValue, BundleFormat, DataView};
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
            let z = mesh.zones.get(jz, i);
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

fn write_text(path: &Path, text: &str) -> Result<()> {
    crate::io::write_atomic(path, text)
}

/// Write all results into `dir` (created if needed). `metrics` is stored under the key
/// `metrics` of `summary.json` (`Err(message)` goes to `metrics_error`).
pub fn write(
    res: &SimulationResult,
    dir: &Path,
    metrics: std::result::Result<serde_json::Value, String>,
) -> Result<()> {
    let mut b = create_bundle(dir, BundleFormat::Npy)?;
    let nt = res.times_s.len();
    let nf = FREE_SURFACE_FIELDS.len();
    let fs = Array3::from_shape_vec((nt, res.surface_nodes, nf), res.free_surface.clone())
        .map_err(|e| Error::invalid("free-surface record", e.to_string()))?;
    b.write_dataset(
        "free_surface",
        DataView::of(&fs),
        "",
        "per output time and free-surface node: v_normal m/s, v_transverse m/s, u_normal m, u_transverse m",
    )?;
    b.write_dataset(
        "time_s",
        DataView::of(&Array1::from(res.times_s.clone())),
        "s",
        "output times from impact",
    )?;
    b.write_dataset(
        "surface_x0_m",
        DataView::of(&Array1::from(res.surface_x0_m.clone())),
        "m",
        "initial lateral position of each free-surface node",
    )?;
    b.write_dataset(
        "ufs_mps",
        DataView::of(&Array1::from(res.ufs_mps.clone())),
        "m/s",
        "mean normal free-surface velocity",
    )?;
    let fields = SNAPSHOT_FIELDS.join(",");
    for (k, s) in res.snapshots.iter().enumerate() {
        let name = format!("snapshot_{k:03}");
        let a = Array3::from_shape_vec((s.rows, s.cols, SNAPSHOT_FIELDS.len()), s.data.clone())
            .map_err(|e| Error::invalid("snapshot", e.to_string()))?;
        b.write_dataset(
            &name,
            DataView::of(&a),
            "",
            &format!("zone fields [rows (flyer first), cols, field]: {fields} (SI; material is an index into the attribute materials)"),
        )?;
        b.set_attribute(&format!("{name}_time_s"), AttrValue::Float(s.time_s))?;
    }
    b.set_attribute("materials", AttrValue::Text(res.materials.join(",")))?;
    b.set_attribute("snapshot_fields", AttrValue::Text(fields))?;
    b.set_attribute(
        "free_surface_fields",
        AttrValue::Text(FREE_SURFACE_FIELDS.join(",")),
    )?;
    b.finish()?;

    write_csv(
        dir.join("profile.csv"),
        &["t", "ufs"],
        &[&res.times_s, &res.ufs_mps],
    )?;
    let xs: Vec<f64> = res.inclusion_centres_m.iter().map(|c| c.0).collect();
    let ys: Vec<f64> = res.inclusion_centres_m.iter().map(|c| c.1).collect();
    let rs = vec![res.inclusion_radius_m; xs.len()];
    write_csv(
        dir.join("inclusions.csv"),
        &["x_m", "y_m", "radius_m"],
        &[&xs, &ys, &rs],
    )?;

    let mut summary =
        serde_json::to_value(&res.summary).map_err(|e| Error::invalid("summary", e.to_string()))?;
    if let Some(o) = summary.as_object_mut() {
        o.insert(
            "free_surface_fields".into(),
            serde_json::json!(FREE_SURFACE_FIELDS),
        );
        o.insert("snapshot_fields".into(), serde_json::json!(SNAPSHOT_FIELDS));
        o.insert("materials".into(), serde_json::json!(res.materials));
        match metrics {
            Ok(m) => {
                o.insert("metrics".into(), m);
            }
            Err(e) => {
                o.insert("metrics".into(), serde_json::Value::Null);
                o.insert("metrics_error".into(), serde_json::Value::String(e));
            }
        }
    }
    write_text(
        &dir.join("summary.json"),
        &serde_json::to_string_pretty(&summary)
            .map_err(|e| Error::invalid("summary", e.to_string()))?,
    )
}
