//! Sub-pixel dot centres and their grid numbering.
//!
//! 1. **Segmentation** by a local threshold: a pixel belongs to a dot when it is darker than
//!    the mean of a surrounding window by more than a fraction of that window's standard
//!    deviation (Niblack-style; integral images make it O(1) per pixel). Bright-dot targets
//!    are inverted first. This survives vignetting and uneven light.
//! 2. **Connected components** (8-connected), filtered by area, by how well the second
//!    moments describe a filled ellipse, and by size relative to the median dot.
//! 3. **Centres**: intensity-weighted centroid over the dot's elliptical neighbourhood, with
//!    weights `w = clamp((B(x,y) − I) / (B(x,y) − D), 0, 1)`, where the background `B` is a
//!    plane fitted to a ring around the dot (uneven light) and `D` is the dot's own level.
//!    This is the centroid of the dot's image, which is *not* the image of the dot's centre
//!    under perspective; [`crate::calibration::bundle`] corrects that bias with the current
//!    camera and pose estimate (see [`centroid_bias_px`]).
//! 4. **Numbering**: the four grid corners are the sharpest vertices of the centres' convex
//!    hull; a homography from the ideal grid through them, refined on all dots, assigns each
//!    dot a `(row, col)`. The remaining symmetry of the grid (rotations, mirror) is fixed by
//!    the target's marker dots, found as dots larger than their neighbours; without markers,
//!    the numbering with positive handedness whose column axis is closest to the image x
//!    axis is chosen. So both cameras number the physical dots identically, whatever the
//!    in-plane rotation or mirroring of their images.
//!
//! ## References
//! - Niblack, W. (1986), *An Introduction to Digital Image Processing*, pp. 115–116 (local
//!   threshold).
//! - Heikkilä, J. (2000), "Geometric camera calibration using circular control points",
//!   IEEE TPAMI 22(10), 1066–1077, doi:10.1109/34.879788 (perspective bias of circle
//!   centroids and its correction).
//! - Andrew, A. M. (1979), "Another efficient algorithm for convex hulls in two dimensions",
//!   Information Processing Letters 9(5), 216–219 (monotone chain hull).

use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};

use crate::calibration::camera::{Camera, Pose};
use crate::calibration::target::Target;
use crate::error::{Error, Result};
use crate::io::Frame;

/// Dot detection settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectConfig {
    /// Side of the local-threshold window, pixels (odd); 0 chooses min(width, height)/5.
    pub window_px: usize,
    /// A pixel is "dot" when darker than the local mean by `k_std` local standard deviations.
    pub k_std: f64,
    /// Smallest dot area, pixels.
    pub min_area_px: usize,
    /// Largest allowed distance of a dot from its grid node after the homography fit, in
    /// grid pitches.
    pub max_node_offset: f64,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            window_px: 0,
            k_std: 0.3,
            min_area_px: 8,
            max_node_offset: 0.3,
        }
    }
}

impl DetectConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<()> {
        if self.window_px != 0 && self.window_px < 5 {
            return Err(Error::invalid(
                "detect.window_px",
                "must be 0 (auto) or >= 5",
            ));
        }
        if !(self.k_std >= 0.0 && self.k_std.is_finite()) {
            return Err(Error::invalid("detect.k_std", "must be >= 0"));
        }
        if !(self.max_node_offset > 0.0 && self.max_node_offset < 0.5) {
            return Err(Error::invalid(
                "detect.max_node_offset",
                "must be in (0, 0.5)",
            ));
        }
        Ok(())
    }
}

/// One detected dot (before numbering).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dot {
    /// Sub-pixel centroid, pixels.
    pub centre_px: Vector2<f64>,
    /// Area of the thresholded component, pixels.
    pub area_px: f64,
}

/// A numbered grid in one image.
#[derive(Debug, Clone, PartialEq)]
pub struct GridDetection {
    /// Dot centres (centroids), pixels, in the target's row-major order.
    pub centres_px: Vec<Vector2<f64>>,
    /// Whether the image shows the grid mirrored (negative handedness).
    pub mirrored: bool,
}

/// Find all dot-like blobs with sub-pixel centres.
pub fn detect_dots(frame: &Frame, dark_dots: bool, cfg: &DetectConfig) -> Result<Vec<Dot>> {
    Ok(detect_blobs(frame, dark_dots, cfg, false)?
        .into_iter()
        .map(|b| b.dot)
        .collect())
}

/// One blob of [`detect_blobs`]: a dot, and whether it has a hole (a hollow marker).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Centre and area (hole included).
    pub dot: Dot,
    /// The thresholded blob encloses a hole of at least [`MIN_HOLE_FRACTION`] of its area.
    pub hollow: bool,
}

/// A blob counts as hollow (a ring marker) when its enclosed hole holds at least this
/// fraction of its filled area: a (⅓-diameter) donut hole is 11 %, while noise or JPEG
/// blocking leaves at most a pixel or two inside a solid dot.
pub const MIN_HOLE_FRACTION: f64 = 0.04;

