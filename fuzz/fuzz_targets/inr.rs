//! Any bytes as an INRIMAGE-4 file: `Volume::read_inr` returns a volume or an error.
#![no_main]

use isocast::field::Volume;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| scratch::read_volume("inr", data, Volume::read_inr));
