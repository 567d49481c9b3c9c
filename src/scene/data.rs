//! The data scenes: named scenes over the published scans and meshes (`scripts/fetch-data.sh`
//! fetches them), written in the scene format like the built-ins, with cameras, lights and
//! materials chosen for each. Their file paths are relative to the data directory, which is
//! found by `locate`: `ISOCAST_DATA` if it is set (and then only there), else `data/` under the
//! current directory, else `data/` in the source tree the binary was built from (so `cargo run`
//! finds the data from any directory). A missing file is an error that says which file, where
//! it was looked for and how to get it; nothing is read until a data scene is asked for.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

pub struct DataScene {
    pub name: &'static str,
    pub about: &'static str,
    /// The file the scene reads, relative to the data directory.
    pub file: &'static str,
    pub toml: &'static str,
}

pub fn find(name: &str) -> Option<&'static DataScene> {
    DATA_SCENES.iter().find(|d| d.name == name)
}

/// The directories `locate` tries, in order.
pub fn search_path() -> Vec<PathBuf> {
    match std::env::var_os("ISOCAST_DATA") {
        Some(dir) if !dir.is_empty() => vec![PathBuf::from(dir)],
        _ => {
            let mut dirs = vec![PathBuf::from("data")];
            let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
            // Running from the crate root, both are the same directory: look once.
            let same = matches!(
                (std::fs::canonicalize(&built), std::fs::canonicalize("data")),
                (Ok(a), Ok(b)) if a == b
            );
            if !same {
                dirs.push(built);
            }
            dirs
        }
    }
}

/// The first directory of `dirs` that holds `file`.
pub fn locate_in(file: &str, dirs: &[PathBuf]) -> Option<PathBuf> {
    dirs.iter().find(|d| d.join(file).is_file()).cloned()
}

/// The data directory that holds the scene's file, or an error naming the file, the
/// directories looked in and the script that fetches it.
pub fn locate(scene: &DataScene) -> Result<PathBuf> {
    let dirs = search_path();
    locate_in(scene.file, &dirs).ok_or_else(|| missing(scene, &dirs))
}

fn missing(scene: &DataScene, dirs: &[PathBuf]) -> Error {
    let looked: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    Error::scene(
        scene.name,
        None,
        format!(
            "needs the data file {}, which is not in {}; run scripts/fetch-data.sh to fetch it \
             into data/ (or into $ISOCAST_DATA), or set ISOCAST_DATA to a directory that holds it",
            scene.file,
            looked.join(" or ")
        ),
    )
}

pub static DATA_SCENES: &[DataScene] = &[
    DataScene {
        name: "dragon",
        about: "the Stanford dragon (res2, 202,520 triangles) as a signed distance at 128 (Dragon128s)",
        file: "dragon_res2.ply.gz",
        toml: r#"
[fields]
dragon = { mesh = "dragon_res2.ply.gz", resolution = 128 }
[camera]
eye = [0.18, 0.271, 0.265]
target = [-0.0058, 0.118, -0.0046]
up = [0, 1, 0]
fov_y = 40
[[light]]
position = [-0.2, 0.6, 0.5]
color = [1, 1, 1]
[[light]]
position = [0.6, 0.1, -0.1]
color = [0.3, 0.32, 0.35]
[material]
color = [0.3, 0.62, 0.4]
ambient = 0.15
diffuse = 0.8
specular = 0.4
shininess = 40
"#,
    },
    DataScene {
        name: "bunny",
        about: "the Stanford bunny, closed version (75,408 triangles), as a signed distance at 128",
        file: "bunny.off",
        toml: r#"
[fields]
bunny = { mesh = "bunny.off", resolution = 128 }
[camera]
eye = [1.08, 0.78, 1.56]
target = [0.0, -0.02, 0.0]
up = [0, 1, 0]
fov_y = 40
[[light]]
position = [-1.2, 3.0, 2.2]
color = [1, 1, 1]
[[light]]
position = [3.0, 0.2, -0.5]
color = [0.3, 0.3, 0.32]
[material]
color = [0.85, 0.74, 0.6]
ambient = 0.15
diffuse = 0.8
specular = 0.25
shininess = 24
"#,
    },
    DataScene {
        name: "skull",
        about: "a CT scan of a human skull (64³, bone above 2.9), seen from the front left",
        file: "skull.inr",
        toml: r#"
[fields]
scan = { file = "skull.inr", iso = 2.9, inside = "above" }
[camera]
eye = [420, -440, 200]
target = [124, 124, 105]
up = [0, 0, 1]
fov_y = 34
[[light]]
position = [-200, -700, 700]
color = [1, 1, 1]
[[light]]
position = [900, -100, 100]
color = [0.3, 0.3, 0.3]
[material]
color = [0.92, 0.88, 0.78]
ambient = 0.15
diffuse = 0.8
specular = 0.2
shininess = 16
"#,
    },
    DataScene {
        name: "engine",
        about: "an industrial CT scan of an engine block (256 x 256 x 110, metal above 80)",
        file: "engine.256x256x110.u8",
        toml: r#"
[fields]
scan = { file = "engine.256x256x110.u8", dims = [256, 256, 110], type = "u8", iso = 80, inside = "above" }
[camera]
eye = [-230, -300, 380]
target = [127, 127, 50]
up = [0, 0, 1]
fov_y = 37
[[light]]
position = [-600, 0, 900]
color = [1, 1, 1]
[[light]]
position = [300, -900, 100]
color = [0.35, 0.35, 0.38]
[material]
color = [0.72, 0.74, 0.78]
ambient = 0.12
diffuse = 0.75
specular = 0.5
shininess = 48
"#,
    },
];
