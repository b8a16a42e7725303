//! Results bundles: the same writes through both back ends read back identically (names,
//! dtypes, shapes, values, units, descriptions, attributes); the on-disk layout checked
//! independently of our reader (manifest as plain JSON, `.npy` headers as bytes, `.h5` through
//! the hdf5 crate); one test per error.

use ndarray::{Array, Array1, Array2, Array3, ArrayD, IxDyn};
use shockdic::io::{
    create_bundle, open_bundle, ArrayData, AttrValue, BundleFormat, DataView, Dtype,
    NpyBundleWriter, ResultsWriter,
};
use shockdic::Error;

struct Case {
    disp: Array3<f64>,
    vel: Array2<f32>,
    index: Array1<i32>,
    status: Array2<u8>,
    scalar: ArrayD<f64>,
    t: Vec<f64>,
}

fn case() -> Case {
    Case {
        disp: Array3::from_shape_fn((3, 4, 5), |(k, i, j)| {
            1e-6 * (k as f64) + 1e-3 * (i as f64) - 0.25 * j as f64 + f64::EPSILON
        }),
        vel: Array2::from_shape_fn((2, 3), |(i, j)| 450.5 * i as f32 - j as f32 / 3.0),
        index: Array1::from_vec(vec![-7, 0, 2_000_000_000]),
        status: Array2::from_shape_fn((4, 5), |(i, j)| ((i * 5 + j) % 4) as u8),
        scalar: Array::from_elem(IxDyn(&[]), 1186.0),
        t: (0..6).map(|i| i as f64 * 1e-7).collect(),
    }
}

/// Write the case through any writer (the one API, as a trait object).
fn write_case(w: &mut dyn ResultsWriter, c: &Case) {
    w.write_dataset(
        "displacement_z_m",
        (&c.disp).into(),
        "m",
        "out-of-plane displacement",
    )
    .unwrap();
    w.write_dataset(
        "velocity_z_mps",
        DataView::of(&c.vel),
        "m/s",
        "out-of-plane velocity",
    )
    .unwrap();
    w.write_dataset("frame_index", (&c.index).into(), "", "frame numbers")
        .unwrap();
    w.write_dataset(
        "status",
        (&c.status).into(),
        "",
        "0 converged, 1 low texture, 2 diverged, 3 out of bounds",
    )
    .unwrap();
    w.write_dataset("rho0_kgpm3", (&c.scalar).into(), "kg/m^3", "density")
        .unwrap();
    w.write_dataset("t_s", c.t.as_slice().into(), "s", "frame times")
        .unwrap();
    // A transposed (non-C-order) view is stored as its logical array.
    let vt = c.vel.t();
    w.write_dataset("velocity_t", (&vt).into(), "m/s", "transposed")
        .unwrap();
    w.set_attribute("experiment", "shot 3 — Ti/epoxy".into())
        .unwrap();
    w.set_attribute("thickness_m", 3.2e-3.into()).unwrap();
    w.set_attribute("frames", 128i64.into()).unwrap();
    w.set_attribute("smoothed", true.into()).unwrap();
    w.set_attribute("thickness_m", 3.25e-3.into()).unwrap(); // replaced
    w.finish().unwrap();
}

