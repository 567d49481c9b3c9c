//! Any bytes as a raw volume, with a layout taken from the first bytes: `read_raw` returns a
//! volume or an error. Half the inputs get a layout whose dims fit the file's length, so the
//! decoding path is reached as often as the length check.
#![no_main]

use glam::{DVec3, UVec3};
use isocast::field::Volume;
use isocast::field::volume::{RawLayout, SampleType};
use libfuzzer_sys::fuzz_target;

mod scratch;

fuzz_target!(|data: &[u8]| {
    let [kind, flags, offset, x, y, z, body @ ..] = data else {
        return;
    };
    let sample = [
        SampleType::U8,
        SampleType::U16,
        SampleType::I16,
        SampleType::F32,
    ][*kind as usize % 4];
    let offset = *offset as u64;
    let dims = if flags & 2 == 0 {
        // Dims straight from the input, up to 2^16 per axis.
        let wide = |b: u8| u32::from(b) << (u32::from(flags >> 4) % 9);
        UVec3::new(wide(*x), wide(*y), wide(*z))
    } else {
        // x and y from the input, z what the body's length allows.
        let (x, y) = (2 + u32::from(*x % 16), 2 + u32::from(*y % 16));
        let samples = (body.len() as u64).saturating_sub(offset) / sample.bytes();
        UVec3::new(x, y, (samples / u64::from(x * y)) as u32)
    };
    let layout = RawLayout {
        dims,
        sample,
        big_endian: flags & 1 == 1,
        offset,
        spacing: DVec3::ONE,
    };
    let path = scratch::file("raw");
    std::fs::write(&path, body).expect("the scratch file is written");
    if let Ok(v) = Volume::read_raw(&path, &layout, 16 << 20) {
        assert_eq!(v.dims, dims);
        assert_eq!(v.data.len(), dims.element_product() as usize);
    }
});
