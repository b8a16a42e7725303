//! Batch reduction: several experiment folders through [`super::run`], one after another.
//!
//! Each experiment gets its own results folder — `EXPDIR/process` as for a single run, or
//! `PARENT/NAME` (`NAME` the experiment folder's name) when an output parent is given — and a
//! failing experiment does not stop the batch: its row says why. The rows are what
//! `shockdic process EXP1 EXP2 …` prints as its summary table and writes as `batch.json`;
//! the metrics carry the names and values of `process.json`'s `metrics` block.
//!
//! Beyond one machine each experiment is one process (a job-array task running a
//! single-experiment `shockdic process`); `shockdic report` collects the results folders.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::{run, ProcessConfig, ProcessOutcome};
use crate::io::refuse_overwrite;
use crate::{Error, Result};

/// The file, beside the results folders, that lists a batch's outcome.
pub const BATCH_JSON: &str = "batch.json";

/// One experiment of a batch and the folder its results go to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BatchItem {
    /// The experiment folder, as given.
    pub expdir: PathBuf,
    /// Its results folder.
    pub output: PathBuf,
}

/// Read a list of experiment folders: one per line, `#` starts a comment, blank lines are
/// ignored, surrounding white space is trimmed. Relative paths are kept as written (relative
/// to the current folder, as on the command line and in a job array's `sed -n Np`).
pub fn read_list(path: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let dirs: Vec<PathBuf> = text
        .lines()
        .map(|l| l.split_once('#').map_or(l, |(before, _)| before).trim())
        .filter(|l| !l.is_empty())
        .map(PathBuf::from)
        .collect();
    if dirs.is_empty() {
        return Err(Error::format(
            path,
            "lists no experiment folder: write one folder per line (# starts a comment)",
        ));
    }
    Ok(dirs)
}

/// The name of an experiment folder (its last component, after resolving `.` and `..`).
fn folder_name(dir: &Path) -> Option<String> {
    let resolved = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    resolved
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
}

/// Where each experiment's results go: `EXPDIR/process`, or `PARENT/NAME` with an output
/// parent. A folder given twice, or two folders of one name under one parent, is refused
/// (their results would overwrite each other).
pub fn plan(expdirs: &[PathBuf], output_parent: Option<&Path>) -> Result<Vec<BatchItem>> {
    let mut items = Vec::with_capacity(expdirs.len());
    let mut by_output: BTreeMap<PathBuf, &Path> = BTreeMap::new();
    for dir in expdirs {
        let output = match output_parent {
            None => dir.join("process"),
            Some(parent) => {
                let name = folder_name(dir).ok_or_else(|| {
                    Error::invalid(
                        "experiment",
                        format!("{}: cannot name a results folder after it", dir.display()),
                    )
                })?;
                parent.join(name)
            }
        };
        let key = std::fs::canonicalize(dir)
            .map(|d| match output_parent {
                None => d.join("process"),
                Some(_) => output.clone(),
            })
            .unwrap_or_else(|_| output.clone());
        if let Some(earlier) = by_output.insert(key, dir) {
            let why = if crate::io::safe::same_path(earlier, dir) {
                "is given twice".to_string()
            } else {
                format!(
                    "and {} share the name {}: their results would both go to {} \
                     (rename one, or run them without -o so each writes EXPDIR/process)",
                    earlier.display(),
                    output
                        .file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
                    output.display()
                )
            };
            return Err(Error::invalid(
                "experiment",
                format!("{} {why}", dir.display()),
            ));
        }
        items.push(BatchItem {
            expdir: dir.clone(),
            output,
        });
    }
    Ok(items)
}

/// Refuse a results folder that would overwrite an input of the experiment: its
/// `experiment.toml`, the calibration, or the frame folders (the checks of a single
/// `process`).
pub fn check_outputs(expdir: &Path, calib: Option<&Path>, out: &Path) -> Result<()> {
    let toml = expdir.join("experiment.toml");
    let mut inputs: Vec<&Path> = vec![toml.as_path()];
    if let Some(c) = calib {
        inputs.push(c);
    }
    for name in [
        "profile.csv",
        "report.json",
        "process.json",
        "fields.h5",
        "fields.mat",
    ] {
        refuse_overwrite(&out.join(name), &inputs)?;
    }
    for input in [
        expdir.join("frames"),
        expdir.join("frames/cam0"),
        expdir.join("frames/cam1"),
    ] {
        refuse_overwrite(out, &[&input])?;
    }
    Ok(())
}