fn check_round_trip(path: &std::path::Path, format: BundleFormat, c: &Case) {
    let b = open_bundle(path).unwrap();
    assert_eq!(b.format(), format);
    assert_eq!(b.datasets().len(), 7);
    assert_eq!(
        b.read("displacement_z_m").unwrap(),
        ArrayData::F64(c.disp.clone().into_dyn())
    );
    assert_eq!(
        b.read("velocity_z_mps").unwrap(),
        ArrayData::F32(c.vel.clone().into_dyn())
    );
    assert_eq!(
        b.read("frame_index").unwrap(),
        ArrayData::I32(c.index.clone().into_dyn())
    );
    assert_eq!(
        b.read("status").unwrap(),
        ArrayData::U8(c.status.clone().into_dyn())
    );
    assert_eq!(b.read_f64("rho0_kgpm3").unwrap(), c.scalar);
    assert_eq!(
        b.read_f64("t_s").unwrap(),
        Array1::from_vec(c.t.clone()).into_dyn()
    );
    assert_eq!(
        b.read("velocity_t").unwrap(),
        ArrayData::F32(c.vel.t().to_owned().into_dyn())
    );
    assert_eq!(b.unit("displacement_z_m").unwrap(), "m");
    assert_eq!(b.unit("velocity_z_mps").unwrap(), "m/s");
    assert_eq!(b.unit("status").unwrap(), "");
    assert_eq!(b.unit("rho0_kgpm3").unwrap(), "kg/m^3");
    let info = b.info("status").unwrap();
    assert_eq!(info.dtype, Dtype::Uint8);
    assert_eq!(info.shape, vec![4, 5]);
    assert!(info.description.starts_with("0 converged"));
    assert_eq!(b.info("rho0_kgpm3").unwrap().shape, Vec::<usize>::new());
    assert_eq!(
        b.attribute("experiment"),
        Some(&AttrValue::Text("shot 3 — Ti/epoxy".into()))
    );
    assert_eq!(b.attribute("thickness_m"), Some(&AttrValue::Float(3.25e-3)));
    assert_eq!(b.attribute("frames"), Some(&AttrValue::Int(128)));
    assert_eq!(b.attribute("smoothed"), Some(&AttrValue::Bool(true)));
    assert_eq!(b.attributes().len(), 4);
    let msg = b.read("nope").unwrap_err().to_string();
    assert!(msg.contains("nope") && msg.contains("status"), "{msg}");
}

#[test]
fn npy_bundle_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results");
    let c = case();
    let mut w = create_bundle(&path, BundleFormat::Npy).unwrap();
    assert_eq!(w.format(), BundleFormat::Npy);
    write_case(w.as_mut(), &c);
    check_round_trip(&path, BundleFormat::Npy, &c);
    // Writing order is kept.
    let b = open_bundle(&path).unwrap();
    let names: Vec<&str> = b.datasets().iter().map(|d| d.name.as_str()).collect();
    assert_eq!(names[0], "displacement_z_m");
    assert_eq!(names[6], "velocity_t");
}

#[test]
fn npy_layout_read_without_our_reader() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results");
    let c = case();
    let mut w = NpyBundleWriter::create(&path).unwrap();
    write_case(&mut w, &c);
    // The manifest as plain JSON.
    let text = std::fs::read_to_string(path.join("manifest.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(m["format"], "shockdic-results-bundle");
    assert_eq!(m["version"], 1);
    assert_eq!(m["attributes"]["frames"], 128);
    assert_eq!(m["attributes"]["smoothed"], true);
    let ds = m["datasets"].as_array().unwrap();
    let d0 = &ds[0];
    assert_eq!(d0["name"], "displacement_z_m");
    assert_eq!(d0["file"], "displacement_z_m.npy");
    assert_eq!(d0["dtype"], "float64");
    assert_eq!(d0["shape"], serde_json::json!([3, 4, 5]));
    assert_eq!(d0["unit"], "m");
    assert_eq!(d0["description"], "out-of-plane displacement");
    // The .npy headers as bytes: magic, dtype descriptor and shape as NumPy writes them.
    for (file, descr, shape) in [
        ("displacement_z_m.npy", "'<f8'", "(3, 4, 5)"),
        ("velocity_z_mps.npy", "'<f4'", "(2, 3)"),
        ("frame_index.npy", "'<i4'", "(3,)"),
        ("status.npy", "'|u1'", "(4, 5)"),
        ("rho0_kgpm3.npy", "'<f8'", "()"),
    ] {
        let bytes = std::fs::read(path.join(file)).unwrap();
        assert_eq!(&bytes[..6], b"\x93NUMPY", "{file}");
        let header = String::from_utf8_lossy(&bytes[10..bytes.len().min(200)]).to_string();
        assert!(
            header.contains(&format!("'descr': {descr}")),
            "{file}: {header}"
        );
        assert!(
            header.contains("'fortran_order': False"),
            "{file}: {header}"
        );
        assert!(
            header.contains(&format!("'shape': {shape}")),
            "{file}: {header}"
        );
    }
    // The last f64 of the displacement array, little-endian at the end of the file.
    let bytes = std::fs::read(path.join("displacement_z_m.npy")).unwrap();
    let last = f64::from_le_bytes(bytes[bytes.len() - 8..].try_into().unwrap());
    assert_eq!(last, c.disp[[2, 3, 4]]);
}

#[test]
fn bundle_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b");
    let mut w = NpyBundleWriter::create(&path).unwrap();
    let a = Array1::from_vec(vec![1.0f64, 2.0]);
    w.write_dataset("x_m", (&a).into(), "m", "x").unwrap();
    // Duplicate name, also ignoring case.
    let e = w.write_dataset("X_m", (&a).into(), "m", "x").unwrap_err();
    assert!(e.to_string().contains("twice"), "{e}");
    // Bad names.
    for bad in ["", "a/b", "a b", "../x"] {
        assert!(
            matches!(
                w.write_dataset(bad, (&a).into(), "m", ""),
                Err(Error::Invalid { .. })
            ),
            "{bad:?}"
        );
    }
    // Non-finite float attribute; reserved attribute name.
    assert!(w.set_attribute("h_m", f64::NAN.into()).is_err());
    assert!(w
        .set_attribute("shockdic_bundle_version", 2i64.into())
        .is_err());
    // Not finished yet: no manifest, so not a bundle.
    let msg = open_bundle(&path).unwrap_err().to_string();
    assert!(msg.contains("manifest.json"), "{msg}");
    w.finish().unwrap();
    // Nothing after finish.
    assert!(w.write_dataset("y_m", (&a).into(), "m", "").is_err());
    assert!(w.finish().is_err());
    // Missing path; a file where a folder is wanted.
    assert!(matches!(
        open_bundle(dir.path().join("missing")),
        Err(Error::Io { .. })
    ));
    let file = dir.path().join("plain.txt");
    std::fs::write(&file, "x").unwrap();
    assert!(NpyBundleWriter::create(&file).is_err());
    // A corrupt manifest.
    std::fs::write(path.join("manifest.json"), "{ not json").unwrap();
    let msg = open_bundle(&path).unwrap_err().to_string();
    assert!(
        msg.contains("manifest.json") && msg.contains("invalid manifest"),
        "{msg}"
    );
}