/// Find dot-like blobs (filled or ring-shaped) with sub-pixel centres. A ring's centre is
/// that of the disc it bounds (its hole counts as dot). With `strict_edges`, a blob whose
/// centroid window reaches past the image edge is dropped too (a dot cut by the edge would
/// have a biased centroid); always, a blob touching the edge is dropped.
pub fn detect_blobs(
    frame: &Frame,
    dark_dots: bool,
    cfg: &DetectConfig,
    strict_edges: bool,
) -> Result<Vec<Blob>> {
    cfg.validate()?;
    let (w, h) = (frame.width, frame.height);
    if w < 8 || h < 8 || frame.data.len() != w * h {
        return Err(Error::invalid("image", "too small or inconsistent size"));
    }
    let maxv = frame.max_level() as f64;
    let img: Vec<f64> = frame
        .data
        .iter()
        .map(|&v| if dark_dots { v as f64 } else { maxv - v as f64 })
        .collect();
    // Integral images of I and I².
    let (iw, ih) = (w + 1, h + 1);
    let mut s1 = vec![0.0f64; iw * ih];
    let mut s2 = vec![0.0f64; iw * ih];
    for y in 0..h {
        let (mut r1, mut r2) = (0.0, 0.0);
        for x in 0..w {
            let v = img[y * w + x];
            r1 += v;
            r2 += v * v;
            s1[(y + 1) * iw + x + 1] = s1[y * iw + x + 1] + r1;
            s2[(y + 1) * iw + x + 1] = s2[y * iw + x + 1] + r2;
        }
    }
    let win = if cfg.window_px == 0 {
        (w.min(h) / 5).max(15) | 1
    } else {
        cfg.window_px | 1
    };
    let half = win / 2;
    // Noise floor of the threshold: a few percent of the image's grey range.
    let mut sorted: Vec<f64> = img.iter().step_by(7).copied().collect();
    sorted.sort_by(f64::total_cmp);
    let lo = sorted[sorted.len() / 100];
    let hi = sorted[sorted.len() * 99 / 100];
    let floor = 0.05 * (hi - lo);
    let mut mask = vec![false; w * h];
    for y in 0..h {
        let y0 = y.saturating_sub(half);
        let y1 = (y + half + 1).min(h);
        for x in 0..w {
            let x0 = x.saturating_sub(half);
            let x1 = (x + half + 1).min(w);
            let n = ((y1 - y0) * (x1 - x0)) as f64;
            let a = s1[y1 * iw + x1] - s1[y0 * iw + x1] - s1[y1 * iw + x0] + s1[y0 * iw + x0];
            let b = s2[y1 * iw + x1] - s2[y0 * iw + x1] - s2[y1 * iw + x0] + s2[y0 * iw + x0];
            let m = a / n;
            let sd = (b / n - m * m).max(0.0).sqrt();
            mask[y * w + x] = img[y * w + x] < m - (cfg.k_std * sd).max(floor);
        }
    }
    // Connected components, 8-connected, with moments (holes filled).
    let mut seen = vec![false; w * h];
    let mut stack = Vec::new();
    let mut members = Vec::new();
    let mut blobs = Vec::new();
    for start in 0..w * h {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        members.clear();
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (w, 0, h, 0);
        while let Some(p) = stack.pop() {
            let (x, y) = (p % w, p / w);
            members.push(p);
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let q = ny as usize * w + nx as usize;
                    if mask[q] && !seen[q] {
                        seen[q] = true;
                        stack.push(q);
                    }
                }
            }
        }
        if members.len() < cfg.min_area_px
            || xmin == 0
            || ymin == 0
            || xmax + 1 >= w
            || ymax + 1 >= h
        {
            continue;
        }
        // Holes: pixels of the bounding box not reachable from its border without
        // crossing the blob (4-connected background, the dual of the 8-connected blob).
        let (bw, bh) = (xmax - xmin + 3, ymax - ymin + 3);
        let mut local = vec![0u8; bw * bh]; // 1 = blob, 2 = outside
        for &p in &members {
            local[(p / w - ymin + 1) * bw + (p % w - xmin + 1)] = 1;
        }
        let mut st = vec![0usize];
        local[0] = 2;
        while let Some(q) = st.pop() {
            let (x, y) = (q % bw, q / bw);
            let mut visit = |nq: usize, st: &mut Vec<usize>| {
                if local[nq] == 0 {
                    local[nq] = 2;
                    st.push(nq);
                }
            };
            if x > 0 {
                visit(q - 1, &mut st);
            }
            if x + 1 < bw {
                visit(q + 1, &mut st);
            }
            if y > 0 {
                visit(q - bw, &mut st);
            }
            if y + 1 < bh {
                visit(q + bw, &mut st);
            }
        }
        let mut hole = Vec::new();
        for (q, &l) in local.iter().enumerate() {
            if l == 0 {
                hole.push((q / bw + ymin - 1) * w + (q % bw + xmin - 1));
            }
        }
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for &p in members.iter().chain(&hole) {
            let (xf, yf) = ((p % w) as f64, (p / w) as f64);
            n += 1.0;
            sx += xf;
            sy += yf;
            sxx += xf * xf;
            syy += yf * yf;
            sxy += xf * yf;
        }
        let hollow = hole.len() >= 3 && hole.len() as f64 >= MIN_HOLE_FRACTION * n;
        let (mx, my) = (sx / n, sy / n);
        // Second moments of a pixel grid include the pixel's own 1/12 variance.
        let cxx = sxx / n - mx * mx + 1.0 / 12.0;
        let cyy = syy / n - my * my + 1.0 / 12.0;
        let cxy = sxy / n - mx * my;
        let det = cxx * cyy - cxy * cxy;
        if det <= 0.0 {
            continue;
        }
        // A filled ellipse has area 4π sqrt(det Σ).
        let fill = n / (4.0 * std::f64::consts::PI * det.sqrt());
        let tr = cxx + cyy;
        let disc = ((cxx - cyy).powi(2) + 4.0 * cxy * cxy).sqrt();
        let aspect = ((tr + disc) / (tr - disc).max(1e-12)).sqrt();
        if !(0.7..=1.3).contains(&fill) || aspect > 4.0 {
            continue;
        }
        blobs.push((
            n,
            Vector2::new(mx, my),
            Matrix3::new(cxx, cxy, 0.0, cxy, cyy, 0.0, 0.0, 0.0, 1.0),
            if hollow { hole } else { Vec::new() },
        ));
    }
    if blobs.is_empty() {
        return Ok(Vec::new());
    }
    let mut areas: Vec<f64> = blobs.iter().map(|b| b.0).collect();
    areas.sort_by(f64::total_cmp);
    let med = areas[areas.len() / 2];
    let mut dots = Vec::new();
    for (n, c, cov, hole) in blobs {
        if n < 0.3 * med || n > 4.0 * med {
            continue;
        }
        if let Some(centre) = weighted_centroid(&img, w, h, c, &cov, &hole, strict_edges) {
            dots.push(Blob {
                dot: Dot {
                    centre_px: centre,
                    area_px: n,
                },
                hollow: !hole.is_empty(),
            });
        }
    }
    Ok(dots)
}

