//! Where the targets that read files write their input: memory-backed `/dev/shm` when there
//! is one (a disk-backed temp folder makes each run some thirty times slower), else the temp
//! folder. One file per process, so parallel fuzzing jobs do not share it.

use std::path::PathBuf;

pub fn file(ext: &str) -> PathBuf {
    let shm = PathBuf::from("/dev/shm");
    let dir = if shm.is_dir() {
        shm
    } else {
        std::env::temp_dir()
    };
    dir.join(format!("isocast-fuzz-{}.{ext}", std::process::id()))
}
