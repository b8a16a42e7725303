//! Reports of folders that hold less than a full `process` run, reduced to what they have:
//!
//! - a 2-D run (`process.json` `mode = "2d"`: U, V, Vx, Vy, no Vz): the window-mean
//!   in-plane velocities (`inplane_profile_0.png`) and no shock metrics;
//! - a `--macro-only` run (`profile.csv`, `report.json`, no fields): the profile figure
//!   (`profile_0.png`) and the metrics.
//!
//! Every figure family left out is listed with its reason in `stats.json`
//! (`skipped_figures`) and in `report.md`.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{json, Value};

use super::figures::{inplane_profile_figure, macro_profile_figure};
use super::input::{process_bundle, read_json};
use super::{metrics_table, ReportConfig, ReportOutput, TruthChoice};
use crate::io::Table;
use crate::metrics::ShockMetrics;
use crate::skipped::Skipped;
use crate::{Error, Result};

/// What a reduced folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduced {
    /// A 2-D run: in-plane fields, no Vz, no metrics.
    Planar,
    /// A `--macro-only` run: the profile and its metrics, no fields.
    MacroOnly,
}

/// Whether `dir` is a reduced `process` folder (`None`: a full one, or not a process folder).
pub fn reduced_kind(dir: &Path) -> Result<Option<Reduced>> {
    let pj = dir.join("process.json");
    if pj.is_file() {
        let v = read_json(&pj)?;
        if v.get("mode").and_then(Value::as_str) == Some("2d") {
            return Ok(Some(Reduced::Planar));
        }
        if v.get("macro_only").and_then(Value::as_bool) == Some(true) {
            return Ok(Some(Reduced::MacroOnly));
        }
    }
    let has_fields = process_bundle(dir).is_ok();
    if !has_fields && dir.join("report.json").is_file() && dir.join("profile.csv").is_file() {
        return Ok(Some(Reduced::MacroOnly));
    }
    Ok(None)
}

/// The figure families a full report draws per experiment, by file stem.
const FIELD_FIGURES: [&str; 10] = [
    "vz_maps",
    "histograms",
    "heterogeneity",
    "traces",
    "arrival_map",
    "arrival_hist",
    "transverse_maps",
    "transverse_line",
    "transverse_mean",
    "profile",
];

fn skipped_figures(kind: Reduced) -> Vec<Skipped> {
    FIELD_FIGURES
        .iter()
        .filter(|f| !(kind == Reduced::MacroOnly && **f == "profile"))
        .map(|f| {
            let reason = match (kind, *f) {
                (Reduced::MacroOnly, _) => {
                    "a --macro-only folder has no fields (only profile.csv and report.json)"
                }
                (Reduced::Planar, "profile") => {
                    "a 2-D run has no normal free-surface velocity Vz, hence no u_fs profile"
                }
                (Reduced::Planar, t) if t.starts_with("transverse") => {
                    "the transverse statistics are cut at the times of interest of the Vz \
                     profile's rise and plateau, which a 2-D run does not have"
                }
                (Reduced::Planar, _) => "a 2-D run has no Vz field",
            };
            Skipped::new(&format!("{f}_0.png"), reason)
        })
        .collect()
}

fn profile_columns(path: &Path, cols: &[&str]) -> Result<Vec<Vec<f64>>> {
    let table = Table::read(path)?;
    cols.iter()
        .map(|c| table.column_f64(c).map_err(|e| e.in_file(path)))
        .collect()
}

fn peak_abs(v: &[f64]) -> f64 {
    v.iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, |a: f64, b| if b.abs() > a.abs() { b } else { a })
}

