//! Any bytes as a MetaImage file: `read_metaimage` returns a volume or an error. The header may
//! name a data file; a relative name resolves beside the scratch file (the file itself among
//! them).
#![no_main]

use isocast::field::metaimage::read_metaimage;
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| {
    let path = scratch::file("mha");
    std::fs::write(&path, data).expect("the scratch file is written");
    if let Ok(v) = read_metaimage(&path, 16 << 20) {
        assert_eq!(v.data.len(), v.dims.element_product() as usize);
        assert!(v.data.iter().all(|x| x.is_finite()));
        assert!(v.spacing.is_finite() && v.spacing.min_element() > 0.0);
        assert!(v.origin.is_finite());
    }
});
