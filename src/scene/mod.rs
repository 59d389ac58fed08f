//! A scene bundle on disk: `scene.toml` and the files it names, resolved relative to its folder,
//! and the whole-bundle checks of `roadtwin validate`.

pub mod validate;

use crate::formats::scene_toml::{self, SceneToml};
use crate::formats::FormatError;
use std::path::{Path, PathBuf};

/// An opened bundle: where it is and its parsed index.
#[derive(Clone, Debug)]
pub struct SceneBundle {
    /// The folder holding `scene.toml`.
    pub dir: PathBuf,
    /// The `scene.toml` file.
    pub toml_path: PathBuf,
    /// Its contents.
    pub config: SceneToml,
}

impl SceneBundle {
    /// Opens a bundle from its folder or from its `scene.toml`.
    pub fn open(path: &Path) -> Result<SceneBundle, FormatError> {
        let toml_path = if path.is_dir() {
            path.join("scene.toml")
        } else {
            path.to_path_buf()
        };
        if !toml_path.exists() {
            return Err(FormatError::file(
                &toml_path,
                "no scene.toml here: a scene is a folder with a scene.toml (see README, 'The scene bundle')",
            ));
        }
        let config = scene_toml::read(&toml_path)?;
        let dir = toml_path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        Ok(SceneBundle {
            dir,
            toml_path,
            config,
        })
    }

    /// A camera's frame rate as the dynamic stage uses it (its frames' times): `fps` from
    /// scene.toml, else what the video's container states, else 30.
    pub fn camera_fps(&self, cam: &scene_toml::CameraSection) -> f64 {
        cam.fps.unwrap_or_else(|| {
            crate::formats::video::VideoSource::open(&self.resolve(&cam.video))
                .map(|v| crate::formats::video::stated_or_default_fps(&v.info))
                .unwrap_or(crate::formats::video::DEFAULT_FPS)
        })
    }

    /// A path from `scene.toml`, resolved against the bundle's folder.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir.join(p)
        }
    }
}
