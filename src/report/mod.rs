//! `shockdic report`: results folders in, mesoscale statistics (`stats.json`), figures
//! (`figures/*.png`) and a readable `report.md` out.
//!
//! ```text
//! OUT (process | simulate) ─► input::load ─► meso::analyze ─► stats.json
//!                                   │              │        ─► figures/*.png (figures)
//!      truth/ (synth, --truth) ─► truth::truth_fields ─► meso::analyze (same times, points)
//!                                                          ─► report.md, the terminal table
//! ```
//! Several folders are reduced one by one and then fitted together (`metrics::fit`: Us–up
//! and the two power laws), as the study's Table 4 and Figures 2b–3.
//!
//! Output layout (`DIR`, default `OUT/report/`, with several folders the first one's):
//! `DIR/stats.json`, `DIR/report.md`, `DIR/figures/*.png`.

pub mod figures;
pub mod input;
mod markdown;
pub mod plot;
pub mod reduced;
pub mod truth;

use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};

use crate::meso::{self, Fields, MesoConfig, MesoStats};
use crate::metrics::fit::{fit_experiments, Experiment, FitReport};
use crate::metrics::{analyze, MetricsConfig, ShockMetrics};
use crate::{Error, Result};

pub use input::{Source, SourceKind};

/// Where `--truth` looks.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum TruthChoice {
    /// No truth comparison.
    #[default]
    Off,
    /// The `truth/` folder of the experiment the results come from.
    Auto,
    /// This folder (`EXPDIR/truth` or `EXPDIR`).
    Dir(PathBuf),
}

/// Configuration of [`report`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportConfig {
    /// Output folder; `None`: `OUT/report/` of the first folder.
    pub output: Option<PathBuf>,
    /// The statistics' settings (times, points, seed).
    pub meso: MesoConfig,
    /// Truth comparison.
    pub truth: TruthChoice,
    /// Progress on stderr.
    pub progress: bool,
}

impl ReportConfig {
    /// Check the configuration on its own.
    pub fn validate(&self) -> Result<()> {
        self.meso.validate()
    }
}

/// The truth side of one experiment.
#[derive(Debug, Clone)]
pub struct TruthReport {
    /// Where the truth was read.
    pub dir: PathBuf,
    /// The truth fields at the measured points.
    pub fields: Fields,
    /// Statistics of the truth fields at the measured times.
    pub stats: MesoStats,
    /// Metrics of the truth's mean Vz over the macroscale window's points.
    pub metrics: std::result::Result<ShockMetrics, String>,
    /// The truth's macroscale profile (mean Vz over the window's points): times, s and m/s.
    pub profile: (Vec<f64>, Vec<f64>),
}

/// One reduced experiment.
#[derive(Debug, Clone)]
pub struct ExperimentReport {
    /// The folder read.
    pub source: Source,
    /// Its statistics.
    pub stats: MesoStats,
    /// The truth comparison, when asked for.
    pub truth: Option<TruthReport>,
}

/// What [`report`] wrote.
#[derive(Debug, Clone)]
pub struct ReportOutput {
    /// The output folder.
    pub dir: PathBuf,
    /// `stats.json` as written.
    pub stats: Value,
    /// The terminal table (one row per experiment, like the study's Table 4).
    pub table: String,
    /// Every figure written.
    pub figures: Vec<PathBuf>,
    /// The reduced experiments.
    pub experiments: Vec<ExperimentReport>,
    /// The fit across experiments (with two or more).
    pub fit: Option<FitReport>,
    /// Figures left out because their fields are absent (`stage`: the figure's file).
    pub skipped_figures: Vec<crate::skipped::Skipped>,
}

fn to_value<T: serde::Serialize>(v: &T, what: &str) -> Result<Value> {
    serde_json::to_value(v).map_err(|e| Error::invalid(what, e.to_string()))
}

/// Hugoniot C0 and S recovered from metrics that were computed with them (Bland's thickness
/// and the shock viscosity are their only trace in `report.json`): `S = 4η/(σΔt)`,
/// `C0 = 8 S u_p Δh / (3 U_s Δt)`.
fn hugoniot_of(m: &ShockMetrics) -> (Option<f64>, Option<f64>) {
    let s = m
        .shock_viscosity_pa_s
        .map(|eta| 4.0 * eta / (m.stress_pa * m.rise_time_s));
    let c0 = match (s, m.bland_min_thickness_m) {
        (Some(s), Some(dh)) => {
            Some(8.0 * s * m.up_mps * dh / (3.0 * m.shock_velocity_mps * m.rise_time_s))
        }
        _ => None,
    };
    (c0, s)
}

