//! The corner cache of the lane sampler: each lane's last voxel corners, kept per slot of the
//! cell while the lane stays in its voxel (successive samples and bisection steps mostly do),
//! and loaded again only for the lanes that moved, grouped by the voxel they moved to.
//!
//! Invariant: for every lane marked loaded, `Corners8::corners[s]` holds the 8 corners of that
//! lane's voxel in slot `s`'s block, in the order of `crate::trilinear::corners`.

use crate::ray::RayPacket;
use crate::simd::{
    F8, LANES, bits, broadcast_lane, eq, gather_corners, mask, rotate_lanes, select, splat,
};

/// Cells with at most this many slots keep their lanes' last voxel corners (`Sampler8::cached`).
pub const CACHED: usize = 4;

/// A load whose lanes moved into at most this many voxels blends each voxel's corners into its
/// lanes; more take one gather of all lanes (chosen by measurement).
const GROUPS: usize = 3;

/// Room for the corner values a cell's lanes keep while they stay in their voxels; reused
/// from cell to cell (a caller keeps one per thread), so that no cell pays for clearing it.
pub struct Corners8 {
    pub(crate) corners: [[F8; 8]; CACHED],
}

impl Default for Corners8 {
    fn default() -> Self {
        Corners8 {
            corners: [[splat(0.0); 8]; CACHED],
        }
    }
}

/// Per lane, the block index (in f32, exact: blocks hold far fewer than 2^24 samples) of the
/// voxel holding `origin + dir * t` clamped into a cell at `lo` of extent `ext` (`last` is
/// `ext - 1`) in blocks of `side` samples a row, and the fractions inside it: the lane twin of
/// `trilinear::locate`. (Being exact small integers, the indices convert to integers by the
/// plain truncation, `fast_trunc_int`.)
#[inline(always)]
pub fn locate8(
    rays: &RayPacket,
    t: F8,
    lo: &[F8; 3],
    ext: &[F8; 3],
    last: &[F8; 3],
    side: F8,
) -> (F8, [F8; 3]) {
    let mut f = [splat(0.0); 3];
    let mut v = [splat(0.0); 3];
    for a in 0..3 {
        let p = rays.origin[a] + rays.dir[a] * t;
        // No lane is NaN (callers give lanes they do not want a finite point), so the plain
        // min and max give the scalar twin's clamps. `local` is at least 0, so its floor is
        // too (the scalar twin's clamp below 0 changes nothing either).
        let local = (p - lo[a]).fast_max(splat(0.0)).fast_min(ext[a]);
        v[a] = local.floor().fast_min(last[a]);
        f[a] = local - v[a];
    }
    (v[0] + side * (v[1] + side * v[2]), f)
}

/// Loads per lane the 8 corners of the voxel at block index `base` from each of `blocks` into
/// `corners`, for at least the lanes of `want`, and returns the lanes loaded.
///
/// Neighbouring rays often sample the same voxel (a packet's pixels are usually smaller than a
/// voxel), and often only some lanes move on: the lanes wanted then fall into a few voxels,
/// each loaded once and blended into the lanes in it (any lane in it, wanted or not, so that a
/// cache of the lanes' voxels stays right for all). Lanes spread over more voxels take one
/// gather of the wanted lanes, blended over the others' cached corners. (Always inlined:
/// called through slices it costs a tenth more.)
#[inline(always)]
pub fn load_voxels(
    blocks: &[&[f32]],
    side: usize,
    base: F8,
    want: u32,
    corners: &mut [[F8; 8]],
) -> u32 {
    let idx: [u32; LANES] = bytemuck::cast(base.fast_trunc_int());
    // The first wanted lane at each voxel leads its group. Comparing each lane with all
    // others at once, by rotations, is shorter than finding the groups one after another,
    // where each waits for the lanes the one before took.
    let mut later = 0u32;
    for r in 1..LANES {
        later |= bits(eq(base, rotate_lanes(base, r))) & (want << r);
    }
    let leaders = want & !later;
    let count = leaders.count_ones() as usize;
    if count <= GROUPS {
        // The first three leaders without a loop (a spare one is lane 7's group, unused):
        // the loops below then run a fixed number of times, and branch only once, on
        // `count`, where a loop's exit would be mispredicted once per slot.
        let r1 = leaders & leaders.wrapping_sub(1);
        let r2 = r1 & r1.wrapping_sub(1);
        let lanes = [leaders, r1, r2].map(|r| (r.trailing_zeros() as usize).min(LANES - 1));
        let groups = lanes.map(|l| (idx[l], bits(eq(base, broadcast_lane(base, l)))));
        match count {
            0 | 1 => blend_groups::<1>(blocks, side, &groups, corners),
            2 => blend_groups::<2>(blocks, side, &groups, corners),
            _ => blend_groups::<3>(blocks, side, &groups, corners),
        }
    } else {
        // The lanes wanted only, blended over the others' cached corners.
        let m = mask(want);
        for (c, block) in corners.iter_mut().zip(blocks) {
            let new = gather_corners(block, &idx, side, want);
            for (ck, nk) in c.iter_mut().zip(new) {
                *ck = select(m, nk, *ck);
            }
        }
        want
    }
}

/// Blends the corners of the first `G` of `groups` (voxel, lanes) into each slot's corners,
/// and returns the lanes they set: all lanes at those voxels, wanted or not.
#[inline(always)]
fn blend_groups<const G: usize>(
    blocks: &[&[f32]],
    side: usize,
    groups: &[(u32, u32); GROUPS],
    corners: &mut [[F8; 8]],
) -> u32 {
    // Each slot's corners are blended in registers and stored once, whole: a blend into
    // memory would compile to masked stores, which some x86 cores run microcoded, far slower
    // than a plain store.
    for (c, block) in corners.iter_mut().zip(blocks) {
        let mut v = *c;
        for &(voxel, lanes) in &groups[..G] {
            let m = mask(lanes);
            let new = crate::trilinear::corners(block, voxel as usize, side);
            for (vk, nk) in v.iter_mut().zip(new) {
                *vk = select(m, splat(nk), *vk);
            }
        }
        *c = v;
    }
    groups[..G].iter().fold(0, |m, &(_, lanes)| m | lanes)
}
