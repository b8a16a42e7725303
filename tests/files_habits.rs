//! Files as users of the field write and read them, through the real binary: CSV dialects
//! (semicolons with decimal commas, tabs, whitespace, units in headers, CRLF line numbers),
//! `spline --column` on process's own profile.csv, `fit` of partial tables and of results
//! folders, an output that is its input refused, the MATLAB v5 export read back by an
//! independent parser written here, `export --csv-per-frame`, and `init`.
mod common;

use assert_cmd::Command;
use common::*;
use std::path::{Path, PathBuf};

use shockdic::io::bundle::{create_bundle, AttrValue, BundleFormat, DataView};

fn bin() -> Command {
    Command::cargo_bin("shockdic").expect("binary built")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Run, expect exit code 2, no panic, and a message containing every `needle`.
fn fails_with(args: &[&str], needles: &[&str]) -> String {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "args {args:?}: stderr {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "args {args:?}: `{n}` not in: {err}");
    }
    err
}

/// Run, expect success; (stdout, stderr).
fn succeeds(args: &[&str]) -> (String, String) {
    let out = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "args {args:?}: stderr {err}");
    (String::from_utf8_lossy(&out.stdout).into_owned(), err)
}

fn metrics_json(p: &Path) -> (serde_json::Value, String) {
    let (out, err) = succeeds(&[
        "metrics",
        s(p),
        "--thickness",
        "6.89e-3",
        "--rho0",
        "1483.62",
        "--json",
    ]);
    (serde_json::from_str(&out).unwrap(), err)
}

/// Relative agreement of two readings of the same numbers: the dialects print the same
/// decimal digits, so only the unit scaling (one multiplication) may differ, by an ulp or so.
const SAME_READING_REL: f64 = 1e-12;

#[test]
fn csv_dialects_read_to_the_same_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t = times(128, 100e-9);
    // Plateau 746 m/s: the truth every dialect must find.
    let u = erf_profile(&t, 746.0, 2e-6, 600e-9);
    let rows = |f: &dyn Fn(f64, f64) -> String| -> String {
        t.iter().zip(&u).map(|(a, b)| f(*a, *b) + "\n").collect()
    };
    let plain = write(
        d,
        "plain.csv",
        &("t,ufs\n".to_owned() + &rows(&|a, b| format!("{a:e},{b}"))),
    );
    let (reference, _) = metrics_json(&plain);
    let ufs = reference["hugoniot_ufs_mps"].as_f64().unwrap();
    assert!((ufs - 746.0).abs() < 746.0 * 0.01, "plateau {ufs}");

    // Semicolons with decimal commas (a European spreadsheet), times in µs, km/s.
    let semi = "Time (µs);Velocity (km/s)\r\n".to_owned()
        + &t.iter()
            .zip(&u)
            .map(|(a, b)| format!("{};{}\r\n", a * 1e6, b / 1e3).replace('.', ","))
            .collect::<String>();
    let semi = write(d, "semi.csv", &semi);
    // Tabs with units in brackets; whitespace with the unit in parentheses split by spaces.
    let tab = write(
        d,
        "tab.txt",
        &("time [ns]\tufs [m/s]\n".to_owned() + &rows(&|a, b| format!("{}\t{b}", a * 1e9))),
    );
    let ws = write(
        d,
        "ws.dat",
        &("# exported by a scope\nt (us)    ufs (mm/us)\n".to_owned()
            + &rows(&|a, b| format!("  {}   {}", a * 1e6, b / 1e3))),
    );
    for p in [&semi, &tab, &ws] {
        let (m, err) = metrics_json(p);
        for key in [
            "hugoniot_ufs_mps",
            "arrival_time_s",
            "rise_time_s",
            "shock_velocity_mps",
        ] {
            let (a, b) = (m[key].as_f64().unwrap(), reference[key].as_f64().unwrap());
            assert!(
                (a - b).abs() <= SAME_READING_REL * b.abs().max(1e-30) + 1e-9 * b.abs(),
                "{}: {key} {a} vs {b}",
                p.display()
            );
        }
        // The scaling is said on stderr.
        assert!(err.contains("read as `t`"), "{}: {err}", p.display());
    }
    // A unit that contradicts its quantity is refused, saying what to change.
    let bad = write(d, "bad.csv", "Time (m/s),ufs\n0,1\n");
    fails_with(
        &[
            "metrics",
            s(&bad),
            "--thickness",
            "6.89e-3",
            "--rho0",
            "1483.62",
        ],
        &["bad.csv", "line 1", "correct the unit"],
    );
    // A header without a unit is not guessed: the message says how to name it.
    let nounit = write(d, "nounit.csv", "time,ufs\n0,1\n");
    fails_with(
        &[
            "metrics",
            s(&nounit),
            "--thickness",
            "6.89e-3",
            "--rho0",
            "1483.62",
        ],
        &["missing column `t`", "`time (s)`"],
    );
}