/// The mean Vz over the points valid in every frame inside `extent` (x0, x1, y0, y1).
fn window_profile(f: &Fields, extent: [f64; 4]) -> Result<Vec<f64>> {
    let (nt, np) = (f.frames(), f.points());
    let pts: Vec<usize> = (0..np)
        .filter(|&p| {
            let (x, y) = (f.x_m[p], f.y_m[p]);
            x >= extent[0]
                && x <= extent[1]
                && y >= extent[2]
                && y <= extent[3]
                && (0..nt).all(|k| f.valid[k * np + p])
        })
        .collect();
    if pts.is_empty() {
        return Err(Error::invalid(
            "truth",
            "no truth point of the macroscale window is valid in every frame",
        ));
    }
    Ok((0..nt)
        .map(|k| pts.iter().map(|&p| f.vz_mps[k * np + p]).sum::<f64>() / pts.len() as f64)
        .collect())
}

fn reduce_truth(src: &Source, stats: &MesoStats, choice: &TruthChoice) -> Result<TruthReport> {
    if src.kind != SourceKind::Process {
        return Err(Error::format(
            &src.dir,
            "--truth needs a `process` results folder of a rendered experiment; a simulation is its own truth",
        ));
    }
    let given = match choice {
        TruthChoice::Dir(d) => Some(d.as_path()),
        _ => None,
    };
    let dir = truth::find_truth(&src.dir, given)?;
    let fields = truth::truth_fields(&src.fields, &src.dir, &dir)?;
    let extent = truth::window_extent(&src.dir)?;
    let tprofile = window_profile(&fields, extent)?;
    let m = &src.metrics;
    let (c0, s) = hugoniot_of(m);
    let mcfg = MetricsConfig {
        c0_mps: c0,
        s,
        contact_time_s: m.contact_time_s,
        ..MetricsConfig::new(m.thickness_m, m.rho0_kgpm3)
    };
    let metrics = analyze(&fields.t_s, &tprofile, &mcfg).map_err(|e| e.to_string());
    // The truth is reduced at the measured times and the measured sample of points, so
    // that every difference is the measurement's.
    let tcfg = MesoConfig {
        times_s: Some(stats.times_s.clone()),
        ..MesoConfig::default()
    };
    let tcfg = MesoConfig {
        points: stats.points.len().max(1),
        ..tcfg
    };
    let tmetrics = metrics.clone().unwrap_or_else(|_| m.clone());
    let tstats = meso::analyze(&fields, &fields.t_s, &tprofile, &tmetrics, &tcfg)
        .map_err(|e| e.in_file(&dir))?;
    Ok(TruthReport {
        dir,
        profile: (fields.t_s.clone(), tprofile),
        fields,
        stats: tstats,
        metrics,
    })
}

/// Keys that are settings or coordinates shared by both sides, not results: no error block.
const NOT_RESULTS: [&str; 17] = [
    "times_s",
    "t_s",
    "thickness_m",
    "rho0_kgpm3",
    "contact_time_s",
    "threshold",
    "min_mean_fraction",
    "ripple_window_m",
    "line_row",
    "line_y_m",
    "components",
    "index",
    "x_m",
    "y_m",
    "bin_edges",
    "counts",
    "noise_frames",
];

