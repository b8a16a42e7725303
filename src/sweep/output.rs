//! The sweep's files: `sweep.csv` (one row per run), `sweep.md` (one table per family and
//! its recommendation) and `pareto_FAMILY.png` (error against run time, log axes, the
//! Pareto front, every point labelled).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{Family, RunStatus, SweepConfig, SweepRow, SweepSummary};
use crate::report::plot::{line_chart, Axis, LegendPos, LineChart, PointLabel, Series, SeriesKind};
use crate::{Error, Result};

/// Error columns of `sweep.csv`, in order (SI units in the suffix; empty where a column
/// does not apply to the family or the run failed). In the solver family the metrics'
/// errors are against the finest mesh, not a rendered truth.
pub const ERROR_COLUMNS: [&str; 20] = [
    "u_rms_m",
    "v_rms_m",
    "w_rms_m",
    "displacement_rms_m",
    "vz_rise_rms_mps",
    "vz_plateau_rms_mps",
    "vz_rms_mps",
    "vz_filtered_rms_mps",
    "arrival_error_s",
    "rise_time_error_s",
    "ufs_error_mps",
    "shock_velocity_error_mps",
    "stress_error_pa",
    "strain_rate_error_per_s",
    "fx_error_percent",
    "baseline_error_percent",
    "stereo_rotation_error_deg",
    "rms_reprojection_px",
    "profile_rms_mps",
    "ufs_impedance_error_mps",
];

/// Columns of `sweep.csv` before the error columns.
pub const LEAD_COLUMNS: [&str; 9] = [
    "family",
    "parameter",
    "value",
    "default",
    "study",
    "status",
    "message",
    "wall_time_s",
    "points_per_s",
];

/// The recommendation of one family: the cheapest setting within 10 % of the best error.
#[derive(Debug, Clone, Serialize)]
pub struct Recommendation {
    /// Family.
    pub family: Family,
    /// The error column compared ([`Family::primary`]).
    pub error_column: String,
    /// The recommended setting's parameter and value.
    pub parameter: String,
    /// Its value.
    pub value: String,
    /// Its error (column units).
    pub error: f64,
    /// Its wall time, s.
    pub wall_time_s: f64,
    /// The best error of the family, and that run's parameter and value.
    pub best_error: f64,
    /// Parameter of the best run.
    pub best_parameter: String,
    /// Value of the best run.
    pub best_value: String,
}

/// Tolerance of the recommendation: within 10 % of the best error.
pub const WITHIN: f64 = 0.10;

/// The cheapest successful run of `family` whose primary error is at most 1.1 × the best
/// (the first such row on ties); `None` when no run has a finite error and time.
pub fn recommend(family: Family, rows: &[SweepRow]) -> Option<Recommendation> {
    let (col, _) = family.primary();
    let ok: Vec<&SweepRow> = rows
        .iter()
        .filter(|r| {
            r.family == family
                && r.status == RunStatus::Ok
                && r.error(col).is_finite()
                && r.wall_time_s.is_finite()
        })
        .collect();
    let best = ok
        .iter()
        .min_by(|a, b| a.error(col).total_cmp(&b.error(col)))?;
    let limit = best.error(col) * (1.0 + WITHIN);
    let pick = ok
        .iter()
        .filter(|r| r.error(col) <= limit)
        .min_by(|a, b| a.wall_time_s.total_cmp(&b.wall_time_s))?;
    Some(Recommendation {
        family,
        error_column: col.into(),
        parameter: pick.parameter.clone(),
        value: pick.value.clone(),
        error: pick.error(col),
        wall_time_s: pick.wall_time_s,
        best_error: best.error(col),
        best_parameter: best.parameter.clone(),
        best_value: best.value.clone(),
    })
}

fn cell(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else {
        String::new()
    }
}

