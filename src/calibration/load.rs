//! One way for every verb to get a camera's calibration: its file
//! `<root>/calib/<scene>/<camera>.toml`, or a calibration made now, by the policy the verb
//! names. A file that exists but does not parse is an error naming it, never a silent
//! recompute.

use super::file;
use super::pipeline::{self, calibration_path, PipelineError, PipelineOptions};
use super::Calibration;
use crate::formats::FormatError;
use crate::scene::SceneBundle;
use std::path::{Path, PathBuf};

/// How a verb gets a camera's calibration.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub enum Policy {
    /// The saved file, which must exist (`roadtwin eval` scores what `roadtwin run` used;
    /// `roadtwin masks` reads it when there is one: [`LoadError::Missing`] says there is none).
    Saved,
    /// This file, which must exist (a path the user gave).
    File(PathBuf),
    /// The saved file when it is at least as new as the bundle's scene.toml; otherwise the
    /// camera is calibrated now with these options and its files written (`roadtwin run`).
    Fresh(PipelineOptions),
    /// The saved file when there is one; otherwise the camera is calibrated now with these
    /// options, nothing written (`roadtwin fit-scales`).
    SavedOrCalibrated(PipelineOptions),
}

/// Where a loaded calibration came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Origin {
    /// Read from this file.
    File(PathBuf),
    /// Calibrated now from the bundle's GCPs (and video).
    Calibrated,
}

/// A camera's calibration and where it came from.
#[derive(Clone, Debug)]
pub struct Loaded {
    /// The calibration.
    pub calibration: Calibration,
    /// Its file, or that it was made now.
    pub origin: Origin,
}

/// Why no calibration could be had.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    /// The policy needs a file that is not there.
    #[error("{}: no calibration of camera '{camera}' (run `roadtwin calibrate`)", .path.display())]
    Missing {
        /// The camera's name.
        camera: String,
        /// The file looked for.
        path: PathBuf,
    },
    /// The file exists and cannot be read or parsed (the error names it).
    #[error(transparent)]
    File(#[from] FormatError),
    /// Calibrating the camera failed.
    #[error(transparent)]
    Calibrate(#[from] PipelineError),
}

/// Camera `camera` of `bundle` by `policy`; saved files live under `root`.
pub fn load(
    bundle: &SceneBundle,
    root: &Path,
    camera: &str,
    policy: &Policy,
) -> Result<Loaded, LoadError> {
    let saved = calibration_path(root, &bundle.config.name, camera);
    let read = |path: &Path| -> Result<Loaded, LoadError> {
        if !path.exists() {
            return Err(LoadError::Missing {
                camera: camera.to_string(),
                path: path.to_path_buf(),
            });
        }
        Ok(Loaded {
            calibration: file::read(path)?,
            origin: Origin::File(path.to_path_buf()),
        })
    };
    let calibrate = |opts: &PipelineOptions, write: bool| -> Result<Loaded, LoadError> {
        let results = pipeline::run(bundle, Some(camera), opts)?;
        if write {
            pipeline::write(&results, &bundle.config.name, root)?;
        }
        let Some(r) = results.into_iter().next() else {
            return Err(PipelineError::NoSuchCamera(camera.to_string(), String::new()).into());
        };
        Ok(Loaded {
            calibration: r.calibration,
            origin: Origin::Calibrated,
        })
    };
    match policy {
        Policy::Saved => read(&saved),
        Policy::File(path) => read(path),
        Policy::Fresh(opts) => {
            let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
            match (modified(&saved), modified(&bundle.dir.join("scene.toml"))) {
                (Some(c), Some(s)) if c >= s => read(&saved),
                _ => calibrate(opts, true),
            }
        }
        Policy::SavedOrCalibrated(opts) => {
            if saved.exists() {
                read(&saved)
            } else {
                calibrate(opts, false)
            }
        }
    }
}