/// Measured − truth for every number that both hold under the same key (objects by key,
/// arrays of equal length element by element); settings and coordinates ([`NOT_RESULTS`])
/// and other values are left out.
fn difference(measured: &Value, truth: &Value) -> Option<Value> {
    match (measured, truth) {
        (Value::Number(a), Value::Number(b)) => {
            let d = a.as_f64()? - b.as_f64()?;
            serde_json::Number::from_f64(d).map(Value::Number)
        }
        (Value::Object(a), Value::Object(b)) => {
            let mut out = Map::new();
            for (k, va) in a {
                if NOT_RESULTS.contains(&k.as_str()) {
                    continue;
                }
                if let Some(d) = b.get(k).and_then(|vb| difference(va, vb)) {
                    out.insert(k.clone(), d);
                }
            }
            (!out.is_empty()).then_some(Value::Object(out))
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() && !a.is_empty() => {
            let d: Option<Vec<Value>> = a.iter().zip(b).map(|(x, y)| difference(x, y)).collect();
            d.map(Value::Array)
        }
        _ => None,
    }
}

/// The error block of the histograms: each measured histogram (raw and filtered) against
/// the truth's Vz histogram at the same time.
fn histogram_errors(measured: &Value, truth: &Value) -> Value {
    let empty = Vec::new();
    let th = truth.as_array().unwrap_or(&empty);
    let rows: Vec<Value> = measured
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .filter_map(|h| {
            let t = h.get("time_s")?.as_f64()?;
            let twin = th.iter().find(|x| {
                x.get("time_s").and_then(Value::as_f64) == Some(t)
                    && x.get("field").and_then(Value::as_str) == Some("Vz")
            })?;
            let mut d = Map::new();
            d.insert("time_s".into(), json!(t));
            d.insert("field".into(), h.get("field")?.clone());
            for k in [
                "mean_mps",
                "std_normalized",
                "skewness",
                "kurtosis_excess",
                "p01",
                "p05",
                "p50",
                "p95",
                "p99",
                "min_normalized",
                "max_normalized",
            ] {
                if let Some(v) = difference(h.get(k)?, twin.get(k)?) {
                    d.insert(k.into(), v);
                }
            }
            Some(Value::Object(d))
        })
        .collect();
    Value::Array(rows)
}

fn experiment_json(e: &ExperimentReport) -> Result<Value> {
    let mut v = to_value(&e.stats, "statistics")?;
    let o = v
        .as_object_mut()
        .ok_or_else(|| Error::invalid("statistics", "not a JSON object"))?;
    o.insert("name".into(), json!(e.source.name));
    o.insert("source".into(), json!(e.source.dir.display().to_string()));
    o.insert("kind".into(), to_value(&e.source.kind, "kind")?);
    o.insert("metrics".into(), e.source.metrics_json.clone());
    if let Some(t) = &e.truth {
        let mut tv = to_value(&t.stats, "truth statistics")?;
        let tmetrics = match &t.metrics {
            Ok(m) => to_value(m, "truth metrics")?,
            Err(_) => Value::Null,
        };
        if let Some(to) = tv.as_object_mut() {
            to.insert("metrics".into(), tmetrics.clone());
            if let Err(msg) = &t.metrics {
                to.insert("metrics_error".into(), json!(msg));
            }
            to.insert("source".into(), json!(t.dir.display().to_string()));
        }
        let mut err = difference(&v, &tv).unwrap_or_else(|| json!({}));
        if let Some(eo) = err.as_object_mut() {
            eo.insert(
                "histograms".into(),
                histogram_errors(&v["histograms"], &tv["histograms"]),
            );
        }
        let o = v
            .as_object_mut()
            .ok_or_else(|| Error::invalid("statistics", "not a JSON object"))?;
        o.insert("truth".into(), tv);
        o.insert("error".into(), err);
    }
    Ok(v)
}

fn fit_input(e: &ExperimentReport) -> Experiment {
    let m = &e.source.metrics;
    Experiment {
        name: e.source.name.clone(),
        up_mps: m.up_mps,
        shock_velocity_mps: m.shock_velocity_mps,
        stress_pa: m.stress_pa,
        rise_time_s: m.rise_time_s,
        strain_rate_per_s: Some(m.strain_rate_per_s),
    }
}

pub(crate) fn write_atomic(path: &Path, text: &str) -> Result<()> {
    crate::io::write_atomic(path, text)
}

/// The terminal table: one row per experiment, the study's Table 4 columns and more.
pub fn metrics_table(rows: &[(&str, &ShockMetrics)]) -> String {
    let opt = |v: Option<f64>, scale: f64, prec: usize| {
        v.map_or("—".to_owned(), |x| format!("{:.*}", prec, x * scale))
    };
    let w = rows
        .iter()
        .map(|(n, _)| n.chars().count())
        .max()
        .unwrap_or(10)
        .max(10);
    let mut s = format!(
        "{:<w$}  {:>9}  {:>8}  {:>8}  {:>7}  {:>7}  {:>10}  {:>8}  {:>9}  {:>9}\n",
        "experiment",
        "ufs (m/s)",
        "up (m/s)",
        "Us (m/s)",
        "σ (GPa)",
        "strain",
        "ε̇ (1/s)",
        "Δt (ns)",
        "Δh (mm)",
        "η (Pa·s)",
    );
    for (name, m) in rows {
        s += &format!(
            "{:<w$}  {:>9.1}  {:>8.1}  {:>8.0}  {:>7.3}  {:>7.4}  {:>10.3e}  {:>8.0}  {:>9}  {:>9}\n",
            name,
            m.hugoniot_ufs_mps,
            m.up_mps,
            m.shock_velocity_mps,
            m.stress_pa / 1e9,
            m.strain,
            m.strain_rate_per_s,
            m.rise_time_s * 1e9,
            opt(m.bland_min_thickness_m, 1e3, 2),
            opt(m.shock_viscosity_pa_s, 1.0, 0),
        );
    }
    s
}

/// Reduce the results folders `dirs` and write `stats.json`, `report.md` and the figures.
pub fn report(dirs: &[PathBuf], cfg: &ReportConfig) -> Result<ReportOutput> {
    cfg.validate()?;
    let first = dirs
        .first()
        .ok_or_else(|| Error::invalid("report", "give at least one results folder"))?;
    for dir in dirs {
        if let Some(kind) = reduced::reduced_kind(dir)? {
            if dirs.len() > 1 {
                return Err(Error::format(
                    dir,
                    "a 2-D or --macro-only results folder has no fields to reduce with \
                     others: report it on its own",
                ));
            }
            return reduced::report_reduced(dir, kind, cfg);
        }
    }
    let out = cfg.output.clone().unwrap_or_else(|| first.join("report"));
    let bar = if cfg.progress {
        indicatif::ProgressBar::new(dirs.len() as u64 * 3)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("report {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut experiments = Vec::with_capacity(dirs.len());
    for dir in dirs {
        bar.set_message(format!("reading {}", dir.display()));
        let source = input::load(dir)?;
        bar.inc(1);
        bar.set_message(format!("statistics of {}", source.name));
        source
            .fields
            .validate()
            .map_err(|e| e.in_file(&source.dir))?;
        let stats = meso::analyze(
            &source.fields,
            &source.profile_t_s,
            &source.profile_ufs_mps,
            &source.metrics,
            &cfg.meso,
        )
        .map_err(|e| e.in_file(&source.dir))?;
        bar.inc(1);
        let truth = match cfg.truth {
            TruthChoice::Off => None,
            _ => {
                bar.set_message(format!("truth of {}", source.name));
                Some(reduce_truth(&source, &stats, &cfg.truth)?)
            }
        };
        bar.inc(1);
        experiments.push(ExperimentReport {
            source,
            stats,
            truth,
        });
    }
    let fit = if experiments.len() >= 2 {
        let inputs: Vec<Experiment> = experiments.iter().map(fit_input).collect();
        Some(fit_experiments(&inputs)?)
    } else {
        None
    };
    bar.set_message("figures");
    std::fs::create_dir_all(out.join("figures")).map_err(|e| Error::io(&out, e))?;
    let figs = figures::draw_all(&out.join("figures"), &experiments, fit.as_ref())?;
    bar.finish_and_clear();

    // Figure families whose fields are absent (the transverse ones without Vx).
    let mut skipped_figures = Vec::new();
    let mut per_experiment = Vec::new();
    for (k, e) in experiments.iter().enumerate() {
        let mut list = Vec::new();
        if e.stats.transverse.is_none() {
            for f in ["transverse_maps", "transverse_line", "transverse_mean"] {
                list.push(crate::skipped::Skipped::new(
                    &format!("{f}_{k}.png"),
                    "the fields have no in-plane velocity Vx (and Vy)",
                ));
            }
        }
        per_experiment.push(list.clone());
        skipped_figures.extend(list);
    }
    let with_skipped = |mut v: Value, list: &[crate::skipped::Skipped]| {
        if !list.is_empty() {
            if let Some(o) = v.as_object_mut() {
                o.insert(
                    "skipped_figures".into(),
                    Value::Array(
                        list.iter()
                            .map(|s| json!({"figure": s.stage, "reason": s.reason}))
                            .collect(),
                    ),
                );
            }
        }
        v
    };
    let stats = if experiments.len() == 1 {
        with_skipped(experiment_json(&experiments[0])?, &per_experiment[0])
    } else {
        let list: Result<Vec<Value>> = experiments
            .iter()
            .zip(&per_experiment)
            .map(|(e, l)| Ok(with_skipped(experiment_json(e)?, l)))
            .collect();
        json!({
            "experiments": list?,
            "fit": match &fit { Some(f) => to_value(f, "fit")?, None => Value::Null },
        })
    };
    let text = serde_json::to_string_pretty(&stats)
        .map_err(|e| Error::invalid("stats.json", e.to_string()))?;
    write_atomic(&out.join("stats.json"), &text)?;
    let rows: Vec<(&str, &ShockMetrics)> = experiments
        .iter()
        .map(|e| (e.source.name.as_str(), &e.source.metrics))
        .collect();
    let table = metrics_table(&rows);
    let md = markdown::render(&experiments, &stats, &figs, &table)
        + &reduced::skipped_section(&skipped_figures);
    write_atomic(&out.join("report.md"), &md)?;
    Ok(ReportOutput {
        dir: out,
        stats,
        table,
        figures: figs.iter().map(|f| f.path.clone()).collect(),
        experiments,
        fit,
        skipped_figures,
    })
}
