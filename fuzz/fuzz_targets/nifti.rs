//! Any bytes as a NIfTI-1 file (plain, or gzip when they start like gzip):
//! `nifti::read_nifti` returns a volume or an error.
#![no_main]

use isocast::field::nifti::read_nifti;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| {
    let path = scratch::file("nii");
    std::fs::write(&path, data).expect("the scratch file is written");
    if let Ok(v) = read_nifti(&path, 16 << 20) {
        assert_eq!(v.data.len(), v.dims.element_product() as usize);
        assert!(v.data.iter().all(|x| x.is_finite()));
    }
});