/// The names in a folder, sorted (hidden temporaries included).
fn names_in(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Write two datasets, then one the writer rejects, propagating the error as every stage
/// does (`?`): the writer is dropped unfinished.
fn write_then_fail(w: &mut dyn ResultsWriter) -> shockdic::Result<()> {
    let a = Array1::from_vec(vec![1.0f64, 2.0]);
    w.write_dataset("x_m", (&a).into(), "m", "x")?;
    w.write_dataset("y_m", (&a).into(), "m", "y")?;
    w.write_dataset("x_m", (&a).into(), "m", "written twice")?;
    w.finish()
}

#[test]
fn npy_bundle_is_written_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results");
    let c = case();
    // Dropped before finish: neither arrays nor temporaries nor a manifest.
    {
        let mut w = create_bundle(&path, BundleFormat::Npy).unwrap();
        w.write_dataset("t_s", c.t.as_slice().into(), "s", "frame times")
            .unwrap();
    }
    assert!(names_in(&path).is_empty(), "{:?}", names_in(&path));
    // A rejected write, propagated: nothing either.
    {
        let mut w = create_bundle(&path, BundleFormat::Npy).unwrap();
        assert!(write_then_fail(w.as_mut()).is_err());
    }
    assert!(names_in(&path).is_empty(), "{:?}", names_in(&path));
    // A finished bundle: only the final files.
    let mut w = create_bundle(&path, BundleFormat::Npy).unwrap();
    write_case(w.as_mut(), &c);
    drop(w);
    let mut expected: Vec<String> = [
        "displacement_z_m",
        "velocity_z_mps",
        "frame_index",
        "status",
        "rho0_kgpm3",
        "t_s",
        "velocity_t",
    ]
    .iter()
    .map(|n| format!("{n}.npy"))
    .chain(["manifest.json".to_string()])
    .collect();
    expected.sort();
    assert_eq!(names_in(&path), expected);
    check_round_trip(&path, BundleFormat::Npy, &c);
    // An interrupted rewrite of the same folder leaves the earlier bundle as it was.
    {
        let mut w = create_bundle(&path, BundleFormat::Npy).unwrap();
        let other = Array3::<f64>::zeros((1, 2, 2));
        w.write_dataset("displacement_z_m", (&other).into(), "m", "other")
            .unwrap();
    }
    assert_eq!(names_in(&path), expected);
    check_round_trip(&path, BundleFormat::Npy, &c);
}

