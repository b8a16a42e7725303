//! The outcome of one correlation point.
//!
//! As DICe's `Status_Flag` (Turner, DICe theory manual, SAND2017-1180), a failed point is data:
//! its status says why, and files show its displacement as NaN.

use std::fmt;

/// Why a point has (or has not) a valid displacement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum PointStatus {
    /// IC-GN converged and the ZNCC passed the threshold: the displacement is valid.
    Converged,
    /// The reference subset's grey-level gradients are too weak against the noise in one or
    /// both directions: no displacement can be measured here.
    LowTexture,
    /// IC-GN did not converge within the iteration cap, or the parameters ran away.
    Diverged,
    /// The reference subset, or the warped subset during the iterations, left the image.
    OutOfBounds,
    /// IC-GN converged but the ZNCC is below the threshold (decorrelation, occlusion, glare).
    LowCorrelation,
    /// The point's centre is masked out.
    Masked,
    /// No initial guess: no neighbour solved it and the FFT-CC seeds failed.
    #[default]
    NoInitialGuess,
    /// A stereo match farther from its epipolar line than allowed
    /// ([`super::epipolar::epipolar_check`]).
    OffEpipolar,
}

impl PointStatus {
    /// `true` only for [`PointStatus::Converged`].
    pub fn is_valid(self) -> bool {
        self == PointStatus::Converged
    }

    /// The lower-case name written to files (`converged`, `low_texture`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            PointStatus::Converged => "converged",
            PointStatus::LowTexture => "low_texture",
            PointStatus::Diverged => "diverged",
            PointStatus::OutOfBounds => "out_of_bounds",
            PointStatus::LowCorrelation => "low_correlation",
            PointStatus::Masked => "masked",
            PointStatus::NoInitialGuess => "no_initial_guess",
            PointStatus::OffEpipolar => "off_epipolar",
        }
    }

    /// Parse a name written by [`PointStatus::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        [
            PointStatus::Converged,
            PointStatus::LowTexture,
            PointStatus::Diverged,
            PointStatus::OutOfBounds,
            PointStatus::LowCorrelation,
            PointStatus::Masked,
            PointStatus::NoInitialGuess,
            PointStatus::OffEpipolar,
        ]
        .into_iter()
        .find(|st| st.as_str() == s)
    }
}

impl fmt::Display for PointStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for st in [
            PointStatus::Converged,
            PointStatus::LowTexture,
            PointStatus::NoInitialGuess,
        ] {
            assert_eq!(PointStatus::parse(st.as_str()), Some(st));
        }
        assert!(PointStatus::Converged.is_valid());
        assert!(!PointStatus::Diverged.is_valid());
    }
}
