//! Any bytes as an INRIMAGE-4 file: `Volume::read_inr` returns a volume or an error.
#![no_main]

use isocast::field::Volume;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| {
    let path = scratch::file("inr");
    std::fs::write(&path, data).expect("the scratch file is written");
    if let Ok(v) = Volume::read_inr(&path, 16 << 20) {
        assert_eq!(v.data.len(), v.dims.element_product() as usize);
        assert!(v.data.iter().all(|x| x.is_finite()));
    }
});
