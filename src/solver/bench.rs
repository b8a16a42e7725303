//! The solver's grind-time benchmark (`shockdic bench`): one-thread and many-thread runs
//! of a scene, interleaved, so that a busy or throttling machine disturbs both alike.
//!
//! On a shared host single runs of the same scene vary by tens of per cent from minute
//! to minute; the speed-up of two threads is then best measured by pairs of runs made
//! back to back (the order alternating from pair to pair), and summarised by the median
//! of the pairs' ratios and by the ratio of the fastest runs. The grind time is wall time
//! per zone per step of whole runs, setup and outputs included, as in
//! `cargo bench --bench solver`. Each pair's two runs are also checked to give the same
//! free-surface record, bit for bit.

use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use super::scene::Scene;
use super::{simulate, RunOptions, SimulationResult};
use crate::{Error, Result};

/// The benchmark scene of `cargo bench --bench solver` (`synthetic/bench.toml`).
pub const DEFAULT_SCENE: &str = include_str!("../../synthetic/bench.toml");

/// What [`bench`] measured.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Zones of the mesh.
    pub zones: usize,
    /// Time steps of one run.
    pub steps: usize,
    /// Threads of the parallel runs.
    pub threads: usize,
    /// Pairs of runs.
    pub pairs: usize,
    /// Wall times of the one-thread runs (s), pair by pair.
    pub one_thread_run_s: Vec<f64>,
    /// Wall times of the parallel runs (s), pair by pair.
    pub parallel_run_s: Vec<f64>,
    /// Median one-thread grind time (ns per zone-step).
    pub one_thread_median_ns_per_zone_step: f64,
    /// Fastest one-thread grind time (ns per zone-step).
    pub one_thread_min_ns_per_zone_step: f64,
    /// Median parallel grind time (ns per zone-step).
    pub parallel_median_ns_per_zone_step: f64,
    /// Fastest parallel grind time (ns per zone-step).
    pub parallel_min_ns_per_zone_step: f64,
    /// Median over the pairs of one-thread time / parallel time.
    pub speedup_median: f64,
    /// Fastest one-thread run / fastest parallel run.
    pub speedup_of_minima: f64,
    /// Every pair's runs gave the same free-surface record, bit for bit.
    pub identical_results: bool,
}

fn median(v: &[f64]) -> f64 {
    crate::metrics::median(&mut v.to_vec())
}

fn same_record(a: &SimulationResult, b: &SimulationResult) -> bool {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    a.times_s.len() == b.times_s.len()
        && bits(&a.free_surface) == bits(&b.free_surface)
        && bits(&a.ufs_mps) == bits(&b.ufs_mps)
}

/// `pairs` pairs of runs of `scene`, one on one thread and one on `threads` threads,
/// alternating which goes first.
pub fn bench(
    scene: &Scene,
    pairs: usize,
    threads: usize,
    show_progress: bool,
) -> Result<BenchReport> {
    if pairs == 0 {
        return Err(Error::invalid(
            "bench --pairs",
            "must be at least 1".to_string(),
        ));
    }
    if threads < 2 {
        return Err(Error::invalid(
            "bench --threads",
            format!("must be at least 2 (got {threads}): the one-thread runs are the reference"),
        ));
    }
    let pb = if show_progress {
        let pb = ProgressBar::new(pairs as u64);
        pb.set_style(
            ProgressStyle::with_template("bench [{elapsed_precise}] {bar:40} {pos}/{len} pairs")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    } else {
        ProgressBar::hidden()
    };
    let run = |t: usize| {
        simulate(
            scene,
            &RunOptions {
                show_progress: false,
                threads: Some(t),
            },
        )
    };
    let (mut one, mut par, mut identical) = (Vec::new(), Vec::new(), true);
    let mut size = (0, 0);
    for k in 0..pairs {
        let (a, b) = if k % 2 == 0 {
            let a = run(1)?;
            (a, run(threads)?)
        } else {
            let b = run(threads)?;
            (run(1)?, b)
        };
        identical &= same_record(&a, &b);
        let s = &a.summary;
        size = (s.nx * (s.flyer_rows + s.target_rows), s.steps);
        one.push(s.run_time_s);
        par.push(b.summary.run_time_s);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let per = 1e9 / (size.0 as f64 * size.1.max(1) as f64);
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let ratios: Vec<f64> = one.iter().zip(&par).map(|(a, b)| a / b).collect();
    Ok(BenchReport {
        zones: size.0,
        steps: size.1,
        threads,
        pairs,
        one_thread_median_ns_per_zone_step: median(&one) * per,
        one_thread_min_ns_per_zone_step: min(&one) * per,
        parallel_median_ns_per_zone_step: median(&par) * per,
        parallel_min_ns_per_zone_step: min(&par) * per,
        speedup_median: median(&ratios),
        speedup_of_minima: min(&one) / min(&par),
        identical_results: identical,
        one_thread_run_s: one,
        parallel_run_s: par,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    }
}