/// Intensity-weighted centroid of a dark dot around `c` with thresholded moments `cov`.
fn weighted_centroid(
    img: &[f64],
    w: usize,
    h: usize,
    c: Vector2<f64>,
    cov: &Matrix3<f64>,
    hole: &[usize],
    strict_edges: bool,
) -> Option<Vector2<f64>> {
    let (cxx, cxy, cyy) = (cov[(0, 0)], cov[(0, 1)], cov[(1, 1)]);
    let det = cxx * cyy - cxy * cxy;
    let (ixx, ixy, iyy) = (cyy / det, -cxy / det, cxx / det);
    // Mahalanobis radius: the uniform ellipse's edge is at d = 2.
    const INNER: f64 = 1.0;
    const REACH: f64 = 3.2;
    const RING_IN: f64 = 2.7;
    const RING_OUT: f64 = 3.7;
    // Weights within this many background-noise sigmas of 0 or 1 are clipped.
    const NOISE_FLOOR_SIGMAS: f64 = 3.0;
    let ext = RING_OUT / 2.0 * 2.0 * (cxx.max(cyy)).sqrt() + 2.0;
    if strict_edges {
        let reach = REACH * (cxx.max(cyy)).sqrt() + 1.0;
        if c.x - reach < 0.0
            || c.y - reach < 0.0
            || c.x + reach > (w - 1) as f64
            || c.y + reach > (h - 1) as f64
        {
            return None;
        }
    }
    let in_hole = |x: usize, y: usize| hole.binary_search(&(y * w + x)).is_ok();
    let x0 = (c.x - ext).floor().max(0.0) as usize;
    let x1 = ((c.x + ext).ceil() as usize).min(w - 1);
    let y0 = (c.y - ext).floor().max(0.0) as usize;
    let y1 = ((c.y + ext).ceil() as usize).min(h - 1);
    let d2 = |x: usize, y: usize| {
        let (dx, dy) = (x as f64 - c.x, y as f64 - c.y);
        ixx * dx * dx + 2.0 * ixy * dx * dy + iyy * dy * dy
    };
    // Plane fit to the ring: B = a + b dx + c dy.
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    let (mut dsum, mut dn) = (0.0, 0.0);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = d2(x, y).sqrt();
            let v = img[y * w + x];
            if (RING_IN..RING_OUT).contains(&d) {
                let a = Vector3::new(1.0, x as f64 - c.x, y as f64 - c.y);
                ata += a * a.transpose();
                atb += a * v;
            } else if d < INNER && !in_hole(x, y) {
                dsum += v;
                dn += 1.0;
            }
        }
    }
    let bg = ata.try_inverse()? * atb;
    if dn < 1.0 {
        return None;
    }
    let dot = dsum / dn;
    // Noise of the background from the plane fit's residuals: weights below a noise floor
    // are clipped, so background pixels add no noise to the centroid (the clipping is
    // symmetric, which keeps a symmetric dot's centroid unbiased).
    let (mut rs, mut rn) = (0.0f64, 0.0f64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if (RING_IN..RING_OUT).contains(&d2(x, y).sqrt()) {
                let r = img[y * w + x] - (bg.x + bg.y * (x as f64 - c.x) + bg.z * (y as f64 - c.y));
                rs += r * r;
                rn += 1.0;
            }
        }
    }
    let noise = (rs / rn.max(1.0)).sqrt();
    let (mut sw, mut swx, mut swy) = (0.0, 0.0, 0.0);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if d2(x, y).sqrt() >= REACH {
                continue;
            }
            let (dx, dy) = (x as f64 - c.x, y as f64 - c.y);
            let b = bg.x + bg.y * dx + bg.z * dy;
            if b - dot <= 0.0 {
                return None;
            }
            let floor = (NOISE_FLOOR_SIGMAS * noise / (b - dot)).min(0.3);
            let frac = (b - img[y * w + x]) / (b - dot);
            // A ring's hole counts as dot: the centre is that of the disc it bounds.
            let wgt = if in_hole(x, y) {
                1.0
            } else {
                ((frac - floor) / (1.0 - 2.0 * floor)).clamp(0.0, 1.0)
            };
            sw += wgt;
            swx += wgt * dx;
            swy += wgt * dy;
        }
    }
    if sw <= 0.0 {
        return None;
    }
    Some(c + Vector2::new(swx / sw, swy / sw))
}

/// Detect the target's grid in one image and number its dots.
///
/// Fails with [`Error::Invalid`] (what = "grid") when the grid is incomplete or ambiguous;
/// the caller names the file and skips the view.
pub fn detect_grid(frame: &Frame, target: &Target, cfg: &DetectConfig) -> Result<GridDetection> {
    let dots = detect_dots(frame, target.dark_dots, cfg)?;
    order_grid(&dots, target, cfg)
}

