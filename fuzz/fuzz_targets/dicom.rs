//! Any bytes as a `.dcm` file (a single-frame slice or a multi-frame object):
//! `dicom::read_dicom` returns a volume or an error.
#![no_main]

use isocast::field::dicom::read_dicom;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| scratch::read_volume("dcm", data, |p, b| read_dicom(p, None, b)));