#[test]
fn mat_export_is_written_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let fields = dir.path().join("fields");
    let a = Array1::from_vec(vec![1.0f64, 2.0]);
    {
        let mut w = create_bundle(&fields, BundleFormat::Mat).unwrap();
        w.write_dataset("x_m", (&a).into(), "m", "x").unwrap();
    }
    assert_eq!(names_in(dir.path()), ["fields"]);
    assert!(names_in(&fields).is_empty(), "{:?}", names_in(&fields));
    {
        let mut w = create_bundle(&fields, BundleFormat::Mat).unwrap();
        assert!(write_then_fail(w.as_mut()).is_err());
    }
    assert_eq!(names_in(dir.path()), ["fields"]);
    assert!(names_in(&fields).is_empty(), "{:?}", names_in(&fields));
    let mut w = create_bundle(&fields, BundleFormat::Mat).unwrap();
    w.write_dataset("x_m", (&a).into(), "m", "x").unwrap();
    w.finish().unwrap();
    assert_eq!(names_in(dir.path()), ["fields", "fields.mat"]);
    assert_eq!(names_in(&fields), ["manifest.json", "x_m.npy"]);
    let bytes = std::fs::read(dir.path().join("fields.mat")).unwrap();
    assert!(bytes.starts_with(b"MATLAB 5.0 MAT-file"));
    assert_eq!(
        open_bundle(&fields).unwrap().read_f64("x_m").unwrap(),
        a.into_dyn()
    );
}

#[cfg(not(feature = "hdf5"))]
#[test]
fn h5_without_feature_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = create_bundle(dir.path().join("r.h5"), BundleFormat::H5)
        .err()
        .expect("H5 must be refused without the feature");
    let msg = e.to_string();
    assert!(
        msg.contains("--features hdf5") && msg.contains("npy"),
        "{msg}"
    );
    assert!(BundleFormat::H5.ensure_available().is_err());
    let f = dir.path().join("r.h5");
    std::fs::write(&f, "x").unwrap();
    let msg = open_bundle(&f).unwrap_err().to_string();
    assert!(msg.contains("r.h5") && msg.contains("hdf5"), "{msg}");
}

#[cfg(feature = "hdf5")]
mod h5 {
    use super::*;