fn write_csv(path: &Path, rows: &[SweepRow]) -> Result<()> {
    let mut w = csv::Writer::from_path(path)
        .map_err(|e| Error::io(path, std::io::Error::other(e.to_string())))?;
    let err = |e: csv::Error| Error::io(path, std::io::Error::other(e.to_string()));
    let header: Vec<&str> = LEAD_COLUMNS.iter().chain(&ERROR_COLUMNS).copied().collect();
    w.write_record(&header).map_err(err)?;
    for r in rows {
        let mut rec: Vec<String> = vec![
            r.family.name().into(),
            r.parameter.clone(),
            r.value.clone(),
            r.default.to_string(),
            r.study.to_string(),
            r.status.name().into(),
            r.message.clone(),
            cell(r.wall_time_s),
            cell(r.points_per_s),
        ];
        rec.extend(ERROR_COLUMNS.iter().map(|c| cell(r.error(c))));
        w.write_record(&rec).map_err(err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// A column of a family's table: header, error column, scale to the header's unit, digits.
type Col = (&'static str, &'static str, f64, usize);

fn table_columns(family: Family) -> Vec<Col> {
    match family {
        Family::Dic => vec![
            ("U RMS (µm)", "u_rms_m", 1e6, 2),
            ("V RMS (µm)", "v_rms_m", 1e6, 2),
            ("W RMS (µm)", "w_rms_m", 1e6, 2),
            ("‖d‖ RMS (µm)", "displacement_rms_m", 1e6, 2),
            ("Vz RMS (m/s)", "vz_rms_mps", 1.0, 1),
            ("ufs err (m/s)", "ufs_error_mps", 1.0, 1),
            ("arrival err (ns)", "arrival_error_s", 1e9, 1),
            ("rise err (ns)", "rise_time_error_s", 1e9, 1),
        ],
        Family::Spline => vec![
            ("Vz RMS rise (m/s)", "vz_rise_rms_mps", 1.0, 1),
            ("Vz RMS plateau (m/s)", "vz_plateau_rms_mps", 1.0, 1),
            ("Vz RMS (m/s)", "vz_rms_mps", 1.0, 1),
            ("ufs err (m/s)", "ufs_error_mps", 1.0, 1),
            ("arrival err (ns)", "arrival_error_s", 1e9, 1),
            ("rise err (ns)", "rise_time_error_s", 1e9, 1),
            ("strain-rate err (1/µs)", "strain_rate_error_per_s", 1e-6, 4),
        ],
        Family::Filter => vec![
            ("Vz filtered RMS (m/s)", "vz_filtered_rms_mps", 1.0, 2),
            ("Vz raw RMS (m/s)", "vz_rms_mps", 1.0, 2),
        ],
        Family::Calibration => vec![
            ("fx err (%)", "fx_error_percent", 1.0, 3),
            ("‖T‖ err (%)", "baseline_error_percent", 1.0, 3),
            ("rotation err (°)", "stereo_rotation_error_deg", 1.0, 4),
            ("reproj. RMS (px)", "rms_reprojection_px", 1.0, 4),
            ("‖d‖ RMS (µm)", "displacement_rms_m", 1e6, 2),
            ("W RMS (µm)", "w_rms_m", 1e6, 2),
            ("Vz RMS (m/s)", "vz_rms_mps", 1.0, 1),
            ("ufs err (m/s)", "ufs_error_mps", 1.0, 1),
        ],
        Family::Solver => vec![
            ("ufs(t) RMS vs finest (m/s)", "profile_rms_mps", 1.0, 2),
            ("ufs − finest (m/s)", "ufs_error_mps", 1.0, 2),
            ("arrival − finest (ns)", "arrival_error_s", 1e9, 2),
            ("rise − finest (ns)", "rise_time_error_s", 1e9, 2),
            ("Us − finest (m/s)", "shock_velocity_error_mps", 1.0, 1),
            (
                "ufs − impedance match (m/s)",
                "ufs_impedance_error_mps",
                1.0,
                1,
            ),
        ],
    }
}

/// How the primary error of a family is shown: (label, scale).
fn primary_display(family: Family) -> (&'static str, f64) {
    match family {
        Family::Dic | Family::Calibration => ("3-D displacement RMS error (µm)", 1e6),
        Family::Spline => ("Vz RMS error (m/s)", 1.0),
        Family::Filter => ("filtered Vz RMS error (m/s)", 1.0),
        Family::Solver => ("ufs(t) RMS difference from the finest mesh (m/s)", 1.0),
    }
}

fn fmt(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "—".into()
    }
}

/// Wall time with three significant digits.
fn fmt_s(x: f64) -> String {
    if !x.is_finite() {
        return "—".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let d = (2 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{x:.d$}")
}

fn fmt_rate(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3e}")
    } else {
        "—".into()
    }
}

fn family_md(family: Family, rows: &[&SweepRow], rec: Option<&Recommendation>) -> String {
    let cols = table_columns(family);
    let mut s = format!("## {}\n\n", family.name());
    let (col, why) = family.primary();
    s.push_str(&format!(
        "Primary error `{col}`: {why}. Cost: {}.\n\n",
        match family {
            Family::Dic => "the correlation stage's wall time; points/s = subset correlations per second (grid points × frames × 2 cameras)",
            Family::Spline => "the velocity stage's wall time (tracking reused); points/s = point records smoothed per second",
            Family::Filter => "the filtering stage's wall time (tracking reused); points/s = point-frames filtered per second",
            Family::Calibration => "the calibration's wall time (each then processed with defaults)",
            Family::Solver => "the solver's wall time; points/s = zone-steps per second",
        }
    ));
    let mut header = vec![
        "parameter".to_string(),
        "value".into(),
        "wall (s)".into(),
        "points/s".into(),
    ];
    header.extend(cols.iter().map(|c| c.0.to_string()));
    header.push("status".into());
    s.push_str(&format!("| {} |\n", header.join(" | ")));
    let mut sep = vec!["---", "---", "---:", "---:"];
    sep.extend(cols.iter().map(|_| "---:"));
    sep.push("---");
    s.push_str(&format!("|{}|\n", sep.join("|")));
    for r in rows {
        let mut marks = Vec::new();
        if r.study {
            marks.push("★ study");
        }
        if r.default {
            marks.push("default");
        }
        let value = if marks.is_empty() {
            r.value.clone()
        } else {
            format!("{} ({})", r.value, marks.join(", "))
        };
        let mut c = vec![
            r.parameter.clone(),
            value,
            fmt_s(r.wall_time_s),
            fmt_rate(r.points_per_s),
        ];
        c.extend(cols.iter().map(|(_, k, sc, d)| fmt(r.error(k) * sc, *d)));
        let status = match (r.status, r.message.is_empty()) {
            (RunStatus::Ok, true) => "ok".to_string(),
            (RunStatus::Ok, false) => format!("ok: {}", r.message),
            (RunStatus::Failed, _) => format!("failed: {}", r.message),
        };
        c.push(status.replace('|', "\\|").replace('\n', " "));
        s.push_str(&format!("| {} |\n", c.join(" | ")));
    }
    s.push('\n');
    let (label, scale) = primary_display(family);
    match rec {
        Some(r) => s.push_str(&format!(
            "Recommendation: `{} = {}` (the cheapest setting within 10 % of the best `{}`): {} in {} s; the best is `{} = {}` with {} ({}).\n\n",
            r.parameter,
            r.value,
            r.error_column,
            fmt_sig(r.error * scale),
            fmt_s(r.wall_time_s),
            r.best_parameter,
            r.best_value,
            fmt_sig(r.best_error * scale),
            label,
        )),
        None => s.push_str("Recommendation: none (no run with a finite error and time).\n\n"),
    }
    s
}

fn fmt_sig(x: f64) -> String {
    if !x.is_finite() {
        return "—".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let d = (3 - x.abs().log10().floor() as i32).clamp(0, 8) as usize;
    format!("{x:.d$}")
}

/// Indices of the Pareto front of `(cost, error)` points: sorted by cost, each point whose
/// error is below every cheaper point's.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in idx {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

/// Draw `pareto_FAMILY.png`; returns the rows left off the plot (not positive on both
/// axes) as `parameter=value` names, or `None` when nothing can be plotted.
fn pareto_png(path: &Path, family: Family, rows: &[&SweepRow]) -> Result<Option<Vec<String>>> {
    let (col, _) = family.primary();
    let (label, scale) = primary_display(family);
    // One point per distinct (time, error): the default appears under several parameters.
    let mut pts: Vec<(f64, f64)> = Vec::new();
    let mut names: Vec<Vec<String>> = Vec::new();
    let mut left_off = Vec::new();
    for r in rows {
        if r.status != RunStatus::Ok {
            continue;
        }
        let (x, y) = (r.wall_time_s, r.error(col) * scale);
        let name = format!("{}={}", r.parameter, r.value);
        if !(x.is_finite() && x > 0.0 && y.is_finite() && y > 0.0) {
            left_off.push(name);
            continue;
        }
        match pts.iter().position(|p| *p == (x, y)) {
            Some(i) => names[i].push(name),
            None => {
                pts.push((x, y));
                names.push(vec![name]);
            }
        }
    }
    if pts.is_empty() {
        return Ok(None);
    }
    let front = pareto_front(&pts);
    let mut fx: Vec<f64> = front.iter().map(|&i| pts[i].0).collect();
    let mut fy: Vec<f64> = front.iter().map(|&i| pts[i].1).collect();
    let mut series = vec![Series::new(
        SeriesKind::Points,
        "settings",
        pts.iter().map(|p| p.0).collect(),
        pts.iter().map(|p| p.1).collect(),
    )
    .colour(0)];
    if fx.len() == 1 {
        fx.push(fx[0]);
        fy.push(fy[0]);
    }
    series.push(Series::new(SeriesKind::Dashed, "Pareto front", fx, fy).colour(5));
    let labels = pts
        .iter()
        .zip(&names)
        .map(|(p, n)| PointLabel {
            x: p.0,
            y: p.1,
            text: if n.len() > 2 {
                "defaults".to_string()
            } else {
                n.join(" / ")
            },
        })
        .collect();
    let span = |v: &mut dyn Iterator<Item = f64>| {
        v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
    };
    // Room around the points for their labels: at least a decade's width in x.
    let (x0, x1) = span(&mut pts.iter().map(|p| p.0));
    let (y0, y1) = span(&mut pts.iter().map(|p| p.1));
    let widen = |lo: f64, hi: f64, min_decades: f64, pad: f64| {
        let (l, h) = (lo.log10(), hi.log10());
        let extra = ((min_decades - (h - l)).max(0.0)) / 2.0 + pad * (h - l).max(0.1);
        (10f64.powf(l - extra), 10f64.powf(h + extra))
    };
    let (xa, xb) = widen(x0, x1, 1.0, 0.25);
    let (ya, yb) = widen(y0, y1, 0.5, 0.15);
    let chart = LineChart {
        title: format!("{}: error against run time", family.name()),
        x: Axis::log("wall time (s)").range(xa, xb),
        y: Axis::log(label).range(ya, yb),
        series,
        legend: LegendPos::Auto,
        labels,
        size: (1100, 750),
        ..LineChart::default()
    };
    line_chart(path, &chart)?;
    Ok(Some(left_off))
}

/// Write `sweep.csv`, `sweep.md` and the Pareto figures; returns the paths written.
pub(super) fn write_all(
    cfg: &SweepConfig,
    families: &[Family],
    summary: &SweepSummary,
    scale_m_per_px: f64,
) -> Result<Vec<PathBuf>> {
    let out = &cfg.output;
    let mut written = Vec::new();
    let csv_path = out.join("sweep.csv");
    write_csv(&csv_path, &summary.rows)?;
    written.push(csv_path);
    let mut by_family: BTreeMap<Family, Vec<&SweepRow>> = BTreeMap::new();
    for r in &summary.rows {
        by_family.entry(r.family).or_default().push(r);
    }
    let mut md = format!("# shockdic sweep: {}\n\n", cfg.scene.display());
    md.push_str(
        "Each row changes one setting, all others at their defaults, on the same rendered \
         scene; errors are against the rendered truth (solver: against the finest mesh). \
         ★ marks the study's settings. sweep.csv has every column.\n\n",
    );
    if scale_m_per_px.is_finite() {
        md.push_str(&format!(
            "Scale {:.1} µm/px: 1 px of displacement is {:.1} µm.\n\n",
            scale_m_per_px * 1e6,
            scale_m_per_px * 1e6
        ));
    }
    for (f, why) in &summary.skipped {
        md.push_str(&format!("Skipped {}: {why}.\n\n", f.name()));
    }
    for f in families {
        let Some(rows) = by_family.get(f) else {
            continue;
        };
        let rec = summary.recommendations.iter().find(|r| r.family == *f);
        md.push_str(&family_md(*f, rows, rec));
        let png = out.join(format!("pareto_{}.png", f.name()));
        match pareto_png(&png, *f, rows)? {
            Some(left_off) => {
                md.push_str(&format!(
                    "![{} Pareto plot](pareto_{}.png)",
                    f.name(),
                    f.name()
                ));
                if !left_off.is_empty() {
                    md.push_str(&format!(
                        " Not on the log axes (zero time or error): {}.",
                        left_off.join(", ")
                    ));
                }
                md.push_str("\n\n");
                written.push(png);
            }
            None => md.push_str("No Pareto plot: no run with a positive time and error.\n\n"),
        }
    }
    let md_path = out.join("sweep.md");
    std::fs::write(&md_path, md).map_err(|e| Error::io(&md_path, e))?;
    written.push(md_path);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_points_no_cheaper_point_beats() {
        // (cost, error): 1 and 3 are dominated by 0; 2 is cheaper-than-4 and better.
        let p = [(1.0, 5.0), (2.0, 6.0), (3.0, 2.0), (4.0, 5.0), (5.0, 1.0)];
        assert_eq!(pareto_front(&p), vec![0, 2, 4]);
    }

    fn row(value: &str, wall: f64, err: f64) -> SweepRow {
        SweepRow {
            family: Family::Filter,
            parameter: "radius".into(),
            value: value.into(),
            default: false,
            study: false,
            status: RunStatus::Ok,
            message: String::new(),
            wall_time_s: wall,
            points_per_s: f64::NAN,
            errors: [("vz_filtered_rms_mps".to_string(), err)].into(),
        }
    }

    #[test]
    fn recommendation_is_the_cheapest_within_ten_percent() {
        let rows = vec![
            row("1", 0.1, 20.0),
            row("3", 0.3, 10.9),
            row("5", 0.5, 10.0),
            row("7", 0.7, 10.5),
        ];
        let r = recommend(Family::Filter, &rows).unwrap();
        assert_eq!(r.value, "3");
        assert_eq!(r.best_value, "5");
        assert!(recommend(Family::Dic, &rows).is_none());
    }
}
