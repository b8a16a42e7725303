//! Writing result files safely.
//!
//! - [`write_atomic`] / [`write_atomic_with`]: the content goes to a temporary file in the
//!   destination's folder (`.NAME.PID-N.tmp`), is flushed, and is then renamed onto the final
//!   name. A rename within one folder is atomic on POSIX file systems (and replaces the target
//!   on Windows), so a crash or a full disk never leaves a half-written file under the final
//!   name: either the old file or the complete new one is there. On failure the temporary
//!   file is removed.
//! - [`PendingFile`]: the same for a file written by a library that wants a path (HDF5) or
//!   over several calls (the results-bundle writers): the temporary name, renamed onto the
//!   final one by [`PendingFile::commit`] and removed when the guard is dropped uncommitted.
//! - [`refuse_overwrite`]: an output that is the same file as an input (after resolving
//!   `..`, symbolic links and relative paths) is refused before anything is written, so
//!   `shockdic spline disp.csv -o disp.csv` cannot destroy the raw record.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{Error, Result};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// The temporary file beside `path` that [`write_atomic_with`] writes first.
fn temp_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = format!(
        ".{name}.{}-{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    );
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

/// A file being written under a temporary name in its destination's folder
/// (`.NAME.PID-N.tmp`, unique within the process): [`commit`](Self::commit) renames it onto
/// the final path; dropping the guard without committing removes the temporary, so an error
/// or an early return never leaves a half-written file under either name.
#[derive(Debug)]
pub struct PendingFile {
    path: PathBuf,
    tmp: PathBuf,
    armed: bool,
}

impl PendingFile {
    /// A guard for `path`; nothing is created yet (the caller creates [`tmp`](Self::tmp)).
    pub fn new(path: impl AsRef<Path>) -> Self {
        let path = path.as_ref().to_path_buf();
        let tmp = temp_beside(&path);
        PendingFile {
            path,
            tmp,
            armed: true,
        }
    }

    /// The temporary path to write.
    pub fn tmp(&self) -> &Path {
        &self.tmp
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rename the temporary onto the final path (replacing any file there); on failure the
    /// temporary is removed.
    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        self.armed = false;
        Ok(())
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Write `bytes` to `path` through a temporary file renamed into place.
pub fn write_atomic(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> Result<()> {
    let bytes = bytes.as_ref();
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Stream a file to `path` through a temporary file renamed into place: `fill` writes the
/// content into a buffered writer. An error from `fill` (or the flush) removes the temporary
/// file and leaves any earlier file at `path` untouched.
pub fn write_atomic_with<F>(path: impl AsRef<Path>, fill: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
{
    let pending = PendingFile::new(path);
    fill_pending(&pending, fill)?;
    pending.commit()
}

/// Create the temporary file of `pending` and stream `fill` into it (flushed and closed);
/// errors name the final path, as [`write_atomic_with`]'s do.
pub(crate) fn fill_pending<F>(pending: &PendingFile, fill: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
{
    let (tmp, path) = (pending.tmp(), pending.path());
    let file = File::create(tmp).map_err(|e| Error::io(tmp, e))?;
    let mut w = BufWriter::new(file);
    fill(&mut w).map_err(|e| Error::io(path, e))?;
    w.flush().map_err(|e| Error::io(path, e))
}

/// A path made absolute with `..` and symbolic links resolved, also for a file that does not
/// exist yet (its folder is resolved and its name appended).
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    let name = path.file_name()?;
    let parent = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Some(resolved(&parent)?.join(name))
}

/// True when `a` and `b` name the same file or folder (after resolving both).
pub fn same_path(a: &Path, b: &Path) -> bool {
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => false,
    }
}

/// Refuse to write `output` when it is the same file as one of `inputs`: an
/// [`Error::Invalid`] naming both, which the binary reports with exit code 2.
pub fn refuse_overwrite(output: &Path, inputs: &[&Path]) -> Result<()> {
    for input in inputs {
        if same_path(output, input) {
            return Err(Error::invalid(
                "output",
                format!(
                    "{} is the input {}; writing it would destroy the input: choose another \
                     output path",
                    output.display(),
                    input.display()
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        write_atomic(&p, "old").unwrap();
        write_atomic(&p, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        write_atomic(&p, "old").unwrap();
        let e = write_atomic_with(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(e.is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn same_file_through_another_spelling_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("disp.csv");
        std::fs::write(&p, "t,value\n").unwrap();
        let other = dir.path().join("sub").join("..").join("disp.csv");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let msg = refuse_overwrite(&other, &[&p]).unwrap_err().to_string();
        assert!(msg.contains("disp.csv") && msg.contains("destroy"), "{msg}");
        assert!(refuse_overwrite(&dir.path().join("new.csv"), &[&p]).is_ok());
    }
}