/// Number detected dots on the target grid (see the module docs).
pub fn order_grid(dots: &[Dot], target: &Target, cfg: &DetectConfig) -> Result<GridDetection> {
    let n = target.len();
    let cleaned;
    let dots = if dots.len() > n {
        cleaned = drop_isolated(dots);
        &cleaned[..]
    } else {
        dots
    };
    if dots.len() != n {
        return Err(Error::invalid(
            "grid",
            format!(
                "found {} dots, expected {} ({}×{}); grid incomplete or cluttered",
                dots.len(),
                n,
                target.rows,
                target.cols
            ),
        ));
    }
    let pts: Vec<Vector2<f64>> = dots.iter().map(|d| d.centre_px).collect();
    let hull = convex_hull(&pts);
    if hull.len() < 4 {
        return Err(Error::invalid("grid", "dots are collinear"));
    }
    // Exterior angle at each hull vertex; the four largest are the grid corners.
    let m = hull.len();
    let mut angles: Vec<(f64, usize)> = (0..m)
        .map(|i| {
            let a = pts[hull[(i + m - 1) % m]];
            let b = pts[hull[i]];
            let c = pts[hull[(i + 1) % m]];
            let u = (b - a).normalize();
            let v = (c - b).normalize();
            (u.perp(&v).atan2(u.dot(&v)).abs(), i)
        })
        .collect();
    angles.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut corner_pos: Vec<usize> = angles.iter().take(4).map(|a| a.1).collect();
    corner_pos.sort_unstable();
    let corners: Vec<usize> = corner_pos.iter().map(|&i| hull[i]).collect();
    let (rows, cols) = (target.rows, target.cols);
    let ideal = [
        Vector2::new(0.0, 0.0),
        Vector2::new(cols as f64 - 1.0, 0.0),
        Vector2::new(cols as f64 - 1.0, rows as f64 - 1.0),
        Vector2::new(0.0, rows as f64 - 1.0),
    ];
    let mut assignment = None;
    for start in 0..2 {
        let src: Vec<Vector2<f64>> = (0..4).map(|k| pts[corners[(start + k) % 4]]).collect();
        let Some(mut hmat) = homography(&src, &ideal) else {
            continue;
        };
        for _ in 0..4 {
            match assign(&pts, &hmat, rows, cols, cfg.max_node_offset) {
                Some(a) => {
                    let src: Vec<Vector2<f64>> = a.iter().map(|&i| pts[i]).collect();
                    let dst: Vec<Vector2<f64>> = (0..n)
                        .map(|k| Vector2::new((k % cols) as f64, (k / cols) as f64))
                        .collect();
                    let Some(h2) = homography(&src, &dst) else {
                        break;
                    };
                    let again = assign(&pts, &h2, rows, cols, cfg.max_node_offset);
                    if again.as_ref() == Some(&a) {
                        assignment = Some(a);
                        break;
                    }
                    hmat = h2;
                }
                None => {
                    // Refine on the corners' neighbourhood failed: no consistent numbering.
                    break;
                }
            }
        }
        if assignment.is_some() {
            break;
        }
    }
    let Some(prov) = assignment else {
        return Err(Error::invalid(
            "grid",
            "dots do not form a consistent grid (ambiguous numbering)",
        ));
    };
    // Fix the residual symmetry.
    let syms = target.symmetries();
    let chosen: Vec<usize> = if target.markers.is_empty() {
        // Positive handedness, column axis closest to the image x axis.
        let mut best: Option<(f64, &Vec<usize>)> = None;
        for s in &syms {
            // physical node s[i] is provisional node i  →  invert.
            let mut inv = vec![0; n];
            for (i, &si) in s.iter().enumerate() {
                inv[si] = i;
            }
            let p = |node: usize| pts[prov[inv[node]]];
            let ucol = p(cols - 1) - p(0);
            let urow = p((rows - 1) * cols) - p(0);
            if ucol.perp(&urow) <= 0.0 {
                continue;
            }
            let ang = ucol.y.atan2(ucol.x).abs();
            if best.is_none_or(|b| ang < b.0) {
                best = Some((ang, s));
            }
        }
        let Some((_, s)) = best else {
            return Err(Error::invalid("grid", "degenerate grid orientation"));
        };
        s.clone()
    } else {
        let areas: Vec<f64> = prov.iter().map(|&i| dots[i].area_px).collect();
        let ratio = target.marker_diameter.unwrap_or(target.dot_diameter) / target.dot_diameter;
        let thresh = (1.0 + ratio * ratio) / 2.0;
        let detected: Vec<bool> = (0..n)
            .map(|i| {
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                let mut nb: Vec<f64> = Vec::with_capacity(8);
                for dr in -1..=1 {
                    for dc in -1..=1 {
                        let (rr, cc) = (r + dr, c + dc);
                        if (dr, dc) != (0, 0)
                            && rr >= 0
                            && cc >= 0
                            && rr < rows as i64
                            && cc < cols as i64
                        {
                            nb.push(areas[rr as usize * cols + cc as usize]);
                        }
                    }
                }
                nb.sort_by(f64::total_cmp);
                areas[i] > thresh * nb[nb.len() / 2]
            })
            .collect();
        let phys = target.marker_set();
        let matches: Vec<&Vec<usize>> = syms
            .iter()
            .filter(|s| (0..n).all(|i| phys[s[i]] == detected[i]))
            .collect();
        if matches.len() != 1 {
            return Err(Error::invalid(
                "grid",
                format!(
                    "marker dots not recognised ({} larger dots found, {} expected)",
                    detected.iter().filter(|&&d| d).count(),
                    target.markers.len()
                ),
            ));
        }
        matches[0].clone()
    };
    let mut centres = vec![Vector2::zeros(); n];
    for (i, &si) in chosen.iter().enumerate() {
        centres[si] = pts[prov[i]];
    }
    let ucol = centres[cols - 1] - centres[0];
    let urow = centres[(rows - 1) * cols] - centres[0];
    Ok(GridDetection {
        centres_px: centres,
        mirrored: ucol.perp(&urow) < 0.0,
    })
}

