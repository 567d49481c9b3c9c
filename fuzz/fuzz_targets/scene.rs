//! Scene text of any shape: `Scene::parse` returns a scene or an error, never panics. File
//! fields resolve in an empty scratch folder (or wherever an absolute path points); the memory
//! budget is small so that a scene naming a large file is refused quickly.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use isocast::scene::{LoadLimits, Scene};
use libfuzzer_sys::fuzz_target;

fn dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("isocast-fuzz-scene-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("a scratch folder");
        d
    })
}

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let limits = LoadLimits {
            max_memory: 16 << 20,
        };
        let _ = Scene::parse(text, "fuzz.toml", dir(), &limits);
    }
});
