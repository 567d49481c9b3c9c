//! The frustum of a tile of primary rays: a region from the eye that holds every one of
//! them, so that a structure can find, once per tile, the node where all of the tile's packet
//! walks may start (`Accel::entry`).
//!
//! The rays of an image column share the eye and lie in one plane through it (their
//! directions are `forward + x right + y up` for the column's `x`, normalised, then mapped
//! linearly to grid space), and so do the rays of an image row. A tile's rays lie between the
//! planes of its first and last columns and of its first and last rows: the intersection of
//! the four half-spaces, which [`PrimaryRays`](super::packet::PrimaryRays) finds from normals
//! made once a frame, per column and per row, from the image's far corners (well apart, so
//! that f32 normals are accurate). [`Frustum::may_meet`] is conservative: a box it rules out
//! lies farther outside the region than the rounding of any ray's f32 direction, origin and
//! clip can reach, so no ray of the tile has a non-empty clipped range in it. A tile one
//! pixel wide makes a slab around one plane, which still holds its rays.

use glam::Vec3;
use wide::f32x4;

/// Grid units any ray of the tile may stray outside the cone by rounding, at the eye, and per
/// grid unit of distance from it. A ray's f32 direction is within a few ulps (about 1e-7
/// relative) of its exact one, its clip to a box rounds `t` to about as much, and the planes'
/// f32 normals and the test's f32 products round to a few times that: all far below these.
const SLACK_ABS: f32 = 1e-2;
const SLACK_REL: f32 = 1e-5;

/// The four side planes of a tile's cone of rays, through its common origin.
#[derive(Clone, Copy, Debug)]
pub struct Frustum {
    pub origin: Vec3,
    /// The planes' unit inward normals by axis, a plane a lane: a point `x` of the cone has
    /// `n · (x - origin) >= 0` for each.
    pub normals: [f32x4; 3],
}

impl Frustum {
    /// The region `n · (x - origin) >= 0` for each of the unit `normals` (a zero normal
    /// rules nothing out).
    pub fn new(origin: Vec3, normals: [Vec3; 4]) -> Frustum {
        let axis = |a: usize| f32x4::from(normals.map(|n| n[a]));
        Frustum {
            origin,
            normals: [axis(0), axis(1), axis(2)],
        }
    }

    /// Whether some ray of the cone may pass box `[lo, hi]` (false only where none can, by a
    /// margin). Per plane, the largest `n · (x - origin)` over the box is the sum over axes of
    /// the larger of the two faces' products. A box of no cells, with infinite corners, is met
    /// by none or by all, never wrongly ruled out.
    #[inline]
    pub fn may_meet(&self, [lo, hi]: [Vec3; 2]) -> bool {
        let (lo, hi) = (lo - self.origin, hi - self.origin);
        let far = lo.abs().max(hi.abs()).max_element();
        let mut most = f32x4::splat(0.0);
        for a in 0..3 {
            let n = self.normals[a];
            most += (n * f32x4::splat(lo[a])).max(n * f32x4::splat(hi[a]));
        }
        let slack = f32x4::splat(-(SLACK_ABS + SLACK_REL * far));
        most.simd_ge(slack).to_bitmask() == 0b1111
    }
}

/// The unit normal of the plane through the eye that holds directions `a` and `b` (found in
/// f64), facing `towards`; the zero vector where `a` and `b` are parallel.
pub fn plane_normal(a: Vec3, b: Vec3, towards: Vec3) -> Vec3 {
    let n = a.as_dvec3().cross(b.as_dvec3()).normalize_or_zero();
    let n = if n.dot(towards.as_dvec3()) < 0.0 {
        -n
    } else {
        n
    };
    n.as_vec3()
}
