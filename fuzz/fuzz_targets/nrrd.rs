//! Any bytes as an NRRD file: `read_nrrd` returns a volume or an error. The header may name
//! data files; relative names resolve beside the scratch file (the file itself among them).
#![no_main]

use isocast::field::nrrd::read_nrrd;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| scratch::read_volume("nrrd", data, read_nrrd));
