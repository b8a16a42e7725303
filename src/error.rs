//! The library's error type.
//!
//! Every variant carries the context a user needs to fix the input: the file, the
//! line or index, what was expected and what was found. The binary maps every error
//! to exit code 2 (bad input) and prints the message with its chain of causes.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in shockdic.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An operating-system I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },

    /// A file could be read but its content is not what was expected.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where in the file.
        message: String,
    },

    /// A table lacks a column that the operation needs.
    #[error("{path}: missing column `{column}` (found: {found}){hint}")]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The column looked for.
        column: String,
        /// The columns present, comma separated.
        found: String,
        /// What to change (starts with `; `, or empty).
        hint: String,
    },

    /// A frame of a stack differs in size from the first frame.
    #[error("{path}: frame is {got_w}x{got_h} px but the stack's first frame is {expected_w}x{expected_h} px")]
    FrameSizeMismatch {
        /// The offending frame.
        path: PathBuf,
        /// Width of the first frame.
        expected_w: usize,
        /// Height of the first frame.
        expected_h: usize,
        /// Width of this frame.
        got_w: usize,
        /// Height of this frame.
        got_h: usize,
    },

    /// Invalid input data or configuration not tied to a file (a slice, a parameter).
    #[error("invalid {what}: {message}")]
    Invalid {
        /// The argument, parameter or data set.
        what: String,
        /// What is wrong with it and what is expected.
        message: String,
    },

    /// An iterative solver or optimizer did not converge.
    #[error("{solver} did not converge after {iterations} iterations: {detail}")]
    NotConverged {
        /// Which solver.
        solver: String,
        /// Iterations spent.
        iterations: usize,
        /// Residual or reason.
        detail: String,
    },

    /// The shock solver reached an invalid state (inverted zone, NaN, EOS out of range).
    #[error("simulation failed at t = {time_s:.4e} s in {part} zone (column {column}, row {row}) of material {material}: {reason}; try a smaller solver.cfl or cell_m, or check the material parameters")]
    SimulationFailed {
        /// Zone column.
        column: usize,
        /// Zone row within its part.
        row: usize,
        /// `flyer` or `target`.
        part: String,
        /// Simulation time (s).
        time_s: f64,
        /// Material name of the zone.
        material: String,
        /// What went wrong.
        reason: String,
    },
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }

    /// Shorthand for [`Error::Format`].
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Attach a file name to an error that was raised without one
    /// ([`Error::Invalid`] becomes [`Error::Format`] naming the file).
    pub fn in_file(self, path: impl Into<PathBuf>) -> Self {
        match self {
            Error::Invalid { what, message } => Error::Format {
                path: path.into(),
                message: format!("invalid {what}: {message}"),
            },
            other => other,
        }
    }
}
