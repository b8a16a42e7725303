//! Where each camera's images are: the folder layouts of `calibrate` and `process`.
//!
//! Two layouts are read:
//!
//! - **Sub-folders** `DIR/cam0/` and `DIR/cam1/` (each a folder stack, or a multi-page TIFF
//!   named `cam0`/`cam1`), as `synth` writes them.
//! - **One folder with a camera suffix**, the Vic-3D / DICe convention: every image file's
//!   stem ends in the suffix of its camera, `Cal-0001_0.tif` and `Cal-0001_1.tif`. The
//!   suffixes are given (`--cam-suffix _0,_1`, or `cam_suffix` in experiment.toml) or
//!   detected: when `DIR/cam0` does not exist and every image file's stem ends, from its
//!   last `_` or `-`, in one of exactly two suffixes, those are the cameras' (ordered
//!   naturally: `_0` is camera 0, `_1` camera 1; `_L` before `_R`). The rest of the stem
//!   (`Cal-0001`) names the frame; each camera's frames are sorted naturally by it, and the
//!   two cameras must hold the same frames: a file with neither suffix, or a frame with no
//!   partner in the other camera, is an error naming the file.
//!
//! Files with other extensions (experiment.toml, notes) are ignored in both layouts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::stack::{check_one_kind, file_name, image_files, natural_cmp, some_image_files};
use super::FrameStack;
use crate::error::{Error, Result};

/// Parse `--cam-suffix A,B` (two different, non-empty suffixes).
pub fn parse_suffixes(s: &str) -> Result<[String; 2]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    match parts.as_slice() {
        [a, b] if !a.is_empty() && !b.is_empty() && a != b => Ok([a.to_string(), b.to_string()]),
        _ => Err(Error::invalid(
            "--cam-suffix",
            format!(
                "`{s}`: give the two cameras' file-name suffixes, different and comma \
                 separated, e.g. `_0,_1`"
            ),
        )),
    }
}

/// Check suffixes given in a file or by a caller (two different, non-empty strings).
pub fn check_suffixes(s: &[String; 2]) -> Result<()> {
    if s[0].is_empty() || s[1].is_empty() || s[0] == s[1] {
        return Err(Error::invalid(
            "cam_suffix",
            format!("{s:?}: two different, non-empty file-name suffixes, e.g. [\"_0\", \"_1\"]"),
        ));
    }
    Ok(())
}