/// Dots of a hollow-marker target numbered in one image (see [`detect_hollow`]).
#[derive(Debug, Clone, PartialEq)]
pub struct HollowGrid {
    /// `(i, j)` index of each numbered dot, counted from the origin marker.
    pub indices: Vec<[i64; 2]>,
    /// Centre of each numbered dot, pixels (same order as `indices`).
    pub centres_px: Vec<Vector2<f64>>,
    /// Whether the image shows the grid mirrored (negative handedness).
    pub mirrored: bool,
}

/// What [`detect_hollow`] saw in one image, kept for debug images: every blob, and the
/// numbering or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub struct HollowDetection {
    /// Every blob accepted as a dot (whole, not touching the image edge).
    pub blobs: Vec<Blob>,
    /// The numbered grid, or why the view is refused.
    pub grid: std::result::Result<HollowGrid, String>,
}

/// Detect and number the dots of a hollow-marker target (the grid may run off every edge).
///
/// The three ring blobs are the markers. Indices spread from a marker to its 4-neighbours
/// and on: each neighbour's position is predicted by an affine map fitted to the dots
/// already numbered within two pitches (so perspective and distortion, which vary slowly
/// across the grid, are followed), and the nearest blob within `max_node_offset` pitches of
/// the prediction takes the index. The lattice indices of the three markers then tell the
/// origin (the L's corner) and which lattice axis is +x (`x_marker_offset` pitches away) and
/// which +y, with their signs.
pub fn detect_hollow(
    frame: &Frame,
    target: &Target,
    cfg: &DetectConfig,
) -> Result<HollowDetection> {
    let blobs = detect_blobs(frame, target.dark_dots, cfg, true)?;
    let grid = number_hollow(&blobs, target, cfg);
    Ok(HollowDetection { blobs, grid })
}

/// Number blobs on a hollow-marker target (see [`detect_hollow`]).
pub fn number_hollow(
    blobs: &[Blob],
    target: &Target,
    cfg: &DetectConfig,
) -> std::result::Result<HollowGrid, String> {
    let markers: Vec<usize> = (0..blobs.len()).filter(|&i| blobs[i].hollow).collect();
    if markers.len() != 3 {
        return Err(format!(
            "found {} hollow marker(s) among {} dots, need the 3 that fix the origin and axes \
             (is the whole L of markers in view?)",
            markers.len(),
            blobs.len()
        ));
    }
    let pts: Vec<Vector2<f64>> = blobs.iter().map(|b| b.dot.centre_px).collect();
    let lattice = propagate(&pts, markers[0], cfg.max_node_offset)?;
    let lat = |k: usize| {
        lattice[k]
            .ok_or_else(|| "a hollow marker is not connected to the grid of the others".to_string())
    };
    let ml = [lat(markers[0])?, lat(markers[1])?, lat(markers[2])?];
    let (xo, yo) = target.marker_offsets();
    // The origin: its offsets to the other two lie on the two lattice axes, with lengths
    // x_marker_offset and y_marker_offset.
    let mut found = None;
    for o in 0..3 {
        for (a, b) in [((o + 1) % 3, (o + 2) % 3), ((o + 2) % 3, (o + 1) % 3)] {
            let da = [ml[a][0] - ml[o][0], ml[a][1] - ml[o][1]];
            let db = [ml[b][0] - ml[o][0], ml[b][1] - ml[o][1]];
            // a is the +x marker, b the +y marker; axis 0 or 1 of the lattice.
            for ax in 0..2 {
                let ay = 1 - ax;
                if da[ay] == 0 && da[ax].abs() == xo && db[ax] == 0 && db[ay].abs() == yo {
                    found = Some((o, ax, da[ax].signum(), db[ay].signum()));
                }
            }
        }
    }
    let Some((o, ax, sx, sy)) = found else {
        return Err(format!(
            "the 3 hollow markers sit at lattice offsets {:?} from one another, not in an L of \
             {xo} × {yo} pitches (x_marker_offset × y_marker_offset)",
            [
                [ml[1][0] - ml[0][0], ml[1][1] - ml[0][1]],
                [ml[2][0] - ml[0][0], ml[2][1] - ml[0][1]]
            ]
        ));
    };
    let origin = ml[o];
    let mut indices = Vec::new();
    let mut centres = Vec::new();
    for (k, l) in lattice.iter().enumerate() {
        if let Some(l) = l {
            let d = [l[0] - origin[0], l[1] - origin[1]];
            indices.push([d[ax] * sx, d[1 - ax] * sy]);
            centres.push(pts[k]);
        }
    }
    // Handedness from the local steps at the origin.
    let at = |ij: [i64; 2]| indices.iter().position(|&q| q == ij).map(|k| centres[k]);
    let p0 = centres[indices.iter().position(|&q| q == [0, 0]).unwrap_or(0)];
    let mirrored = match (at([xo, 0]), at([0, yo])) {
        (Some(px), Some(py)) => (px - p0).perp(&(py - p0)) < 0.0,
        _ => false,
    };
    Ok(HollowGrid {
        indices,
        centres_px: centres,
        mirrored,
    })
}