#[test]
fn crlf_files_name_the_right_line() {
    let dir = tempfile::tempdir().unwrap();
    // Line 1 comment, 2 header, 3 blank, 4 good, 5 bad: as an editor numbers them.
    let p = write(
        dir.path(),
        "crlf.csv",
        "# shot 3\r\nt,value\r\n\r\n0,1\r\n1e-7,abc\r\n2e-7,3\r\n",
    );
    let out = dir.path().join("o.csv");
    fails_with(
        &["spline", s(&p), "-o", s(&out)],
        &["crlf.csv", "line 5", "`abc`"],
    );
    let p = write(dir.path(), "ragged.csv", "t;value\r\n0;1\r\n1;2;3\r\n");
    fails_with(
        &["spline", s(&p), "-o", s(&out)],
        &["ragged.csv", "line 3", "3 cells"],
    );
}

#[test]
fn spline_column_reads_process_profile() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // process's profile.csv layout; w_m = a t², so its rate is 2 a t (exact for a cubic
    // spline away from the ends with a tiny fixed λ).
    let a = 1e5; // m/s²
    let t = times(41, 100e-9);
    let mut text = String::from("t,ufs,w_m,vz_mean_mps\n");
    for &x in &t {
        text += &format!("{x:e},{},{:e},{}\n", 2.0 * a * x, a * x * x, 2.0 * a * x);
    }
    let p = write(d, "profile.csv", &text);
    let out = d.join("w_rate.csv");
    fails_with(
        &["spline", s(&p), "-o", s(&out)],
        &["no column `value`", "--column NAME"],
    );
    succeeds(&[
        "spline",
        s(&p),
        "-o",
        s(&out),
        "--column",
        "w_m",
        "--lambda",
        "1e-30",
        "--quiet",
    ]);
    let back = shockdic::io::Table::read(&out).unwrap();
    let (tt, rate) = (
        back.column_f64("t").unwrap(),
        back.column_f64("rate").unwrap(),
    );
    // 1e-3 relative: λ = 1e-30 m²s³ leaves a smoothing bias far below that.
    for (x, r) in tt.iter().zip(&rate).skip(5).take(30) {
        assert!((r - 2.0 * a * x).abs() < 1e-3 * 2.0 * a * x, "t {x}: {r}");
    }
    // A table of t and one other column smooths that column without --column.
    let two = write(
        d,
        "disp.csv",
        "t (us),Displacement (mm)\n0,0\n0.1,0.001\n0.2,0.004\n0.3,0.009\n0.4,0.016\n",
    );
    let out2 = d.join("two.csv");
    succeeds(&["spline", s(&two), "-o", s(&out2), "--quiet"]);
}

