//! The sphere both header formats' tests sample (NRRD, MetaImage): a grid with a non-unit
//! spacing and origin, the volume of its distances, the same field as a primitive scene, a
//! camera that sees it, byte helpers, the checks a written file read back and every layout of
//! it rendered pass, and the check every reader of integer samples passes.

use std::io::Write;
use std::path::Path;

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

pub fn be_f64(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|&x| (x as f64).to_be_bytes()).collect()
}

/// `vol`'s samples as the LPS-style writers lay them out: the first index axis runs along −y,
/// the second along +x.
pub fn turned(vol: &Volume) -> Vec<f32> {
    let (nx, ny, nz) = (DIMS[0], DIMS[1], DIMS[2]);
    let mut turned = vec![];
    for k in 0..nz {
        for i in 0..nx {
            for a in 0..ny {
                turned.push(vol.value(i, ny - 1 - a, k));
            }
        }
    }
    turned
}

/// `back`, the volume file `name` read back, is `vol`: its dims, its frame and its samples bit
/// for bit.
pub fn assert_same_volume(back: &Volume, vol: &Volume, name: &str) {
    assert_eq!(back.dims, vol.dims, "{name}");
    assert_eq!(back.frame, vol.frame, "{name}");
    assert!(
        back.data
            .iter()
            .zip(&vol.data)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "{name}: samples bit for bit"
    );
}

/// The depth map of `PRIMITIVE` under `CAMERA`, rendered in `d`: what every layout of the
/// sphere must render.
pub fn primitive_depth(d: &Path) -> Vec<u32> {
    std::fs::write(d.join("prim.toml"), PRIMITIVE).unwrap();
    let want = super::depth_bits(d, "prim.toml", CAMERA);
    assert!(
        want.iter().any(|&b| f32::from_bits(b).is_finite()),
        "the sphere is seen"
    );
    want
}

/// Writes `files` in `d`; then each of them and each of `written` (files already there)
/// renders `want` as the one field of a scene, bit for bit.
pub fn each_renders(d: &Path, written: &[&str], files: &[(&str, Vec<u8>)], want: &[u32]) {
    for (name, bytes) in files {
        std::fs::write(d.join(name), bytes).unwrap();
    }
    let names = written.iter().copied().chain(files.iter().map(|(n, _)| *n));
    for name in names {
        let scene = super::one_field_scene(d, "file", name);
        assert_eq!(super::depth_bits(d, &scene, CAMERA), want, "{name}");
    }
}

/// Values each integer sample type is tested with, for unsigned and for signed types: a
/// byte's extremes and values whose bytes all differ in order.
pub const UNSIGNED: [i64; 8] = [0, 1, 2, 3, 100, 120, 126, 127];
pub const SIGNED: [i64; 8] = [-128, -2, -1, 0, 1, 2, 3, 127];

/// Each integer type (its name in the format, bytes, signed) in either byte order: the
/// 2×2×2 volume that `read(type, big_endian, samples)` writes around the samples and reads
/// back holds the values, in the unit frame.
pub fn every_integer_type_reads_back(
    types: &[(&str, usize, bool)],
    mut read: impl FnMut(&str, bool, Vec<u8>) -> Volume,
) {
    for &(ty, size, signed) in types {
        let want = if signed { &SIGNED } else { &UNSIGNED };
        for big in [false, true] {
            let mut bytes = Vec::new();
            for &v in want {
                let mut b = v.to_le_bytes()[..size].to_vec();
                if big {
                    b.reverse();
                }
                bytes.extend(b);
            }
            let vol = read(ty, big, bytes);
            let got: Vec<i64> = vol.data.iter().map(|&x| x as i64).collect();
            assert_eq!(&got[..], &want[..], "{ty} big={big}");
            assert_eq!(vol.frame, Frame::new(DVec3::ZERO, DVec3::ONE), "{ty}");
        }
    }
}