/// The suffix of a file stem for detection: from its last `_` or `-` (not at the start).
fn stem_suffix(stem: &str) -> Option<&str> {
    let at = stem.rfind(['_', '-'])?;
    (at > 0 && at + 1 < stem.len()).then(|| &stem[at..])
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The two camera suffixes of a one-folder layout, if every image file in `dir` ends in one
/// of exactly two (see the [module docs](self)); `None` otherwise.
pub fn detect_suffixes(dir: &Path) -> Result<Option<[String; 2]>> {
    let (files, _) = image_files(dir)?;
    let mut found: Vec<String> = Vec::new();
    for f in &files {
        let s = stem(f);
        let Some(suffix) = stem_suffix(&s) else {
            return Ok(None);
        };
        if !found.iter().any(|x| x == suffix) {
            if found.len() == 2 {
                return Ok(None);
            }
            found.push(suffix.to_string());
        }
    }
    if found.len() != 2 {
        return Ok(None);
    }
    found.sort_by(|a, b| natural_cmp(a, b));
    let [a, b]: [String; 2] = found
        .try_into()
        .map_err(|_| Error::format(dir, "suffixes"))?;
    Ok(Some([a, b]))
}

/// Which layout `dir` has: `None` for `cam0/`/`cam1/` sub-folders, else the camera suffixes
/// (given, or detected when there is no `cam0`).
pub fn resolve(dir: &Path, suffix: Option<&[String; 2]>) -> Result<Option<[String; 2]>> {
    if let Some(s) = suffix {
        check_suffixes(s)?;
        return Ok(Some(s.clone()));
    }
    if dir.join("cam0").exists() || !dir.is_dir() {
        return Ok(None);
    }
    detect_suffixes(dir)
}

/// Whether `dir` holds two cameras: a `cam1` sub-folder, or a one-folder layout.
pub fn has_two_cameras(dir: &Path, suffix: Option<&[String; 2]>) -> bool {
    dir.join("cam1").exists() || matches!(resolve(dir, suffix), Ok(Some(_)))
}

/// Both cameras' frame stacks in `dir`: `cam0/` and `cam1/`, or the files of one folder
/// split by their camera suffix (given or detected; see the [module docs](self)).
pub fn camera_stacks(dir: &Path, suffix: Option<&[String; 2]>) -> Result<[FrameStack; 2]> {
    match resolve(dir, suffix)? {
        Some(s) => split_by_suffix(dir, &s),
        None => {
            no_layout(dir)?;
            Ok([
                FrameStack::open(dir.join("cam0"))?,
                FrameStack::open(dir.join("cam1"))?,
            ])
        }
    }
}

/// One camera's frame stack in `dir` (`cam{camera}/`, or its files of a one-folder layout).
pub fn camera_stack(dir: &Path, camera: usize, suffix: Option<&[String; 2]>) -> Result<FrameStack> {
    match resolve(dir, suffix)? {
        Some(s) => {
            let [a, b] = split_by_suffix(dir, &s)?;
            Ok(if camera == 0 { a } else { b })
        }
        None => {
            no_layout(dir)?;
            FrameStack::open(dir.join(format!("cam{camera}")))
        }
    }
}

/// Explain a folder with neither `cam0/` nor a detectable suffix layout.
fn no_layout(dir: &Path) -> Result<()> {
    if dir.join("cam0").exists() || !dir.is_dir() {
        return Ok(());
    }
    let (files, _) = image_files(dir)?;
    if files.is_empty() {
        return Ok(()); // the missing cam0 is the error, reported by the open
    }
    let mut suffixes: Vec<String> = files
        .iter()
        .filter_map(|f| stem_suffix(&stem(f)).map(str::to_string))
        .collect();
    suffixes.sort_by(|a, b| natural_cmp(a, b));
    suffixes.dedup();
    let shown: Vec<&str> = suffixes.iter().take(4).map(String::as_str).collect();
    Err(Error::format(
        dir,
        format!(
            "no cam0/ folder, and its {} image files do not end in exactly two camera \
             suffixes (found {}{}): put each camera's images in cam0/ and cam1/, or name them \
             NAME_0.tif / NAME_1.tif, or give the suffixes (--cam-suffix _0,_1)",
            files.len(),
            if shown.is_empty() {
                "none".to_string()
            } else {
                shown.join(", ")
            },
            if suffixes.len() > shown.len() {
                ", …"
            } else {
                ""
            }
        ),
    ))
}

/// Split the image files of `dir` into the two cameras by suffix and pair them by frame name.
fn split_by_suffix(dir: &Path, s: &[String; 2]) -> Result<[FrameStack; 2]> {
    let files = some_image_files(dir, || {
        format!(
            "the camera-suffix layout holds NAME{}.EXT and NAME{}.EXT here",
            s[0], s[1]
        )
    })?;
    let mut cams: [BTreeMap<String, PathBuf>; 2] = [BTreeMap::new(), BTreeMap::new()];
    for f in files {
        let st = stem(&f);
        let m: Vec<usize> = (0..2).filter(|&c| st.ends_with(s[c].as_str())).collect();
        // Both match when one suffix ends the other (`_1` and `_11`): the longer one wins.
        let c = match m.as_slice() {
            [c] => *c,
            [_, _] => usize::from(s[1].len() > s[0].len()),
            _ => {
                return Err(Error::format(
                    &f,
                    format!(
                        "its name ends in neither camera suffix `{}` nor `{}`; in a one-folder \
                         layout every image file is NAME{}.EXT or NAME{}.EXT: rename it or move \
                         it out",
                        s[0], s[1], s[0], s[1]
                    ),
                ))
            }
        };
        let key = st[..st.len() - s[c].len()].to_string();
        if let Some(prev) = cams[c].insert(key, f.clone()) {
            return Err(Error::format(
                &f,
                format!(
                    "the same frame as {} (camera {c}); keep one of them",
                    file_name(&prev)
                ),
            ));
        }
    }
    for c in 0..2 {
        let o = 1 - c;
        if let Some((key, f)) = cams[c].iter().find(|(k, _)| !cams[o].contains_key(*k)) {
            return Err(Error::format(
                f,
                format!(
                    "no partner for camera {o}: no {key}{}.* beside it (camera {c} has {} \
                     files, camera {o} {}); the cameras' frames pair by name",
                    s[o],
                    cams[c].len(),
                    cams[o].len()
                ),
            ));
        }
    }
    let stacks: Vec<FrameStack> = (0..2)
        .map(|c| {
            let mut pairs: Vec<(&String, &PathBuf)> = cams[c].iter().collect();
            pairs.sort_by(|a, b| natural_cmp(a.0, b.0));
            let files: Vec<PathBuf> = pairs.into_iter().map(|(_, f)| f.clone()).collect();
            check_one_kind(dir, &files)?;
            FrameStack::from_files(dir, files, Some(s[c].clone()))
        })
        .collect::<Result<_>>()?;
    let [a, b]: [FrameStack; 2] = stacks
        .try_into()
        .map_err(|_| Error::format(dir, "two cameras"))?;
    Ok([a, b])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suffix_of_stem() {
        assert_eq!(stem_suffix("Cal-0001_0"), Some("_0"));
        assert_eq!(stem_suffix("shot3-0000_1"), Some("_1"));
        assert_eq!(stem_suffix("dot_00_0"), Some("_0"));
        assert_eq!(stem_suffix("img-left"), Some("-left"));
        assert_eq!(stem_suffix("frame"), None);
        assert_eq!(stem_suffix("_0"), None);
        assert_eq!(stem_suffix("a_"), None);
    }

    #[test]
    fn parse_cam_suffix() {
        assert_eq!(
            parse_suffixes("_0,_1").unwrap(),
            ["_0".to_string(), "_1".to_string()]
        );
        assert_eq!(
            parse_suffixes(" _L , _R ").unwrap(),
            ["_L".to_string(), "_R".to_string()]
        );
        assert!(parse_suffixes("_0").is_err());
        assert!(parse_suffixes("_0,_0").is_err());
        assert!(parse_suffixes("_0,").is_err());
        assert!(parse_suffixes("_0,_1,_2").is_err());
    }
}