#[test]
fn fit_needs_only_its_columns() {
    let dir = tempfile::tempdir().unwrap();
    // Hand values on Us = 2600 + 1.5 up exactly.
    let p = write(
        dir.path(),
        "usup.csv",
        "name;Up (m/s);Us (km/s)\nA;100;2,75\nB;200;2,9\nC;400;3,2\n",
    );
    let (out, _) = succeeds(&["fit", s(&p), "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        (v["us_up"]["c0"].as_f64().unwrap() - 2600.0).abs() < 1e-6,
        "{v}"
    );
    assert!(
        (v["us_up"]["s"].as_f64().unwrap() - 1.5).abs() < 1e-9,
        "{v}"
    );
    assert!(v["rise_time_vs_stress"].is_null() && v["stress_vs_strain_rate"].is_null());
    let skipped: Vec<&str> = v["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["fit"].as_str().unwrap())
        .collect();
    assert_eq!(skipped, ["rise_time_vs_stress", "stress_vs_strain_rate"]);
    let (table, _) = succeeds(&["fit", s(&p)]);
    assert!(
        table.contains("skipped") && table.contains("C0 = 2600.0"),
        "{table}"
    );
    // No usable column at all: exit 2, saying which names it reads.
    let q = write(dir.path(), "none.csv", "name,pressure\nA,1\nB,2\n");
    fails_with(&["fit", s(&q)], &["none.csv", "up_mps", "Stress (GPa)"]);
}

#[test]
fn fit_reads_results_folders() {
    let dir = tempfile::tempdir().unwrap();
    let rho0 = 1500.0;
    // Us = 3000 + 1.2 up; rise time Δt[ns] = 10^3 · σ[GPa]^-1 (a = 3, b = −1 exactly).
    let mut args = vec!["fit".to_owned()];
    for (k, up) in [150.0_f64, 300.0, 450.0].iter().enumerate() {
        let us = 3000.0 + 1.2 * up;
        let sigma = rho0 * us * up;
        let rise = 1e3 / (sigma / 1e9) * 1e-9;
        let f = dir.path().join(format!("shot{k}"));
        std::fs::create_dir(&f).unwrap();
        let report = serde_json::json!({
            "hugoniot_ufs_mps": 2.0 * up,
            "up_mps": up,
            "shock_velocity_mps": us,
            "stress_pa": sigma,
            "rise_time_s": rise,
            "strain_rate_per_s": up / (us * rise),
        });
        std::fs::write(f.join("report.json"), report.to_string()).unwrap();
        args.push(f.display().to_string());
    }
    args.push("--json".into());
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let (out, _) = succeeds(&argv);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let g = |a: &str, b: &str| v[a][b].as_f64().unwrap();
    assert!((g("us_up", "c0") - 3000.0).abs() < 1e-6 && (g("us_up", "s") - 1.2).abs() < 1e-9);
    assert!((g("rise_time_vs_stress", "a") - 3.0).abs() < 1e-9, "{v}");
    assert!((g("rise_time_vs_stress", "b") + 1.0).abs() < 1e-9, "{v}");
    assert_eq!(v["experiments"], 3);
    assert_eq!(v["skipped"].as_array().unwrap().len(), 0);
    // A folder without report.json is named.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    fails_with(&["fit", &args[1], s(&empty)], &["empty", "no report.json"]);
}

#[test]
fn an_output_that_is_its_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let raw = "t,value\n0,0\n1,1\n2,4\n3,9\n4,16\n";
    let p = write(dir.path(), "disp.csv", raw);
    fails_with(
        &["spline", s(&p), "-o", s(&p)],
        &["disp.csv", "is the input", "another output"],
    );
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let other = dir.path().join("sub/../disp.csv");
    fails_with(&["spline", s(&p), "-o", s(&other)], &["is the input"]);
    assert_eq!(
        std::fs::read_to_string(&p).unwrap(),
        raw,
        "the raw record changed"
    );
    // correlate: the output may not be either frame.
    let frame = write(dir.path(), "ref.tif", "not read");
    fails_with(
        &["correlate", s(&frame), s(&frame), "-o", s(&frame)],
        &["ref.tif", "is the input"],
    );
    // A successful write leaves no temporary file behind.
    let out = dir.path().join("out.csv");
    succeeds(&["spline", s(&p), "-o", s(&out), "--quiet"]);
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

// ---------------------------------------------------------------------------------------
// An independent reader of the MAT v5 subset (MATLAB 7 MAT-File Format, ch. 1): header,
// tagged elements padded to 8 bytes (and the small-element form), miMATRIX with array
// flags, dimensions, name and real part; structs.

#[derive(Debug)]
enum MatValue {
    Num {
        class: u8,
        dims: Vec<usize>,
        data: Vec<f64>,
    },
    Char(String),
    Struct(Vec<(String, MatValue)>),
}

fn u32le(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes(b[i..i + 4].try_into().unwrap())
}

/// One tagged element at `i`: (type, data, next offset).
fn tag(b: &[u8], i: usize) -> (u32, &[u8], usize) {
    let t = u32le(b, i);
    if t >> 16 != 0 {
        // Small data element: size in the upper half, data in the next 4 bytes.
        let n = (t >> 16) as usize;
        return (t & 0xffff, &b[i + 4..i + 4 + n], i + 8);
    }
    let n = u32le(b, i + 4) as usize;
    (t, &b[i + 8..i + 8 + n], i + 8 + n.div_ceil(8) * 8)
}

fn numbers(ty: u32, d: &[u8]) -> Vec<f64> {
    match ty {
        9 => d
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect(),
        7 => d
            .chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
            .collect(),
        5 => d
            .chunks(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()) as f64)
            .collect(),
        2 => d.iter().map(|&v| v as f64).collect(),
        4 => d
            .chunks(2)
            .map(|c| u16::from_le_bytes(c.try_into().unwrap()) as f64)
            .collect(),
        other => panic!("data type {other} not expected"),
    }
}

/// Parse the body of a miMATRIX: (name, value).
fn matrix(body: &[u8]) -> (String, MatValue) {
    let (ty, flags, i) = tag(body, 0);
    assert_eq!(ty, 6, "array flags are miUINT32");
    let class = flags[0];
    let (ty, dims, i) = tag(body, i);
    assert_eq!(ty, 5, "dimensions are miINT32");
    let dims: Vec<usize> = numbers(5, dims).iter().map(|&v| v as usize).collect();
    let (ty, name, mut i) = tag(body, i);
    assert_eq!(ty, 1, "the name is miINT8");
    let name = String::from_utf8(name.to_vec()).unwrap();
    let value = match class {
        2 => {
            let (_, len, j) = tag(body, i);
            let len = u32le(len, 0) as usize;
            let (_, names, j) = tag(body, j);
            i = j;
            let mut fields = Vec::new();
            for chunk in names.chunks(len) {
                let fname =
                    String::from_utf8(chunk.iter().take_while(|&&c| c != 0).copied().collect())
                        .unwrap();
                let (ty, sub, j) = tag(body, i);
                assert_eq!(ty, 14);
                i = j;
                fields.push((fname, matrix(sub).1));
            }
            MatValue::Struct(fields)
        }
        4 => {
            let (ty, d, _) = tag(body, i);
            let units: Vec<u16> = numbers(ty, d).iter().map(|&v| v as u16).collect();
            MatValue::Char(String::from_utf16(&units).unwrap())
        }
        _ => {
            let (ty, d, _) = tag(body, i);
            MatValue::Num {
                class,
                dims,
                data: numbers(ty, d),
            }
        }
    };
    (name, value)
}

fn read_mat(path: &Path) -> Vec<(String, MatValue)> {
    let b = std::fs::read(path).unwrap();
    assert!(b[..116].starts_with(b"MATLAB 5.0 MAT-file"), "header text");
    assert_eq!(u16::from_le_bytes([b[124], b[125]]), 0x0100, "version");
    assert_eq!(&b[126..128], b"IM", "little-endian indicator");
    let mut i = 128;
    let mut vars = Vec::new();
    while i < b.len() {
        let (ty, body, next) = tag(&b, i);
        assert_eq!(ty, 14, "top-level elements are miMATRIX");
        vars.push(matrix(body));
        i = next;
    }
    vars
}

fn field<'a>(v: &'a [(String, MatValue)], name: &str) -> &'a MatValue {
    &v.iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no `{name}`"))
        .1
}

