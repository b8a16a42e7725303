//! `report.md`: what a person reads top to bottom — the metrics in the layout of the study's
//! Table 4, the statistics, every figure inline, and the truth comparison where there is one.
//! Rendered from the `stats.json` values, so the page and the file cannot disagree.

use std::fmt::Write as _;

use serde_json::Value;

use super::figures::{Figure, Section};
use super::ExperimentReport;

fn num(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

/// `v × scale` with `prec` decimals, or "—".
fn f(v: &Value, scale: f64, prec: usize) -> String {
    num(v).map_or("—".into(), |x| format!("{:.*}", prec, x * scale))
}

fn pm(v: &Value, se: &Value, scale: f64, prec: usize) -> String {
    match (num(v), num(se)) {
        (Some(a), Some(b)) => format!("{:.*} ± {:.*}", prec, a * scale, prec, b * scale),
        (Some(a), None) => format!("{:.*}", prec, a * scale),
        _ => "—".into(),
    }
}

fn figures_of(out: &mut String, figs: &[Figure], exp: Option<usize>, section: Section) {
    for fig in figs
        .iter()
        .filter(|g| g.experiment == exp && g.section == section)
    {
        let name = fig
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "![{}](figures/{name})\n\n*{}*\n",
            fig.title, fig.caption
        );
    }
}

fn table4(out: &mut String, rows: &[(String, &Value)]) {
    out.push_str(
        "| Experiment | Target h (mm) | Normal stress σ (GPa) | Rise time Δt (ns) | Steady-state u_fs (m/s) | \
         Shock velocity U_s (km/s) | Shock strain ε | Strain rate ε̇ (1/s) | u_p (m/s) | \
         Bland Δh (mm) | Shock viscosity η (Pa·s) |\n",
    );
    out.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (name, m) in rows {
        let _ = writeln!(
            out,
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            f(&m["thickness_m"], 1e3, 2),
            f(&m["stress_pa"], 1e-9, 3),
            pm(&m["rise_time_s"], &m["rise_time_se_s"], 1e9, 0),
            pm(&m["hugoniot_ufs_mps"], &m["plateau"]["mean_se_mps"], 1.0, 1),
            pm(
                &m["shock_velocity_mps"],
                &m["shock_velocity_se_mps"],
                1e-3,
                3
            ),
            f(&m["strain"], 1.0, 4),
            num(&m["strain_rate_per_s"]).map_or("—".into(), |x| format!("{x:.3e}")),
            f(&m["up_mps"], 1.0, 1),
            f(&m["bland_min_thickness_m"], 1e3, 2),
            f(&m["shock_viscosity_pa_s"], 1.0, 0),
        );
    }
    out.push('\n');
}

fn histogram_table(out: &mut String, hs: &Value) {
    let Some(list) = hs.as_array() else { return };
    out.push_str(
        "| t (ns) | field | mean (m/s) | std/mean | skewness | excess kurtosis | P1 | P5 | P50 | P95 | P99 | min | max |\n",
    );
    out.push_str("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for h in list {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            f(&h["time_s"], 1e9, 0),
            h["field"].as_str().unwrap_or("?"),
            f(&h["mean_mps"], 1.0, 1),
            f(&h["std_normalized"], 1.0, 4),
            f(&h["skewness"], 1.0, 3),
            f(&h["kurtosis_excess"], 1.0, 3),
            f(&h["p01"], 1.0, 3),
            f(&h["p05"], 1.0, 3),
            f(&h["p50"], 1.0, 3),
            f(&h["p95"], 1.0, 3),
            f(&h["p99"], 1.0, 3),
            f(&h["min_normalized"], 1.0, 3),
            f(&h["max_normalized"], 1.0, 3),
        );
    }
    out.push_str("\nValues normalised by the field's spatial mean at that time.\n\n");
}

fn arrival_lines(out: &mut String, s: &Value) {
    let a = &s["arrival"];
    let _ = writeln!(
        out,
        "- arrival-time spread over {} points: P5–P95 {} ns, P10–P90 {} ns, min–max {} ns; median arrival {} ns",
        a["points"].as_u64().map_or("—".into(), |n| n.to_string()),
        f(&a["p05_p95_s"], 1e9, 1),
        f(&a["p10_p90_s"], 1e9, 1),
        f(&a["min_max_s"], 1e9, 1),
        f(&a["median_s"], 1e9, 1),
    );
    let _ = writeln!(
        out,
        "- points with more than one front (a shock train): {} %",
        f(&s["multi_front_fraction"], 100.0, 1)
    );
    let o = &s["overshoot"];
    let _ = writeln!(
        out,
        "- points overshooting the macroscale plateau by more than {} %: {} % (median first time {} ns)\n",
        f(&o["threshold"], 100.0, 0),
        f(&o["fraction"], 100.0, 1),
        f(&o["median_time_s"], 1e9, 0),
    );
}

