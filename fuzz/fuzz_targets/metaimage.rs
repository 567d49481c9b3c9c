//! Any bytes as a MetaImage file: `read_metaimage` returns a volume or an error. The header may
//! name a data file; a relative name resolves beside the scratch file (the file itself among
//! them).
#![no_main]

use isocast::field::metaimage::read_metaimage;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| scratch::read_volume("mha", data, read_metaimage));