#[test]
fn mat_export_reads_back_with_matlab_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let fields = dir.path().join("fields");
    let (nt, ny, nx) = (2, 3, 4);
    // Values that encode their own NumPy index: a[k,i,j] = 100k + 10i + j.
    let cube =
        ndarray::Array3::from_shape_fn((nt, ny, nx), |(k, i, j)| (100 * k + 10 * i + j) as f64);
    let status = cube.mapv(|v| (v as u32 % 7) as u8);
    let t = [0.0, 1e-7];
    let mut w = create_bundle(&fields, BundleFormat::Mat).unwrap();
    w.write_dataset("Vz", DataView::of(&cube), "m/s", "normal velocity")
        .unwrap();
    w.write_dataset(
        "Vz32",
        DataView::of(&cube.mapv(|v| v as f32)),
        "m/s",
        "single",
    )
    .unwrap();
    w.write_dataset(
        "idx",
        DataView::of(&cube.mapv(|v| v as i32 - 50)),
        "",
        "int32",
    )
    .unwrap();
    w.write_dataset("status", DataView::of(&status), "", "codes")
        .unwrap();
    w.write_dataset("t", DataView::from(&t[..]), "s", "frame times")
        .unwrap();
    w.set_attribute("thickness_m", AttrValue::Float(6.89e-3))
        .unwrap();
    w.set_attribute("experiment", AttrValue::from("shot 3"))
        .unwrap();
    w.finish().unwrap();
    // The npy bundle beside it is complete too (shockdic reads that one back).
    assert!(fields.join("manifest.json").is_file());

    let vars = read_mat(&dir.path().join("fields.mat"));
    let names: Vec<&str> = vars.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["Vz", "Vz32", "idx", "status", "t", "shockdic"]);
    for (name, class, offset) in [("Vz", 6u8, 0.0), ("Vz32", 7, 0.0), ("idx", 12, -50.0)] {
        let MatValue::Num {
            class: c,
            dims,
            data,
        } = field(&vars, name)
        else {
            panic!()
        };
        assert_eq!(*c, class, "{name}");
        assert_eq!(dims, &[nt, ny, nx], "{name}: size() must be [nt ny nx]");
        // Column-major: MATLAB's (k, i, j) (0-based here) is at k + nt·(i + ny·j).
        for k in 0..nt {
            for i in 0..ny {
                for j in 0..nx {
                    let want = (100 * k + 10 * i + j) as f64 + offset;
                    assert_eq!(data[k + nt * (i + ny * j)], want, "{name}[{k},{i},{j}]");
                }
            }
        }
    }
    let MatValue::Num { class, dims, data } = field(&vars, "status") else {
        panic!()
    };
    assert_eq!((*class, dims.as_slice()), (9, &[nt, ny, nx][..]));
    assert_eq!(data[1 + nt * (2 + ny * 3)], ((100 + 20 + 3) % 7) as f64);
    let MatValue::Num { dims, data, .. } = field(&vars, "t") else {
        panic!()
    };
    assert_eq!((dims.as_slice(), data.as_slice()), (&[2, 1][..], &t[..]));
    let MatValue::Struct(meta) = field(&vars, "shockdic") else {
        panic!()
    };
    let MatValue::Struct(units) = field(meta, "units") else {
        panic!()
    };
    assert!(matches!(field(units, "Vz"), MatValue::Char(u) if u == "m/s"));
    assert!(matches!(field(units, "status"), MatValue::Char(u) if u.is_empty()));
    let MatValue::Struct(desc) = field(meta, "descriptions") else {
        panic!()
    };
    assert!(matches!(field(desc, "t"), MatValue::Char(u) if u == "frame times"));
    let MatValue::Struct(attrs) = field(meta, "attributes") else {
        panic!()
    };
    assert!(
        matches!(field(attrs, "thickness_m"), MatValue::Num { data, .. } if data == &[6.89e-3])
    );
    assert!(matches!(field(attrs, "experiment"), MatValue::Char(u) if u == "shot 3"));
    assert!(matches!(field(meta, "format"), MatValue::Char(u) if u == "shockdic-results-bundle"));
}