fn transverse_lines(out: &mut String, t: &Value) {
    if t.is_null() {
        out.push_str("No in-plane velocity in this folder: no transverse statistics.\n\n");
        return;
    }
    let _ = writeln!(
        out,
        "- mean T peak {} m/s at {} ns ({} % of the normal plateau); noise floor of mean T {} m/s \
         (σ of Vx, Vy before arrival: {}, {} m/s)",
        f(&t["peak_mps"], 1.0, 2),
        f(&t["peak_time_s"], 1e9, 0),
        f(&t["peak_percent_of_plateau"], 1.0, 2),
        f(&t["noise_floor_mps"], 1.0, 2),
        f(&t["noise_sigma_vx_mps"], 1.0, 2),
        f(&t["noise_sigma_vy_mps"], 1.0, 2),
    );
    let _ = writeln!(
        out,
        "- RMS T at the peak frame {} m/s, corrected for the noise (E[T²] = |μ|² + σx² + σy²): {} m/s",
        f(&t["peak_rms_mps"], 1.0, 2),
        f(&t["peak_corrected_mps"], 1.0, 2),
    );
    let _ = writeln!(
        out,
        "- relaxed value (plateau window) {} m/s; relaxation slope from the peak {} m/s²",
        f(&t["relaxed_mps"], 1.0, 2),
        num(&t["relaxation_slope_mps2"]).map_or("—".into(), |x| format!("{x:.3e}")),
    );
    if let Some(r) = t["ripple_rms_mps"].as_array() {
        let list: Vec<String> = r.iter().map(|v| f(v, 1.0, 2)).collect();
        let _ = writeln!(
            out,
            "- ripple of T along the centre line (RMS about a 2 mm running mean), per time of interest: {} m/s",
            list.join(", ")
        );
    }
    out.push('\n');
}

fn truth_table(out: &mut String, s: &Value) {
    let (t, e) = (&s["truth"], &s["error"]);
    if t.is_null() {
        return;
    }
    out.push_str("#### Measured against the truth\n\n");
    let _ = writeln!(
        out,
        "The truth ({}) is the rendered motion at the same material points and times; \
         the difference is what the DIC's blur and noise add.\n",
        t["source"].as_str().unwrap_or("truth")
    );
    out.push_str("| quantity | measured | truth | error |\n|---|---:|---:|---:|\n");
    let mut row = |name: &str, path: &[&str], scale: f64, prec: usize| {
        let get = |v: &Value| path.iter().fold(v.clone(), |acc, k| acc[*k].clone());
        let _ = writeln!(
            out,
            "| {name} | {} | {} | {} |",
            f(&get(s), scale, prec),
            f(&get(t), scale, prec),
            f(&get(e), scale, prec)
        );
    };
    row(
        "u_fs plateau (m/s)",
        &["metrics", "hugoniot_ufs_mps"],
        1.0,
        2,
    );
    row("arrival time (ns)", &["metrics", "arrival_time_s"], 1e9, 1);
    row("rise time (ns)", &["metrics", "rise_time_s"], 1e9, 1);
    row("U_s (m/s)", &["metrics", "shock_velocity_mps"], 1.0, 1);
    row("σ (GPa)", &["metrics", "stress_pa"], 1e-9, 4);
    row(
        "strain rate (1/s)",
        &["metrics", "strain_rate_per_s"],
        1.0,
        0,
    );
    row(
        "arrival spread P5–P95 (ns)",
        &["arrival", "p05_p95_s"],
        1e9,
        1,
    );
    row(
        "arrival spread P10–P90 (ns)",
        &["arrival", "p10_p90_s"],
        1e9,
        1,
    );
    row(
        "multi-front fraction (%)",
        &["multi_front_fraction"],
        100.0,
        2,
    );
    row(
        "overshoot fraction (%)",
        &["overshoot", "fraction"],
        100.0,
        2,
    );
    row("mean T peak (m/s)", &["transverse", "peak_mps"], 1.0, 2);
    row(
        "mean T relaxed (m/s)",
        &["transverse", "relaxed_mps"],
        1.0,
        2,
    );
    out.push('\n');
    if let (Some(mh), Some(eh)) = (s["histograms"].as_array(), e["histograms"].as_array()) {
        out.push_str("| t (ns) | field | std/mean measured | truth (Vz) | error |\n|---:|---|---:|---:|---:|\n");
        for (h, d) in mh.iter().zip(eh) {
            let tt = t["histograms"].as_array().and_then(|l| {
                l.iter()
                    .find(|x| x["time_s"] == h["time_s"] && x["field"] == "Vz")
            });
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} |",
                f(&h["time_s"], 1e9, 0),
                h["field"].as_str().unwrap_or("?"),
                f(&h["std_normalized"], 1.0, 4),
                tt.map_or("—".into(), |x| f(&x["std_normalized"], 1.0, 4)),
                f(&d["std_normalized"], 1.0, 4),
            );
        }
        out.push('\n');
    }
}

