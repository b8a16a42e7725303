//! The rigid transform between the two cameras of a stereo rig.
//!
//! Initial estimate from the per-camera target poses of each view: every view `v` gives
//! `R_s = R₁ᵥ R₀ᵥᵀ`, `T_s = t₁ᵥ − R_s t₀ᵥ`; the rotations are averaged as unit quaternions
//! (sign-aligned arithmetic mean, renormalised — the chordal L2 mean, Hartley et al. 2013,
//! "Rotation averaging", IJCV 103, 267–305, doi:10.1007/s11263-012-0601-0, §5.3), the
//! translations arithmetically. The bundle adjustment then refines it with all views.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::calibration::camera::Pose;
use crate::error::{Error, Result};

/// Average of per-view stereo estimates `pose1[v] ∘ pose0[v]⁻¹` (cam0 → cam1).
pub fn initial_stereo(pose0: &[Pose], pose1: &[Pose]) -> Result<Pose> {
    if pose0.is_empty() || pose0.len() != pose1.len() {
        return Err(Error::invalid(
            "stereo",
            "need the same, non-zero number of poses per camera",
        ));
    }
    let rel: Vec<Pose> = pose0
        .iter()
        .zip(pose1)
        .map(|(a, b)| b.compose(&a.inverse()))
        .collect();
    let q0 = UnitQuaternion::from_rotation_matrix(&rel[0].rotation);
    let mut acc = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    let mut t = Vector3::zeros();
    for p in &rel {
        let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
        let qq = if q.coords.dot(&q0.coords) < 0.0 {
            -q.into_inner()
        } else {
            q.into_inner()
        };
        acc += qq;
        t += p.translation;
    }
    let n = rel.len() as f64;
    let q = UnitQuaternion::try_new(acc, 1e-12)
        .ok_or_else(|| Error::invalid("stereo", "per-view relative rotations cancel out"))?;
    Ok(Pose {
        rotation: q.to_rotation_matrix(),
        translation: t / n,
    })
}

/// Angle between the two optical axes, degrees.
pub fn stereo_angle_deg(stereo: &Pose) -> f64 {
    // cam1's optical axis in cam0 coordinates is Rᵀ e_z.
    let axis1 = stereo.rotation.inverse() * Vector3::z();
    axis1.z.clamp(-1.0, 1.0).acos().to_degrees()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_rig() {
        let s = Pose::from_rvec(
            Vector3::new(0.01, 0.27, -0.02),
            Vector3::new(0.3, 0.01, 0.04),
        );
        let p0: Vec<Pose> = (0..4)
            .map(|i| {
                Pose::from_rvec(
                    Vector3::new(0.1 * i as f64, -0.2, 0.05),
                    Vector3::new(0.0, 0.01, 1.0 + 0.1 * i as f64),
                )
            })
            .collect();
        let p1: Vec<Pose> = p0.iter().map(|p| s.compose(p)).collect();
        let e = initial_stereo(&p0, &p1).unwrap();
        assert!((e.rvec() - s.rvec()).norm() < 1e-12);
        assert!((e.translation - s.translation).norm() < 1e-12);
        assert!((stereo_angle_deg(&s) - s.rotation.angle().to_degrees()).abs() < 2.0);
    }
}