#[test]
fn export_writes_one_csv_per_frame() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("out");
    let (nt, ny, nx) = (3, 2, 3);
    let map = |c: f64| {
        ndarray::Array2::from_shape_fn((ny, nx), move |(i, j)| c + (10 * i + j) as f64 * 1e-3)
    };
    let cube = |c: f64| {
        ndarray::Array3::from_shape_fn((nt, ny, nx), move |(k, i, j)| {
            c * (1 + k) as f64 + (10 * i + j) as f64
        })
    };
    let mut status = ndarray::Array3::<u8>::zeros((nt, ny, nx));
    status[[1, 0, 2]] = 4;
    let mut vz = cube(3.0);
    vz[[1, 0, 2]] = f64::NAN;
    let mut w = create_bundle(results.join("fields"), BundleFormat::Npy).unwrap();
    for (n, m) in [("x", map(0.0)), ("y", map(1.0)), ("z", map(2.0))] {
        w.write_dataset(n, DataView::of(&m), "m", n).unwrap();
    }
    for (n, c) in [
        ("U", 1e-6),
        ("V", 2e-6),
        ("W", 3e-6),
        ("Vx", 1.0),
        ("Vy", 2.0),
    ] {
        w.write_dataset(n, DataView::of(&cube(c)), "m", n).unwrap();
    }
    w.write_dataset("Vz", DataView::of(&vz), "m/s", "Vz")
        .unwrap();
    w.write_dataset("status", DataView::of(&status), "", "codes")
        .unwrap();
    w.finish().unwrap();

    let csv = dir.path().join("csv");
    succeeds(&["export", s(&results), "--csv-per-frame", s(&csv), "--quiet"]);
    for k in 0..nt {
        let p = csv.join(format!("frame_{k:04}.csv"));
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("x_m,y_m,z_m,U_m,V_m,W_m,Vx_mps,Vy_mps,Vz_mps,status")
        );
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), ny * nx);
        for i in 0..ny {
            for j in 0..nx {
                let r = &rows[i * nx + j];
                let num = |c: usize| r[c].parse::<f64>().unwrap();
                let id = (10 * i + j) as f64;
                assert_eq!(num(0), id * 1e-3);
                assert_eq!(num(2), 2.0 + id * 1e-3);
                assert_eq!(num(5), 3e-6 * (1 + k) as f64 + id);
                if (k, i, j) == (1, 0, 2) {
                    assert_eq!((r[8], r[9]), ("NaN", "4"));
                } else {
                    assert_eq!(num(8), 3.0 * (1 + k) as f64 + id);
                    assert_eq!(r[9], "0");
                }
            }
        }
    }
    assert!(!csv.join(format!("frame_{nt:04}.csv")).exists());
    // Not a results folder: named.
    fails_with(
        &[
            "export",
            s(&csv),
            "--csv-per-frame",
            s(&dir.path().join("x")),
        ],
        &["not a `shockdic process` results folder"],
    );
}

