//! Any bytes as an OpenVDB file: `Vdb::from_bytes` returns a grid or an error, never a panic,
//! with the decoded tree held to a 16 MiB budget.
#![no_main]

use isocast::field::Vdb;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = Vdb::from_bytes(data, None, 16 << 20);
});
