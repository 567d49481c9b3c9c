//! Any bytes as a NIfTI-1 or NIfTI-2 file (plain, or gzip when they start like gzip):
//! `nifti::read_nifti` returns a volume or an error.
#![no_main]

use isocast::field::nifti::read_nifti;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| scratch::read_volume("nii", data, read_nifti));