/// Lattice indices of the points connected to `seed` (see [`detect_hollow`]); `None` for
/// points not reached.
fn propagate(
    pts: &[Vector2<f64>],
    seed: usize,
    tol: f64,
) -> std::result::Result<Vec<Option<[i64; 2]>>, String> {
    use std::collections::{HashMap, VecDeque};
    let n = pts.len();
    if n < 5 {
        return Err(format!("only {n} dots found"));
    }
    // Initial lattice steps: the seed's nearest neighbour, and the nearest one roughly
    // perpendicular to it.
    let mut near: Vec<(f64, usize)> = (0..n)
        .filter(|&k| k != seed)
        .map(|k| ((pts[k] - pts[seed]).norm(), k))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let u = pts[near[0].1] - pts[seed];
    let v = near
        .iter()
        .skip(1)
        .take(8)
        .map(|&(d, k)| (d, pts[k] - pts[seed]))
        .find(|(d, q)| {
            let c = (u.dot(q) / (u.norm() * d)).abs();
            c < 0.5 && *d < 2.0 * u.norm()
        })
        .map(|(_, q)| q)
        .ok_or_else(|| "no lattice of dots around the first marker".to_string())?;
    let mut lat: Vec<Option<[i64; 2]>> = vec![None; n];
    let mut node: HashMap<[i64; 2], usize> = HashMap::new();
    lat[seed] = Some([0, 0]);
    node.insert([0, 0], seed);
    let mut queue = VecDeque::from([seed]);
    while let Some(k) = queue.pop_front() {
        let Some(l) = lat[k] else { continue };
        // Local affine map lattice → image from numbered nodes within two pitches.
        let mut near_nodes = Vec::new();
        for da in -2..=2i64 {
            for db in -2..=2i64 {
                if let Some(&q) = node.get(&[l[0] + da, l[1] + db]) {
                    near_nodes.push((da as f64, db as f64, pts[q]));
                }
            }
        }
        let affine = local_affine(&near_nodes);
        for step in [[1i64, 0], [-1, 0], [0, 1], [0, -1]] {
            let t = [l[0] + step[0], l[1] + step[1]];
            if node.contains_key(&t) {
                continue;
            }
            let (pred, pitch) = match &affine {
                Some((a, ex, ey)) => (
                    a + ex * step[0] as f64 + ey * step[1] as f64,
                    if step[0] != 0 { ex.norm() } else { ey.norm() },
                ),
                None => {
                    let d = u * step[0] as f64 + v * step[1] as f64;
                    (pts[k] + d, d.norm())
                }
            };
            let mut best: Option<(f64, usize)> = None;
            for (q, p) in pts.iter().enumerate() {
                let d = (p - pred).norm();
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, q));
                }
            }
            if let Some((d, q)) = best {
                if d < tol * pitch && lat[q].is_none() {
                    lat[q] = Some(t);
                    node.insert(t, q);
                    queue.push_back(q);
                }
            }
        }
    }
    Ok(lat)
}

/// Least-squares affine map from lattice offsets `(da, db)` to image points: the image of
/// offset 0 and the two steps; `None` with fewer than 3 non-collinear nodes.
#[allow(clippy::type_complexity)]
fn local_affine(
    nodes: &[(f64, f64, Vector2<f64>)],
) -> Option<(Vector2<f64>, Vector2<f64>, Vector2<f64>)> {
    if nodes.len() < 3 {
        return None;
    }
    let mut ata = Matrix3::<f64>::zeros();
    let mut atx = Vector3::<f64>::zeros();
    let mut aty = Vector3::<f64>::zeros();
    for &(a, b, p) in nodes {
        let r = Vector3::new(1.0, a, b);
        ata += r * r.transpose();
        atx += r * p.x;
        aty += r * p.y;
    }
    if ata.determinant().abs() < 1e-9 {
        return None;
    }
    let inv = ata.try_inverse()?;
    let cx = inv * atx;
    let cy = inv * aty;
    Some((
        Vector2::new(cx.x, cy.x),
        Vector2::new(cx.y, cy.y),
        Vector2::new(cx.z, cy.z),
    ))
}

/// Remove blobs that are not part of a regular arrangement: a grid dot's second-nearest
/// neighbour is about one pitch away, clutter's is much farther (repeated until stable).
fn drop_isolated(dots: &[Dot]) -> Vec<Dot> {
    let mut cur = dots.to_vec();
    loop {
        if cur.len() < 3 {
            return cur;
        }
        let d2: Vec<f64> = cur
            .iter()
            .map(|a| {
                let mut d: Vec<f64> = cur
                    .iter()
                    .map(|b| (a.centre_px - b.centre_px).norm())
                    .collect();
                d.sort_by(f64::total_cmp);
                d[2]
            })
            .collect();
        let mut sorted = d2.clone();
        sorted.sort_by(f64::total_cmp);
        let med = sorted[sorted.len() / 2];
        let next: Vec<Dot> = cur
            .iter()
            .zip(&d2)
            .filter(|(_, &d)| d < 1.5 * med)
            .map(|(a, _)| *a)
            .collect();
        if next.len() == cur.len() {
            return cur;
        }
        cur = next;
    }
}

/// Assign each point to a grid node through `h` (image → grid); `None` unless every node
/// receives exactly one point within `tol` pitches.
fn assign(
    pts: &[Vector2<f64>],
    h: &Matrix3<f64>,
    rows: usize,
    cols: usize,
    tol: f64,
) -> Option<Vec<usize>> {
    let mut out = vec![usize::MAX; rows * cols];
    for (i, p) in pts.iter().enumerate() {
        let q = h * Vector3::new(p.x, p.y, 1.0);
        if q.z.abs() < 1e-300 {
            return None;
        }
        let (gx, gy) = (q.x / q.z, q.y / q.z);
        let (c, r) = (gx.round(), gy.round());
        if (gx - c).abs() > tol || (gy - r).abs() > tol || c < 0.0 || r < 0.0 {
            return None;
        }
        let (c, r) = (c as usize, r as usize);
        if c >= cols || r >= rows || out[r * cols + c] != usize::MAX {
            return None;
        }
        out[r * cols + c] = i;
    }
    Some(out)
}

