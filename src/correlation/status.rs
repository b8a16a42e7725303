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

    /// Every status, in the order of their integer [`code`](Self::code)s (0 … 7).
    pub const ALL: [PointStatus; 8] = [
        PointStatus::Converged,
        PointStatus::LowTexture,
        PointStatus::Diverged,
        PointStatus::OutOfBounds,
        PointStatus::LowCorrelation,
        PointStatus::Masked,
        PointStatus::NoInitialGuess,
        PointStatus::OffEpipolar,
    ];

    /// Parse a name written by [`PointStatus::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|st| st.as_str() == s)
    }

    /// The integer code written to binary files (`status` of a field's `.npy`/`.h5`):
    /// 0 `converged`, 1 `low_texture`, 2 `diverged`, 3 `out_of_bounds`, 4 `low_correlation`,
    /// 5 `masked`, 6 `no_initial_guess`, 7 `off_epipolar`. Public interface: a new status
    /// gets the next free code, existing codes never change.
    pub fn code(self) -> u8 {
        match self {
            PointStatus::Converged => 0,
            PointStatus::LowTexture => 1,
            PointStatus::Diverged => 2,
            PointStatus::OutOfBounds => 3,
            PointStatus::LowCorrelation => 4,
            PointStatus::Masked => 5,
            PointStatus::NoInitialGuess => 6,
            PointStatus::OffEpipolar => 7,
        }
    }

    /// The status of an integer [`code`](Self::code).
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|st| st.code() == code)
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
        for (i, st) in PointStatus::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(st.code()), i);
            assert_eq!(PointStatus::from_code(st.code()), Some(st));
            assert_eq!(PointStatus::parse(st.as_str()), Some(st));
        }
        assert_eq!(PointStatus::from_code(8), None);
        assert!(PointStatus::Converged.is_valid());
        assert!(!PointStatus::Diverged.is_valid());
    }
}
