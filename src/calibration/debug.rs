//! `calibrate --debug-images DIR`: one PNG per view and camera showing what detection saw
//! and how the result fits it — every blob found (hollow markers ringed), each numbered
//! dot with its `(i, j)` index, the reprojection residual drawn ×100, or, for a refused
//! image, the reason in the header.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::Vector2;
use plotters::style::{RGBAColor, RGBColor};

use super::{CalibrationFile, ViewImages};
use crate::error::{Error, Result};
use crate::report::plot::{write_png, Align, Canvas, Font, VAlign};

/// Residual vectors are drawn this many times longer than they are.
pub(crate) const RESIDUAL_SCALE: f64 = 100.0;

/// What to draw over one image.
#[derive(Debug, Clone)]
pub(crate) struct Overlay {
    /// Every blob accepted as a dot, and whether it is hollow (a marker).
    pub blobs: Vec<(Vector2<f64>, bool)>,
    /// Numbered dots: `(i, j)` and centre, pixels.
    pub numbered: Vec<([i64; 2], Vector2<f64>)>,
    /// Why the image was refused, if it was.
    pub refused: Option<String>,
}

/// Write `DIR/<view stem>_cam<c>.png` for every view and camera.
pub(crate) fn write_all(
    dir: &Path,
    views: &[ViewImages],
    overlays: &[Vec<Overlay>],
    result: Option<&CalibrationFile>,
    labels: &[[i64; 2]],
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for (v, ov) in views.iter().zip(overlays) {
        let report = result.and_then(|r| r.views.iter().find(|x| x.file == v.name));
        let skipped = result.and_then(|r| {
            r.skipped
                .iter()
                .find(|s| s.starts_with(&format!("{}:", v.name)))
        });
        let stem = Path::new(&v.name)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| v.name.clone());
        for (c, (frame, o)) in v.frames.iter().zip(ov).enumerate() {
            let mut res: HashMap<[i64; 2], [f64; 2]> = HashMap::new();
            if let Some(r) = report {
                let ids: Vec<[i64; 2]> = match r.dots.get(c) {
                    Some(d) => d.clone(),
                    None => labels.to_vec(),
                };
                if let Some(rc) = r.residuals_px.get(c) {
                    for (ij, e) in ids.iter().zip(rc) {
                        res.insert(*ij, *e);
                    }
                }
            }
            let header = match (&o.refused, report, skipped) {
                (Some(why), _, _) => format!("{} cam{c}: REFUSED: {why}", v.name),
                (None, Some(r), _) => format!(
                    "{} cam{c}: {} dots numbered, RMS {:.4} px; residuals drawn x{RESIDUAL_SCALE:.0}",
                    v.name,
                    o.numbered.len(),
                    r.rms_px.get(c).copied().unwrap_or(f64::NAN)
                ),
                (None, None, Some(s)) => s.clone(),
                (None, None, None) => format!(
                    "{} cam{c}: {} dots numbered (no calibration result)",
                    v.name,
                    o.numbered.len()
                ),
            };
            let path = dir.join(format!("{stem}_cam{c}.png"));
            draw(&path, frame, o, &res, &header)?;
        }
    }
    Ok(())
}

fn draw(
    path: &Path,
    frame: &crate::io::Frame,
    o: &Overlay,
    res: &HashMap<[i64; 2], [f64; 2]>,
    header: &str,
) -> Result<()> {
    let (w, h) = (frame.width as u32, frame.height as u32);
    let maxv = f64::from(frame.max_level()).max(1.0);
    let mut buf: Vec<u8> = Vec::with_capacity(3 * frame.data.len());
    for &v in &frame.data {
        // Dimmed so the overlay stands out.
        let g = (60.0 + 150.0 * (v as f64 / maxv)).clamp(0.0, 255.0) as u8;
        buf.extend_from_slice(&[g, g, g]);
    }
    let canvas = Canvas::new(&mut buf, (w, h), path)?;
    let scale = (w.min(h) as f64 / 600.0).max(1.0);
    let small = Font {
        size: (9.0 * scale).round(),
        bold: false,
    };
    let big = Font {
        size: (13.0 * scale).round(),
        bold: true,
    };
    let yellow = RGBAColor(255, 200, 0, 1.0);
    let magenta = RGBAColor(230, 0, 230, 1.0);
    let green = RGBAColor(0, 200, 60, 1.0);
    let red = RGBAColor(255, 40, 40, 1.0);
    let ring = |c: Vector2<f64>, r: f64, col: RGBAColor| -> Result<()> {
        let pts: Vec<(f64, f64)> = (0..=32)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 32.0;
                (c.x + r * a.cos(), c.y + r * a.sin())
            })
            .collect();
        canvas.polyline(&pts, col, (scale.round() as u32).max(1))
    };
    for (c, hollow) in &o.blobs {
        if *hollow {
            ring(*c, 9.0 * scale, magenta)?;
        } else {
            ring(*c, 4.0 * scale, yellow)?;
        }
    }
    for (ij, c) in &o.numbered {
        canvas.disc(c.x, c.y, 1.5 * scale, green)?;
        canvas.text(
            &format!("{},{}", ij[0], ij[1]),
            c.x + 3.0 * scale,
            c.y - 3.0 * scale,
            small,
            Align::Left,
            VAlign::Bottom,
            RGBColor(0, 255, 255),
        )?;
        if let Some(e) = res.get(ij) {
            let tip = (c.x + RESIDUAL_SCALE * e[0], c.y + RESIDUAL_SCALE * e[1]);
            canvas.polyline(&[(c.x, c.y), tip], red, (2.0 * scale).round() as u32)?;
        }
    }
    let colour = if header.contains("REFUSED") || header.contains("skipped") {
        RGBColor(255, 80, 80)
    } else {
        RGBColor(255, 255, 255)
    };
    canvas.text(header, 8.0, 6.0, big, Align::Left, VAlign::Top, colour)?;
    drop(canvas);
    write_png(path, &buf, (w, h))
}