/// Normalised DLT homography mapping `src` to `dst` (at least 4 pairs).
///
/// Hartley, R. & Zisserman, A. (2004), *Multiple View Geometry*, 2nd ed., Alg. 4.2.
pub fn homography(src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = src.len();
    if n < 4 || dst.len() != n {
        return None;
    }
    let norm = |p: &[Vector2<f64>]| {
        let c = p.iter().sum::<Vector2<f64>>() / n as f64;
        let d = p.iter().map(|q| (q - c).norm()).sum::<f64>() / n as f64;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
    };
    let ts = norm(src);
    let td = norm(dst);
    let rows = 2 * n.max(5);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for i in 0..n {
        let p = ts * Vector3::new(src[i].x, src[i].y, 1.0);
        let q = td * Vector3::new(dst[i].x, dst[i].y, 1.0);
        let (x, y) = (p.x / p.z, p.y / p.z);
        let (u, v) = (q.x / q.z, q.y / q.z);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for k in 0..9 {
            a[(2 * i, k)] = r0[k];
            a[(2 * i + 1, k)] = r1[k];
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let (imin, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let hv = vt.row(imin);
    let hn = Matrix3::new(
        hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], hv[8],
    );
    let h = td.try_inverse()? * hn * ts;
    let s = h[(2, 2)];
    if !s.is_finite() || s.abs() < 1e-300 {
        return Some(h / h.norm());
    }
    Some(h / s)
}

/// Convex hull (monotone chain), indices in order, collinear points dropped.
fn convex_hull(p: &[Vector2<f64>]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by(|&a, &b| p[a].x.total_cmp(&p[b].x).then(p[a].y.total_cmp(&p[b].y)));
    let cross = |o: usize, a: usize, b: usize| (p[a] - p[o]).perp(&(p[b] - p[o]));
    let mut lower: Vec<usize> = Vec::new();
    for &i in &idx {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], i) <= 0.0 {
            lower.pop();
        }
        lower.push(i);
    }
    let mut upper: Vec<usize> = Vec::new();
    for &i in idx.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], i) <= 0.0 {
            upper.pop();
        }
        upper.push(i);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Perspective (and distortion) bias of a circle's image centroid: the centroid of the
