//! Trilinear interpolation inside one cell block (SPEC 1: the field between nodes is the
//! trilinear interpolant of the voxel's 8 nodes). Scalar reference versions; the 8-lane
//! kernels are checked against these lane by lane.
//!
//! Cell-local coordinates run from 0 to the cell's extent in voxels. A point on a voxel face
//! belongs to the voxel below it only at the cell's far end, so every point of the closed
//! cell has a voxel, and the interpolant is continuous across voxel faces either way.

use glam::{UVec3, Vec3};

/// The block index of the voxel's low corner, and the fractions inside the voxel.
#[inline]
pub fn locate(local: Vec3, ext: UVec3, side: usize) -> (usize, Vec3) {
    let v = local
        .floor()
        .max(Vec3::ZERO)
        .as_uvec3()
        .min(ext - UVec3::ONE);
    let f = local - v.as_vec3();
    (
        v.x as usize + side * (v.y as usize + side * v.z as usize),
        f,
    )
}

/// The 8 node values of the voxel at `base`, in the order (x, y, z) = 000, 100, 010, 110,
/// 001, 101, 011, 111. (Always inlined: returned through memory, the 8 scalar stores and the
/// vector reload that follows stall on store forwarding.)
#[inline(always)]
pub fn corners(block: &[f32], base: usize, side: usize) -> [f32; 8] {
    // Two bounds checks, one per z layer: each layer's four corners lie in one run of
    // `side + 2` values.
    let s2 = side * side;
    let z0 = &block[base..][..side + 2];
    let z1 = &block[base + s2..][..side + 2];
    [
        z0[0],
        z0[1],
        z0[side],
        z0[side + 1],
        z1[0],
        z1[1],
        z1[side],
        z1[side + 1],
    ]
}

#[inline]
pub fn interpolate(c: &[f32; 8], f: Vec3) -> f32 {
    let x00 = c[0] + (c[1] - c[0]) * f.x;
    let x10 = c[2] + (c[3] - c[2]) * f.x;
    let x01 = c[4] + (c[5] - c[4]) * f.x;
    let x11 = c[6] + (c[7] - c[6]) * f.x;
    let y0 = x00 + (x10 - x00) * f.y;
    let y1 = x01 + (x11 - x01) * f.y;
    y0 + (y1 - y0) * f.z
}

/// The analytic gradient of the trilinear interpolant, per grid unit.
#[inline]
pub fn gradient(c: &[f32; 8], f: Vec3) -> Vec3 {
    let (gx, gy, gz) = (f.x, f.y, f.z);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let dx = lerp(
        lerp(c[1] - c[0], c[3] - c[2], gy),
        lerp(c[5] - c[4], c[7] - c[6], gy),
        gz,
    );
    let dy = lerp(
        lerp(c[2] - c[0], c[3] - c[1], gx),
        lerp(c[6] - c[4], c[7] - c[5], gx),
        gz,
    );
    let dz = lerp(
        lerp(c[4] - c[0], c[5] - c[1], gx),
        lerp(c[6] - c[2], c[7] - c[3], gx),
        gy,
    );
    Vec3::new(dx, dy, dz)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_nodes_and_linear_fields() {
        // f = 1 + 2x - 3y + 0.5z is trilinear: interpolation and gradient are exact.
        let side = 3;
        let mut block = vec![0.0; 27];
        for z in 0..3 {
            for y in 0..3 {
                for x in 0..3 {
                    block[x + 3 * (y + 3 * z)] =
                        1.0 + 2.0 * x as f32 - 3.0 * y as f32 + 0.5 * z as f32;
                }
            }
        }
        for p in [
            Vec3::new(0.25, 1.5, 0.75),
            Vec3::new(2.0, 2.0, 2.0),
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 1.999),
        ] {
            let (base, f) = locate(p, UVec3::splat(2), side);
            let c = corners(&block, base, side);
            let want = 1.0 + 2.0 * p.x - 3.0 * p.y + 0.5 * p.z;
            assert!((interpolate(&c, f) - want).abs() < 1e-5, "{p}");
            assert!((gradient(&c, f) - Vec3::new(2.0, -3.0, 0.5)).length() < 1e-5);
        }
    }
}