#[test]
fn init_writes_a_template_that_parses() {
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("shot7");
    succeeds(&["init", s(&exp), "--quiet"]);
    assert!(exp.join("frames/cam0").is_dir() && exp.join("frames/cam1").is_dir());
    let template = std::fs::read_to_string(exp.join("experiment.toml")).unwrap();
    // As written, the required frame interval is still to be filled: process's loader says so.
    assert!(shockdic::pipeline::ExperimentInfo::load(&exp).is_err());
    // Fill only the required values.
    let filled = template
        .replace("# frame_interval_s = 100e-9", "frame_interval_s = 50e-9")
        .replace(
            "# first_frame_time_s = 0.5e-6",
            "first_frame_time_s = 0.2e-6",
        );
    std::fs::write(exp.join("experiment.toml"), &filled).unwrap();
    let info = shockdic::pipeline::ExperimentInfo::load(&exp).unwrap();
    assert_eq!(info.frame_interval_s, 50e-9);
    assert_eq!(info.first_frame_time_s, 0.2e-6);
    assert_eq!(info.thickness_m, None);
    // Uncomment every example key: all of them are keys the loader knows.
    let all: String = template
        .lines()
        .map(|l| match l.strip_prefix("# ") {
            Some(kv) if kv.split_once(" = ").is_some_and(|(k, _)| !k.contains(' ')) => {
                kv.to_owned()
            }
            _ => l.to_owned(),
        })
        .map(|l| l + "\n")
        .collect();
    std::fs::write(exp.join("experiment.toml"), &all).unwrap();
    let info = shockdic::pipeline::ExperimentInfo::load(&exp).unwrap();
    assert_eq!(info.frame_interval_s, 100e-9);
    assert_eq!(
        (info.thickness_m, info.rho0, info.c0, info.s),
        (Some(6.89e-3), Some(1483.62), Some(2900.0), Some(1.49))
    );
    assert_eq!((info.frame_count, info.cameras), (Some(128), Some(2)));
    // A second init never overwrites it.
    fails_with(&["init", s(&exp)], &["experiment.toml", "already exists"]);
    assert_eq!(
        std::fs::read_to_string(exp.join("experiment.toml")).unwrap(),
        all
    );
}

/// Issue 19, case 6: `shockdic fit table4.csv --json | head -1` panicked on the closed pipe
/// (exit 101). The reader closes its end before the program writes: the program ends
/// quietly, exit 0 (or 141, killed by SIGPIPE), no panic.
#[test]
fn a_closed_stdout_ends_quietly() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_shockdic"))
        .arg("fit")
        .arg(root.join("examples/data/table4.csv"))
        .arg("--json")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        matches!(out.status.code(), Some(0) | Some(141) | None),
        "{:?}: {err}",
        out.status
    );
}