/// The report of one reduced folder (see the module docs).
pub fn report_reduced(dir: &Path, kind: Reduced, cfg: &ReportConfig) -> Result<ReportOutput> {
    if cfg.truth != TruthChoice::Off {
        return Err(Error::format(
            dir,
            "--truth compares the measured fields with the rendered ones; this 2-D or \
             --macro-only folder has no Vz fields (run `process` in full for a truth comparison)",
        ));
    }
    let out = cfg.output.clone().unwrap_or_else(|| dir.join("report"));
    let figdir = out.join("figures");
    std::fs::create_dir_all(&figdir).map_err(|e| Error::io(&figdir, e))?;
    let name = super::input::source_name(dir);
    let ppath = dir.join("profile.csv");
    let skipped = skipped_figures(kind);
    let skipped_json: Vec<Value> = skipped
        .iter()
        .map(|s| json!({"figure": s.stage, "reason": s.reason}))
        .collect();
    let (fig, stats, table, mode_line) = match kind {
        Reduced::MacroOnly => {
            let c = profile_columns(&ppath, &["t", "ufs"])?;
            let rpath = dir.join("report.json");
            let mjson = read_json(&rpath)?;
            let m: ShockMetrics = serde_json::from_value(mjson.clone()).map_err(|e| {
                Error::format(
                    &rpath,
                    format!("not the metrics of `shockdic metrics --json`: {e}"),
                )
            })?;
            let fig = macro_profile_figure(&figdir, &name, &c[0], &c[1], &m)?;
            let table = metrics_table(&[(name.as_str(), &m)]);
            let stats = json!({
                "name": name,
                "source": dir.display().to_string(),
                "kind": "process",
                "mode": "macro_only",
                "metrics": mjson,
                "skipped_figures": skipped_json,
            });
            (
                fig,
                stats,
                table,
                "A `--macro-only` run: the macroscale window's profile and its shock metrics; \
                 no fields, so no mesoscale statistics.",
            )
        }
        Reduced::Planar => {
            let c = profile_columns(&ppath, &["t", "u_m", "v_m", "vx_mean_mps", "vy_mean_mps"])?;
            let fig = inplane_profile_figure(&figdir, &name, &c[0], &c[3], &c[4])?;
            let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
            let stats = json!({
                "name": name,
                "source": dir.display().to_string(),
                "kind": "process",
                "mode": "2d",
                "metrics": Value::Null,
                "metrics_skipped": "the shock metrics need the normal free-surface velocity Vz, which a single camera does not measure",
                "window_mean": {
                    "final_u_m": last(&c[1]),
                    "final_v_m": last(&c[2]),
                    "peak_vx_mps": peak_abs(&c[3]),
                    "peak_vy_mps": peak_abs(&c[4]),
                },
                "skipped_figures": skipped_json,
            });
            let table = format!(
                "{name}: 2-D run (no Vz): window-mean final U = {:.3} µm, V = {:.3} µm; peak Vx = {:.2} m/s, Vy = {:.2} m/s; no shock metrics\n",
                last(&c[1]) * 1e6,
                last(&c[2]) * 1e6,
                peak_abs(&c[3]),
                peak_abs(&c[4])
            );
            (
                fig,
                stats,
                table,
                "A 2-D run (one camera): in-plane U, V, Vx, Vy only; no Vz, so no shock \
                 metrics and no mesoscale statistics of the normal velocity.",
            )
        }
    };
    let text = serde_json::to_string_pretty(&stats)
        .map_err(|e| Error::invalid("stats.json", e.to_string()))?;
    super::write_atomic(&out.join("stats.json"), &text)?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# shockdic report\n\nshockdic {} — {name} (reduced report). {mode_line}\n",
        env!("CARGO_PKG_VERSION")
    );
    if kind == Reduced::MacroOnly {
        md.push_str("## Shock metrics\n\n");
    } else {
        md.push_str("## In-plane motion\n\n");
    }
    let _ = writeln!(md, "```text\n{table}```\n");
    let fname = fig
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let _ = writeln!(
        md,
        "![{}](figures/{fname})\n\n*{}*\n",
        fig.title, fig.caption
    );
    md.push_str(&skipped_section(&skipped));
    super::write_atomic(&out.join("report.md"), &md)?;
    Ok(ReportOutput {
        dir: out,
        stats,
        table,
        figures: vec![fig.path],
        experiments: Vec::new(),
        fit: None,
        skipped_figures: skipped,
    })
}

/// The `report.md` section that lists the figures left out.
pub fn skipped_section(skipped: &[Skipped]) -> String {
    if skipped.is_empty() {
        return String::new();
    }
    let mut s = String::from("## Skipped figures\n\nLeft out because their fields are absent:\n\n");
    for k in skipped {
        let _ = writeln!(s, "- `{}`: {}", k.stage, k.reason);
    }
    s.push('\n');
    s
}