fn experiment_section(
    out: &mut String,
    k: Option<usize>,
    e: &ExperimentReport,
    s: &Value,
    figs: &[Figure],
) {
    let _ = writeln!(
        out,
        "## {} ({})\n\nFolder `{}`: {} frames, {} points{}.\n",
        e.source.name,
        match e.source.kind {
            super::SourceKind::Process => "measured: `shockdic process`",
            super::SourceKind::Simulate =>
                "simulated: `shockdic simulate`, the free surface of a 2-D run",
        },
        e.source.dir.display(),
        e.source.fields.frames(),
        e.source.fields.points(),
        if e.source.fields.is_line() {
            " along a line (maps are x–t images, statistics taken along the line)"
        } else {
            ""
        }
    );
    out.push_str("### Macroscale profile\n\n");
    figures_of(out, figs, k, Section::Profile);
    out.push_str(
        "Times of interest (the statistics below are taken there):\n\n| time (ns) |\n|---:|\n",
    );
    if let Some(ts) = s["times_s"].as_array() {
        for t in ts {
            let _ = writeln!(out, "| {} |", f(t, 1e9, 0));
        }
    }
    out.push('\n');
    out.push_str("### Normal-velocity heterogeneity\n\n");
    histogram_table(out, &s["histograms"]);
    figures_of(out, figs, k, Section::Normal);
    out.push_str("### Point traces and arrival times\n\n");
    arrival_lines(out, s);
    figures_of(out, figs, k, Section::Traces);
    out.push_str("### Transverse velocity T = √(Vx² + Vy²)\n\n");
    transverse_lines(out, &s["transverse"]);
    figures_of(out, figs, k, Section::Transverse);
    truth_table(out, s);
}

/// The whole page.
pub fn render(
    experiments: &[ExperimentReport],
    stats: &Value,
    figs: &[Figure],
    table: &str,
) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# shockdic report\n\nshockdic {} — {} experiment{}. Units: SI unless a column says otherwise; \
         times from flyer–target contact.\n",
        env!("CARGO_PKG_VERSION"),
        experiments.len(),
        if experiments.len() == 1 { "" } else { "s" }
    );
    let per: Vec<&Value> = if experiments.len() == 1 {
        vec![stats]
    } else {
        stats["experiments"]
            .as_array()
            .map(|l| l.iter().collect())
            .unwrap_or_default()
    };
    out.push_str("## Shock metrics (layout of the study's Table 4)\n\n");
    let rows: Vec<(String, &Value)> = experiments
        .iter()
        .zip(&per)
        .map(|(e, s)| (e.source.name.clone(), &s["metrics"]))
        .collect();
    table4(&mut out, &rows);
    let _ = writeln!(out, "```text\n{table}```\n");
    let fit = &stats["fit"];
    if !fit.is_null() {
        out.push_str("## Fits across the experiments\n\n");
        let _ = writeln!(
            out,
            "- Hugoniot: U_s = {} + {} u_p (m/s), R² = {}",
            pm(&fit["us_up"]["c0"], &fit["us_up"]["c0_se"], 1.0, 1),
            pm(&fit["us_up"]["s"], &fit["us_up"]["s_se"], 1.0, 4),
            f(&fit["us_up"]["r_squared"], 1.0, 4)
        );
        let law = |v: &Value| {
            format!(
                "a = {}, b = {}, R² = {}",
                pm(&v["a"], &v["a_se"], 1.0, 3),
                pm(&v["b"], &v["b_se"], 1.0, 3),
                f(&v["r_squared"], 1.0, 4)
            )
        };
        let _ = writeln!(
            out,
            "- rise time: log10 Δt[ns] = a + b log10 σ[GPa]: {}",
            law(&fit["rise_time_vs_stress"])
        );
        let _ = writeln!(
            out,
            "- stress: log10 σ[GPa] = a + b log10 ε̇[1/s]: {}; strain-rate exponent 1/b = {}\n",
            law(&fit["stress_vs_strain_rate"]),
            pm(
                &fit["strain_rate_exponent"],
                &fit["strain_rate_exponent_se"],
                1.0,
                3
            )
        );
        figures_of(&mut out, figs, None, Section::Fit);
    }
    for (k, (e, s)) in experiments.iter().zip(&per).enumerate() {
        experiment_section(&mut out, Some(k), e, s, figs);
    }
    out
}
