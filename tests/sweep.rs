//! `shockdic sweep` through the real binary on the tiny scene (`synthetic/sweep-tiny.toml`):
//! the CSV's columns and rows, the study's rows, the Markdown tables and recommendations
//! against the CSV (the recommendation recomputed here from the CSV), the Pareto figures,
//! a failing setting that stays a row, and bad usage.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("synthetic/sweep-tiny.toml")
}

/// The columns the issue fixes (family, parameter, value, status, message, wall time,
/// points/s) and the error columns with their unit suffixes.
const LEAD: [&str; 9] = [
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
const ERRORS: [&str; 20] = [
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

type Row = BTreeMap<String, String>;

fn read_csv(path: &Path) -> (Vec<String>, Vec<Row>) {
    let mut r = csv::Reader::from_path(path).expect("sweep.csv");
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            header
                .iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect();
    (header, rows)
}

fn num(r: &Row, k: &str) -> f64 {
    r[k].parse().unwrap_or(f64::NAN)
}

/// The cheapest ok row whose `col` is within 10 % of the family's best, recomputed from the
/// CSV (first row on ties).
fn recommendation(rows: &[Row], family: &str, col: &str) -> (String, String) {
    let ok: Vec<&Row> = rows
        .iter()
        .filter(|r| r["family"] == family && r["status"] == "ok")
        .filter(|r| num(r, col).is_finite() && num(r, "wall_time_s").is_finite())
        .collect();
    let best = ok.iter().map(|r| num(r, col)).fold(f64::INFINITY, f64::min);
    let mut pick: Option<&Row> = None;
    for r in ok.iter().filter(|r| num(r, col) <= best * 1.1) {
        if pick.is_none_or(|p| num(r, "wall_time_s") < num(p, "wall_time_s")) {
            pick = Some(r);
        }
    }
    let p = pick.expect("a recommendation");
    (p["parameter"].clone(), p["value"].clone())
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("png");
    assert_eq!(&bytes[1..4], b"PNG", "{}", path.display());
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20))
}

#[test]
fn filter_spline_and_a_failing_dic_setting_on_the_tiny_scene() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = bin()
        .args(["sweep"])
        .arg(scene())
        .args(["--what", "filter,spline,dic", "-o"])
        .arg(&out)
        .args([
            "--only",
            "radius,smoothing,lambda_fixed,subset_px",
            "--values",
            "radius=0,2,5",
            "--values",
            "lambda_fixed=1e-24,1e-21",
            // 21 is the study's (and the default); 301 px does not fit in a 150×110 px
            // frame. (17, the study's other subset, would cost a second correlation.)
            "--values",
            "subset_px=21,301",
            "--quiet",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "sweep failed: {stderr}");
    assert!(stderr.is_empty(), "--quiet printed on stderr: {stderr}");

    let (header, rows) = read_csv(&out.join("sweep.csv"));
    let expected: Vec<String> = LEAD.iter().chain(&ERRORS).map(|s| s.to_string()).collect();
    assert_eq!(header, expected);
    // One row per setting, in order.
    let settings: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| {
            (
                r["family"].clone(),
                r["parameter"].clone(),
                r["value"].clone(),
            )
        })
        .collect();
    let want = [
        ("dic", "subset_px", "21"),
        ("dic", "subset_px", "301"),
        ("spline", "smoothing", "gcv"),
        ("spline", "smoothing", "uncertainty"),
        ("spline", "lambda_fixed", "1e-24"),
        ("spline", "lambda_fixed", "1e-21"),
        ("filter", "radius", "0"),
        ("filter", "radius", "2"),
        ("filter", "radius", "5"),
    ];
    let want: Vec<(String, String, String)> = want
        .iter()
        .map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string()))
        .collect();
    assert_eq!(settings, want);

    let get = |p: &str, v: &str| {
        rows.iter()
            .find(|r| r["parameter"] == p && r["value"] == v)
            .unwrap()
    };
    // The study's settings are rows and marked.
    for (p, v) in [("subset_px", "21"), ("radius", "5")] {
        assert_eq!(get(p, v)["study"], "true", "{p}={v}");
    }
    assert_eq!(get("radius", "2")["study"], "false");
    assert_eq!(get("subset_px", "21")["default"], "true");
    // The failing setting is a row with its message; the others ran.
    let bad = get("subset_px", "301");
    assert_eq!(bad["status"], "failed");
    assert!(!bad["message"].is_empty());
    assert!(bad["displacement_rms_m"].is_empty());
    for r in rows.iter().filter(|r| r["value"] != "301") {
        assert_eq!(r["status"], "ok", "{r:?}");
        assert!(num(r, "wall_time_s") >= 0.0, "{r:?}");
        for k in [
            "displacement_rms_m",
            "vz_rms_mps",
            "vz_filtered_rms_mps",
            "ufs_error_mps",
        ] {
            assert!(num(r, k).is_finite(), "{k} of {r:?}");
        }
    }
    // Radius 0 is the raw field: its filtered error is the raw one, and filtering helps
    // (the noise is spatially random at the scale of the filter).
    let r0 = get("radius", "0");
    assert_eq!(num(r0, "vz_filtered_rms_mps"), num(r0, "vz_rms_mps"));
    assert!(num(get("radius", "5"), "vz_filtered_rms_mps") < num(r0, "vz_rms_mps"));
    // The DIC row's displacement error is sub-pixel (70 µm/px), its throughput positive.
    let r = get("subset_px", "21");
    assert!(num(r, "displacement_rms_m") < 0.5 * 70e-6, "{r:?}");
    assert!(num(r, "points_per_s") > 0.0);

    // sweep.md: a table per family with one line per row, and the recommendation the CSV
    // gives.
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    for (family, col) in [
        ("dic", "displacement_rms_m"),
        ("spline", "vz_rms_mps"),
        ("filter", "vz_filtered_rms_mps"),
    ] {
        let section = md
            .split(&format!("## {family}\n"))
            .nth(1)
            .unwrap_or_else(|| panic!("no {family} section"));
        let section = section.split("\n## ").next().unwrap();
        let n_rows = rows.iter().filter(|r| r["family"] == family).count();
        let table_lines = section
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| parameter"))
            .count();
        assert_eq!(table_lines, n_rows, "{family}");
        let (p, v) = recommendation(&rows, family, col);
        let line = section
            .lines()
            .find(|l| l.starts_with("Recommendation:"))
            .unwrap_or_else(|| panic!("no recommendation for {family}"));
        assert!(
            line.starts_with(&format!("Recommendation: `{p} = {v}`")) && line.contains(col),
            "{family}: {line} (CSV gives {p} = {v})"
        );
        let png = out.join(format!("pareto_{family}.png"));
        let (w, h) = png_size(&png);
        assert!(w >= 800 && h >= 500, "{w}×{h}");
        assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    }
    assert!(md.contains("★ study"));
}

#[test]
fn bad_family_and_bad_scene_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .args(["sweep"])
        .arg(scene())
        .args(["--what", "dics", "-o"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("dics"));
    let o = bin()
        .args(["sweep", "no/such-scene.toml", "-o"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no/such-scene.toml"));
    // An unknown parameter, and the solver family on a scene without a solver.
    let o = bin()
        .args(["sweep"])
        .arg(scene())
        .args(["--what", "filter", "--values", "subset=3", "-o"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = bin()
        .args(["sweep"])
        .arg(scene())
        .args(["--what", "solver", "-o"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("solver"));
}