/// Outcome of one experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BatchStatus {
    /// Reduced; its results folder is complete.
    Ok,
    /// Stopped with an error (the row's `error`).
    Failed,
}

impl BatchStatus {
    /// `ok` or `failed`, as in `batch.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            BatchStatus::Ok => "ok",
            BatchStatus::Failed => "failed",
        }
    }
}

/// One row of the summary: `batch.json`'s `rows[i]`.
///
/// The metrics are `process.json`'s (`metrics.hugoniot_ufs_mps`, …); they are `null` for a
/// failed experiment, for a 2-D run (no Vz, no shock metrics) and where the value is not
/// finite.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BatchRow {
    /// The experiment folder, as given.
    pub experiment: String,
    /// `ok` or `failed`.
    pub status: BatchStatus,
    /// Its results folder.
    pub output: String,
    /// `"stereo"` or `"2d"`; `null` when the run failed.
    pub mode: Option<String>,
    /// Hugoniot-state free-surface velocity, m/s.
    pub hugoniot_ufs_mps: Option<f64>,
    /// Shock velocity, m/s.
    pub shock_velocity_mps: Option<f64>,
    /// 10–90 % rise time, s.
    pub rise_time_s: Option<f64>,
    /// Mean strain rate of the rise, 1/s.
    pub strain_rate_per_s: Option<f64>,
    /// Wall time of this experiment, s.
    pub wall_time_s: f64,
    /// Why it failed (the whole error chain); `null` when it succeeded.
    pub error: Option<String>,
    /// The metrics' warnings (as `process.json` lists them).
    pub warnings: Vec<String>,
}

/// `batch.json`: counts, total wall time and one row per experiment in the given order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BatchReport {
    /// Experiments in the batch.
    pub experiments: usize,
    /// Experiments reduced.
    pub succeeded: usize,
    /// Experiments that failed.
    pub failed: usize,
    /// Wall time of the whole batch, s.
    pub wall_time_s: f64,
    /// One row per experiment.
    pub rows: Vec<BatchRow>,
}

/// An error with its causes, `outer: inner: …` (a cause already quoted at the end of the
/// message is not repeated).
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !msg.ends_with(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        cause = c.source();
    }
    msg
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Reduce one experiment: the output checks of [`check_outputs`], then [`run`].
pub fn run_one(
    item: &BatchItem,
    calib: Option<&Path>,
    cfg: &ProcessConfig,
) -> Result<ProcessOutcome> {
    check_outputs(&item.expdir, calib, &item.output)?;
    run(&item.expdir, calib, &item.output, cfg, |_| {})
}

/// The row of one experiment's outcome.
pub fn row(item: &BatchItem, outcome: &Result<ProcessOutcome>, wall_time_s: f64) -> BatchRow {
    let mut r = BatchRow {
        experiment: item.expdir.display().to_string(),
        status: BatchStatus::Failed,
        output: item.output.display().to_string(),
        mode: None,
        hugoniot_ufs_mps: None,
        shock_velocity_mps: None,
        rise_time_s: None,
        strain_rate_per_s: None,
        wall_time_s,
        error: None,
        warnings: Vec::new(),
    };
    match outcome {
        Err(e) => r.error = Some(error_chain(e)),
        Ok(ProcessOutcome::Stereo(s)) => {
            r.status = BatchStatus::Ok;
            r.mode = Some(s.mode.clone());
            if let Some(m) = &s.metrics {
                r.hugoniot_ufs_mps = finite(m.hugoniot_ufs_mps);
                r.shock_velocity_mps = finite(m.shock_velocity_mps);
                r.rise_time_s = finite(m.rise_time_s);
                r.strain_rate_per_s = finite(m.strain_rate_per_s);
                r.warnings = m.warnings.clone();
            }
        }
        Ok(ProcessOutcome::Planar(s)) => {
            r.status = BatchStatus::Ok;
            r.mode = Some(s.mode.clone());
        }
    }
    r
}

