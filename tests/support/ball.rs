//! The sphere both header formats' tests sample (NRRD, MetaImage): a grid with a non-unit
//! spacing and origin, the volume of its distances, the same field as a primitive scene, a
//! camera that sees it, and byte helpers.

use std::io::Write;

use glam::{DVec3, UVec3};
use isocast::field::{Frame, Volume};

pub const DIMS: [u32; 3] = [24, 22, 20];
pub const SPACING: [f64; 3] = [1.0, 1.25, 0.8];
pub const ORIGIN: [f64; 3] = [5.0, -2.0, 1.0];
pub const CENTRE: [f64; 3] = [17.0, 9.0, 11.0];

/// The distance to a sphere of radius 9 around `CENTRE`, sampled at the nodes of the grid with
/// `ORIGIN` and `SPACING` exactly as the primitive path samples it.
pub fn sphere() -> Volume {
    let (o, s, c) = (
        DVec3::from_array(ORIGIN),
        DVec3::from_array(SPACING),
        DVec3::from_array(CENTRE),
    );
    let mut data = vec![];
    for k in 0..DIMS[2] {
        for j in 0..DIMS[1] {
            for i in 0..DIMS[0] {
                let p = o + DVec3::new(i as f64, j as f64, k as f64) * s;
                data.push(((p - c).length() - 9.0) as f32);
            }
        }
    }
    Volume {
        dims: UVec3::from_array(DIMS),
        frame: Frame::new(o, s),
        data,
    }
}

pub const PRIMITIVE: &str = "[grid]\ndims = [24, 22, 20]\norigin = [5, -2, 1]\nspacing = [1, 1.25, 0.8]\n[fields]\nball = { sphere = { center = [17, 9, 11], radius = 9 } }\n";
pub const CAMERA: &[&str] = &[
    "--width", "40", "--height", "30", "--eye", "55,38,36", "--target", "17,9,11",
];

pub fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::GzEncoder::new(vec![], flate2::Compression::fast());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

pub fn le_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