    #[test]
    fn h5_bundle_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.h5");
        let c = case();
        assert_eq!(BundleFormat::for_path(&path), BundleFormat::H5);
        let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
        write_case(w.as_mut(), &c);
        check_round_trip(&path, BundleFormat::H5, &c);
    }

    #[test]
    fn h5_layout_read_with_hdf5_crate() {
        use hdf5::types::VarLenUnicode;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.h5");
        let c = case();
        let mut w = shockdic::io::H5BundleWriter::create(&path).unwrap();
        write_case(&mut w, &c);
        let f = hdf5::File::open(&path).unwrap();
        let ds = f.dataset("displacement_z_m").unwrap();
        assert_eq!(ds.shape(), vec![3, 4, 5]);
        let units: VarLenUnicode = ds.attr("units").unwrap().read_scalar().unwrap();
        assert_eq!(units.as_str(), "m");
        let desc: VarLenUnicode = ds.attr("description").unwrap().read_scalar().unwrap();
        assert_eq!(desc.as_str(), "out-of-plane displacement");
        let v: ndarray::ArrayD<f64> = ds.read_dyn().unwrap();
        assert_eq!(v, c.disp.clone().into_dyn());
        let s: ndarray::ArrayD<u8> = f.dataset("status").unwrap().read_dyn().unwrap();
        assert_eq!(s, c.status.clone().into_dyn());
        let h: f64 = f.attr("thickness_m").unwrap().read_scalar().unwrap();
        assert_eq!(h, 3.25e-3);
        let ver: i64 = f
            .attr("shockdic_bundle_version")
            .unwrap()
            .read_scalar()
            .unwrap();
        assert_eq!(ver, 1);
    }

    #[test]
    fn npy_and_h5_hold_the_same_bundle() {
        let dir = tempfile::tempdir().unwrap();
        let c = case();
        for (p, fmt) in [("r", BundleFormat::Npy), ("r.h5", BundleFormat::H5)] {
            let mut w = create_bundle(dir.path().join(p), fmt).unwrap();
            write_case(w.as_mut(), &c);
        }
        let a = open_bundle(dir.path().join("r")).unwrap();
        let b = open_bundle(dir.path().join("r.h5")).unwrap();
        let mut ia: Vec<_> = a
            .datasets()
            .iter()
            .map(|d| {
                (
                    d.name.clone(),
                    d.dtype,
                    d.shape.clone(),
                    d.unit.clone(),
                    d.description.clone(),
                )
            })
            .collect();
        let mut ib: Vec<_> = b
            .datasets()
            .iter()
            .map(|d| {
                (
                    d.name.clone(),
                    d.dtype,
                    d.shape.clone(),
                    d.unit.clone(),
                    d.description.clone(),
                )
            })
            .collect();
        ia.sort_by(|x, y| x.0.cmp(&y.0));
        ib.sort_by(|x, y| x.0.cmp(&y.0));
        assert_eq!(ia, ib);
        assert_eq!(a.attributes(), b.attributes());
        for d in a.datasets() {
            assert_eq!(
                a.read(&d.name).unwrap(),
                b.read(&d.name).unwrap(),
                "{}",
                d.name
            );
        }
    }

    #[test]
    fn h5_bundle_is_written_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.h5");
        let c = case();
        // Dropped before finish: neither the file nor a temporary.
        {
            let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
            w.write_dataset("t_s", c.t.as_slice().into(), "s", "frame times")
                .unwrap();
            assert_eq!(names_in(dir.path()).len(), 1, "the temporary");
            assert!(!path.exists());
        }
        assert!(
            names_in(dir.path()).is_empty(),
            "{:?}",
            names_in(dir.path())
        );
        // A rejected write, propagated: no file.
        {
            let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
            assert!(write_then_fail(w.as_mut()).is_err());
        }
        assert!(
            names_in(dir.path()).is_empty(),
            "{:?}",
            names_in(dir.path())
        );
        // A write HDF5 refuses half-way (the dataset is made, its description cannot be
        // stored): the temporary goes at once and the writer takes nothing more.
        {
            let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
            let e = w
                .write_dataset("t_s", c.t.as_slice().into(), "s", "nul \0 inside")
                .unwrap_err();
            assert!(e.to_string().contains("results.h5"), "{e}");
            assert!(
                names_in(dir.path()).is_empty(),
                "{:?}",
                names_in(dir.path())
            );
            let e = w
                .write_dataset("u_s", c.t.as_slice().into(), "s", "")
                .unwrap_err();
            assert!(e.to_string().contains("earlier write failed"), "{e}");
            assert!(w.finish().is_err());
        }
        assert!(
            names_in(dir.path()).is_empty(),
            "{:?}",
            names_in(dir.path())
        );
        // Finished: only the final file, readable.
        let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
        write_case(w.as_mut(), &c);
        drop(w);
        assert_eq!(names_in(dir.path()), ["results.h5"]);
        check_round_trip(&path, BundleFormat::H5, &c);
        // An interrupted rewrite leaves the earlier file as it was.
        {
            let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
            w.write_dataset("t_s", c.t.as_slice().into(), "s", "other")
                .unwrap();
        }
        assert_eq!(names_in(dir.path()), ["results.h5"]);
        check_round_trip(&path, BundleFormat::H5, &c);
    }

    #[test]
    fn h5_errors() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("bad.h5");
        std::fs::write(&f, "not hdf5").unwrap();
        let msg = open_bundle(&f).unwrap_err().to_string();
        assert!(msg.contains("bad.h5"), "{msg}");
        let path = dir.path().join("d.h5");
        let mut w = create_bundle(&path, BundleFormat::H5).unwrap();
        let a = Array1::from_vec(vec![1i32]);
        w.write_dataset("a", (&a).into(), "", "").unwrap();
        assert!(w.write_dataset("a", (&a).into(), "", "").is_err());
        w.finish().unwrap();
        assert!(w.write_dataset("b", (&a).into(), "", "").is_err());
    }
}
