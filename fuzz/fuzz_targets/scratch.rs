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

/// Writes `data` as the scratch `.{ext}` file and reads it with `read` (memory budget 16 MiB):
/// a volume read has `dims` samples, all finite, in a frame with a finite origin and positive
/// finite spacing.
#[allow(dead_code)]
pub fn read_volume(
    ext: &str,
    data: &[u8],
    read: fn(&std::path::Path, u64) -> isocast::error::Result<isocast::field::Volume>,
) {
    let path = file(ext);
    std::fs::write(&path, data).expect("the scratch file is written");
    if let Ok(v) = read(&path, 16 << 20) {
        assert_eq!(v.data.len(), v.dims.element_product() as usize);
        assert!(v.data.iter().all(|x| x.is_finite()));
        let f = v.frame;
        assert!(f.spacing.is_finite() && f.spacing.min_element() > 0.0);
        assert!(f.origin.is_finite() && f.min_voxel() > 0.0);
    }
}
