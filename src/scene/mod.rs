//! Scenes: the fields, the CSG expression that combines them, the camera, lights and material
//! (SPEC 2 and 6). Loading a scene loads its fields too: volume and OpenVDB files are read,
//! and mesh fields are turned into narrow-band distances on the scene grid, so a `Scene` holds
//! every field's values; `cells` then keeps the cells the surface passes, for rays to meet.
//!
//! Built-in scenes are written in the scene format itself and read by the same parser, so the
//! format and the built-ins cannot drift apart. The data scenes (`data.rs`) are written the
//! same way over files found in the data directory.

mod builtin;
pub mod data;
mod file;

pub use crate::field::MAX_DIM;

use std::path::Path;

use glam::{DVec3, Vec3};

use crate::csg::Expr;
use crate::error::{Error, Result, known};
use crate::field::{Field, Grid};

pub use builtin::{BUILTIN, Builtin, DEFAULT_SCENE};
pub use data::{DATA_SCENES, DataScene};

#[derive(Clone, Debug)]
pub struct Scene {
    /// The file path or the built-in name it came from.
    pub name: String,
    pub grid: Grid,
    pub fields: Vec<Field>,
    pub csg: Expr,
    /// `None`: frame the grid's bounding box.
    pub camera: Option<CameraSpec>,
    /// Empty: one white light above-left of the eye.
    pub lights: Vec<Light>,
    pub material: Material,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CameraSpec {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    /// Vertical field of view in degrees.
    pub fov_y: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Light {
    pub position: DVec3,
    pub color: Vec3,
}

/// Phong parameters (the thesis's ka, kd, ks, n; Od = `color`, Os = white).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub color: Vec3,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            color: Vec3::new(0.85, 0.8, 0.7),
            ambient: 0.1,
            diffuse: 0.8,
            specular: 0.3,
            shininess: 32.0,
        }
    }
}

/// Limits that keep every allocation sized by a scene bounded.
#[derive(Clone, Copy, Debug)]
pub struct LoadLimits {
    /// Bytes the fields may take once loaded.
    pub max_memory: u64,
}

impl Default for LoadLimits {
    fn default() -> Self {
        LoadLimits {
            max_memory: 8 << 30,
        }
    }
}

impl Scene {
    /// A `.toml` path, a built-in scene's name or a data scene's name (its file found by
    /// `data::locate`).
    pub fn load(spec: &str, limits: &LoadLimits) -> Result<Scene> {
        if let Some(b) = builtin::find(spec) {
            return file::parse(b.toml, b.name, Path::new("."), limits);
        }
        if let Some(d) = data::find(spec) {
            return Scene::load_data(d, &data::locate(d)?, limits);
        }
        let path = Path::new(spec);
        if !spec.ends_with(".toml") && !path.exists() {
            let names = BUILTIN.iter().map(|b| b.name);
            return Err(Error::Usage(format!(
                "'{spec}' is neither a scene file nor a built-in scene ({})",
                known(names.chain(DATA_SCENES.iter().map(|d| d.name)))
            )));
        }
        if path.is_dir() {
            return Err(Error::Usage(format!(
                "{spec}: is a directory, expected a .toml scene file"
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        file::parse(&text, spec, dir, limits)
    }

    /// A data scene with its file read from `dir`.
    pub fn load_data(scene: &DataScene, dir: &Path, limits: &LoadLimits) -> Result<Scene> {
        file::parse(scene.toml, scene.name, dir, limits)
    }

    /// Parses scene text as if read from `name` in `dir` (relative file paths resolve there).
    pub fn parse(text: &str, name: &str, dir: &Path, limits: &LoadLimits) -> Result<Scene> {
        file::parse(text, name, dir, limits)
    }

    /// Moves the isovalue of a one-field scene (`--iso`).
    pub fn set_iso(&mut self, iso: f64) -> Result<()> {
        match self.fields.as_mut_slice() {
            [only] => {
                only.iso = iso;
                Ok(())
            }
            _ => Err(Error::Usage(format!(
                "--iso is for one-field scenes; {} has {} fields",
                self.name,
                self.fields.len()
            ))),
        }
    }

    pub fn field_names(&self) -> Vec<String> {
        self.fields.iter().map(|f| f.name.clone()).collect()
    }
}