/// image of the circle of `radius_m` centred at `centre` (target frame) minus the image of
/// its centre, pixels. The circle's outline is projected as a 96-gon through the full
/// camera model and its area centroid taken (Heikkilä 2000, §3 gives the closed form for
/// the distortion-free case).
pub fn centroid_bias_px(
    camera: &Camera,
    pose: &Pose,
    centre: &Vector3<f64>,
    radius_m: f64,
) -> Option<Vector2<f64>> {
    const N: usize = 96;
    let c = camera.project(&pose.apply(centre))?;
    let mut poly = Vec::with_capacity(N);
    for k in 0..N {
        let a = k as f64 * std::f64::consts::TAU / N as f64;
        let p = centre + Vector3::new(radius_m * a.cos(), radius_m * a.sin(), 0.0);
        poly.push(camera.project(&pose.apply(&p))? - c);
    }
    let (mut a2, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for k in 0..N {
        let p = poly[k];
        let q = poly[(k + 1) % N];
        let cr = p.perp(&q);
        a2 += cr;
        sx += (p.x + q.x) * cr;
        sy += (p.y + q.y) * cr;
    }
    if a2.abs() < 1e-300 {
        return None;
    }
    Some(Vector2::new(sx / (3.0 * a2), sy / (3.0 * a2)))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use nalgebra::Rotation2;

    fn target(markers: bool) -> Target {
        Target {
            rows: 9,
            cols: 9,
            spacing: 0.002,
            dot_diameter: 0.001,
            dark_dots: true,
            marker_diameter: markers.then_some(0.0014),
            markers: if markers {
                vec![[3, 3], [3, 5], [6, 3]]
            } else {
                vec![]
            },
            ..Default::default()
        }
    }

    /// Synthetic dot list: grid rotated by `deg`, optionally mirrored, shuffled.
    fn dots(t: &Target, deg: f64, mirror: bool) -> Vec<Dot> {
        let r = Rotation2::new(deg.to_radians());
        let mut out: Vec<Dot> = (0..t.len())
            .map(|i| {
                let (row, col) = ((i / t.cols) as f64, (i % t.cols) as f64);
                let mut p = Vector2::new(col - 4.0, row - 4.0) * 20.0;
                if mirror {
                    p.x = -p.x;
                }
                let area = if t.marker_set()[i] { 200.0 } else { 100.0 };
                Dot {
                    centre_px: r * p + Vector2::new(300.0, 300.0),
                    area_px: area,
                }
            })
            .collect();
        out.reverse();
        out.swap(3, 50);
        out
    }

    #[test]
    fn numbering_survives_rotation_and_mirror() {
        let t = target(true);
        let cfg = DetectConfig::default();
        for &deg in &[0.0, 37.0, 90.0, 181.0, -100.0] {
            for &mirror in &[false, true] {
                let g = order_grid(&dots(&t, deg, mirror), &t, &cfg).unwrap();
                assert_eq!(g.mirrored, mirror);
                // Dot (0,0) → (0,1) must be the physical +x step, rotated by deg (mirrored: −x).
                let step = g.centres_px[1] - g.centres_px[0];
                let sign = if mirror { -1.0 } else { 1.0 };
                let r = Rotation2::new(deg.to_radians());
                let expect = r * Vector2::new(20.0 * sign, 0.0);
                assert!(
                    (step - expect).norm() < 1e-9,
                    "deg {deg} mirror {mirror}: {step:?} vs {expect:?}"
                );
                let down = g.centres_px[9] - g.centres_px[0];
                assert!((down - r * Vector2::new(0.0, 20.0)).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn isolated_clutter_is_ignored() {
        let t = target(true);
        let mut d = dots(&t, 25.0, false);
        for p in [(20.0, 20.0), (580.0, 40.0), (300.0, 590.0)] {
            d.push(Dot {
                centre_px: Vector2::new(p.0, p.1),
                area_px: 100.0,
            });
        }
        let g = order_grid(&d, &t, &DetectConfig::default()).unwrap();
        let step = g.centres_px[1] - g.centres_px[0];
        assert!(
            (step - Rotation2::new(25f64.to_radians()) * Vector2::new(20.0, 0.0)).norm() < 1e-9
        );
    }

    #[test]
    fn rectangular_grid_without_markers() {
        let t = Target {
            rows: 5,
            cols: 7,
            ..target(false)
        };
        let mut d: Vec<Dot> = (0..35)
            .map(|i| Dot {
                centre_px: Vector2::new(
                    100.0 + 20.0 * (i % 7) as f64,
                    80.0 + 20.0 * (i / 7) as f64,
                ),
                area_px: 50.0,
            })
            .collect();
        d.reverse();
        let g = order_grid(&d, &t, &DetectConfig::default()).unwrap();
        assert_eq!(g.centres_px[0], Vector2::new(100.0, 80.0));
        assert_eq!(g.centres_px[6], Vector2::new(220.0, 80.0));
        assert_eq!(g.centres_px[34], Vector2::new(220.0, 160.0));
    }

    #[test]
    fn incomplete_grid_is_rejected() {
        let t = target(false);
        let mut d = dots(&t, 10.0, false);
        d.pop();
        assert!(order_grid(&d, &t, &DetectConfig::default()).is_err());
    }

    #[test]
    fn homography_recovers_mapping() {
        let h = Matrix3::new(1.2, 0.1, 5.0, -0.05, 0.9, 3.0, 1e-4, 2e-4, 1.0);
        let src: Vec<Vector2<f64>> = (0..12)
            .map(|i| Vector2::new((i % 4) as f64 * 10.0, (i / 4) as f64 * 7.0))
            .collect();
        let dst: Vec<Vector2<f64>> = src
            .iter()
            .map(|p| {
                let q = h * Vector3::new(p.x, p.y, 1.0);
                Vector2::new(q.x / q.z, q.y / q.z)
            })
            .collect();
        let e = homography(&src, &dst).unwrap();
        assert!((e - h).norm() < 1e-9);
    }

    /// A hollow-marker grid of 15 × 11 dots seen through a perspective homography (truth
    /// written here, independent of the detector), shuffled: every dot gets the index it
    /// was generated with, whatever the rotation and mirror.
    #[test]
    fn hollow_numbering_follows_perspective_and_mirror() {
        let t = Target {
            marker_style: crate::calibration::target::MarkerStyle::Hollow,
            spacing: 0.002,
            dot_diameter: 0.001,
            dark_dots: true,
            x_marker_offset: Some(6),
            y_marker_offset: Some(4),
            ..Default::default()
        };
        for &(deg, mirror) in &[(0.0, false), (37.0, false), (-120.0, true), (200.0, true)] {
            let r = Rotation2::new(f64::to_radians(deg));
            let h = Matrix3::new(1.0, 0.05, 0.0, -0.03, 0.95, 0.0, 4e-4, -3e-4, 1.0);
            let mut truth = Vec::new();
            let mut blobs = Vec::new();
            for j in -4..=6i64 {
                for i in -5..=9i64 {
                    let mut p = Vector2::new(i as f64, j as f64) * 22.0;
                    if mirror {
                        p.x = -p.x;
                    }
                    let q = h * Vector3::new(p.x, p.y, 1.0);
                    let img = r * Vector2::new(q.x / q.z, q.y / q.z) + Vector2::new(400.0, 400.0);
                    truth.push(([i, j], img));
                    blobs.push(Blob {
                        dot: Dot {
                            centre_px: img,
                            area_px: 80.0,
                        },
                        hollow: [i, j] == [0, 0] || [i, j] == [6, 0] || [i, j] == [0, 4],
                    });
                }
            }
            blobs.reverse();
            blobs.swap(3, 70);
            let g = number_hollow(&blobs, &t, &DetectConfig::default()).unwrap();
            assert_eq!(g.indices.len(), truth.len(), "deg {deg}");
            for (ij, c) in g.indices.iter().zip(&g.centres_px) {
                let (_, tc) = truth.iter().find(|(tij, _)| tij == ij).unwrap();
                assert!((c - tc).norm() < 1e-9, "deg {deg} mirror {mirror}: {ij:?}");
            }
            assert_eq!(g.mirrored, mirror, "deg {deg}");
        }
        // Without its markers the view is refused, saying why.
        let none: Vec<Blob> = (0..30)
            .map(|k| Blob {
                dot: Dot {
                    centre_px: Vector2::new((k % 6) as f64 * 20.0, (k / 6) as f64 * 20.0),
                    area_px: 80.0,
                },
                hollow: false,
            })
            .collect();
        let e = number_hollow(&none, &t, &DetectConfig::default()).unwrap_err();
        assert!(e.contains("found 0 hollow marker"), "{e}");
    }
}