/// Run every experiment in order, going on past failures. `on_start(i, item)` is called
/// before experiment `i` and `on_done(i, row)` after it (the CLI drives its progress bar from
/// them).
pub fn run_batch(
    items: &[BatchItem],
    calib: Option<&Path>,
    cfg: &ProcessConfig,
    mut on_start: impl FnMut(usize, &BatchItem),
    mut on_done: impl FnMut(usize, &BatchRow),
) -> BatchReport {
    let t0 = Instant::now();
    let mut rows = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        on_start(i, item);
        let t = Instant::now();
        let outcome = run_one(item, calib, cfg);
        let r = row(item, &outcome, t.elapsed().as_secs_f64());
        on_done(i, &r);
        rows.push(r);
    }
    let failed = rows
        .iter()
        .filter(|r| r.status == BatchStatus::Failed)
        .count();
    BatchReport {
        experiments: rows.len(),
        succeeded: rows.len() - failed,
        failed,
        wall_time_s: t0.elapsed().as_secs_f64(),
        rows,
    }
}

/// Write `batch.json` (atomically).
pub fn write_report(path: &Path, report: &BatchReport) -> Result<()> {
    super::write_json(path, report)
}

/// The summary table: one line per experiment, columns separated by two spaces, `-` where a
/// value is missing; the reason of a failure ends its line.
pub fn table(report: &BatchReport) -> String {
    let dash = || "-".to_string();
    let fmt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or_else(dash, f);
    let header = [
        "experiment",
        "status",
        "ufs (m/s)",
        "Us (m/s)",
        "rise time (ns)",
        "strain rate (1/s)",
        "wall time (s)",
        "reason",
    ];
    let mut cells: Vec<[String; 8]> = vec![header.map(str::to_string)];
    for r in &report.rows {
        let reason = match (&r.error, r.mode.as_deref()) {
            (Some(e), _) => e.clone(),
            (None, Some("2d")) => "2-D run: no shock metrics".to_string(),
            (None, _) => String::new(),
        };
        cells.push([
            r.experiment.clone(),
            r.status.as_str().to_string(),
            fmt(r.hugoniot_ufs_mps, &|v| format!("{v:.1}")),
            fmt(r.shock_velocity_mps, &|v| format!("{v:.0}")),
            fmt(r.rise_time_s, &|v| format!("{:.1}", v * 1e9)),
            fmt(r.strain_rate_per_s, &|v| format!("{v:.3e}")),
            format!("{:.1}", r.wall_time_s),
            reason,
        ]);
    }
    let mut width = [0usize; 8];
    for row in &cells {
        for (w, c) in width.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut out = String::new();
    for row in &cells {
        let mut line = String::new();
        for (k, c) in row.iter().enumerate() {
            if k > 0 {
                line.push_str("  ");
            }
            let pad = width[k] - c.chars().count();
            // Names and words left-aligned, numbers right-aligned.
            if k < 2 || k == 7 {
                line.push_str(c);
                if k < 7 {
                    line.push_str(&" ".repeat(pad));
                }
            } else {
                line.push_str(&" ".repeat(pad));
                line.push_str(c);
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out.push_str(&format!(
        "{} of {} experiment(s) reduced, {} failed, {:.1} s\n",
        report.succeeded, report.experiments, report.failed, report.wall_time_s
    ));
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_list_skips_comments_and_blank_lines() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("list.txt");
        std::fs::write(&p, "# campaign 3\nshot-1\n\n  shot-2  # repeat\n   \n").unwrap();
        assert_eq!(
            read_list(&p).unwrap(),
            vec![PathBuf::from("shot-1"), PathBuf::from("shot-2")]
        );
        std::fs::write(&p, "# nothing\n\n").unwrap();
        assert!(read_list(&p).unwrap_err().to_string().contains("list.txt"));
    }

    #[test]
    fn outputs_go_beside_or_under_the_parent_and_collisions_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("a/shot");
        let b = d.path().join("b/shot");
        std::fs::create_dir_all(&a).unwrap();
        std::fs::create_dir_all(&b).unwrap();
        let items = plan(&[a.clone(), b.clone()], None).unwrap();
        assert_eq!(items[0].output, a.join("process"));
        assert_eq!(items[1].output, b.join("process"));
        let parent = d.path().join("out");
        let e = plan(&[a.clone(), b.clone()], Some(&parent)).unwrap_err();
        assert!(e.to_string().contains("share the name shot"), "{e}");
        let e = plan(&[a.clone(), a.join("../shot")], None).unwrap_err();
        assert!(e.to_string().contains("given twice"), "{e}");
        let c = d.path().join("c/other");
        std::fs::create_dir_all(&c).unwrap();
        let items = plan(&[a, c], Some(&parent)).unwrap();
        assert_eq!(items[0].output, parent.join("shot"));
        assert_eq!(items[1].output, parent.join("other"));
    }
}
