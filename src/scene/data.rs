//! The data scenes: named scenes over the published scans and meshes (`scripts/fetch-data.sh`
//! fetches them), written in the scene format like the built-ins (`data/NAME.toml`, compiled
//! in, each opening with its description), with cameras, lights and materials chosen for each. Their file paths are relative to the data directory, which is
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

impl DataScene {
    const fn new(name: &'static str, file: &'static str, toml: &'static str) -> DataScene {
        DataScene {
            name,
            about: super::builtin::description(toml),
            file,
            toml,
        }
    }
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
    DataScene::new(
        "dragon",
        "dragon_res2.ply.gz",
        include_str!("data/dragon.toml"),
    ),
    DataScene::new(
        "dragon-vdb",
        "dragon512.vdb",
        include_str!("data/dragon-vdb.toml"),
    ),
    DataScene::new("bunny", "bunny.off", include_str!("data/bunny.toml")),
    DataScene::new("skull", "skull.inr", include_str!("data/skull.toml")),
    DataScene::new(
        "engine",
        "engine.256x256x110.u8",
        include_str!("data/engine.toml"),
    ),
];
