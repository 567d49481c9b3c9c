//! Trilinear interpolation and gradients on lanes: the 8-lane twins of `crate::trilinear`, in
//! its operation order (no fused multiply-adds), so that every lane gives the scalar result bit
//! for bit; and the gradient of a cell program, taken from the slot that decides its value.

use glam::Vec3;

use super::corners::{CACHED, Corners8, load_voxels, locate8};
use crate::cells::CellGrid;
use crate::csg::Op;
use crate::csg::lanes::decider8;
use crate::ray::RayPacket;
use crate::simd::{F8, eq, mask, select, splat};

/// The field's gradient in grid units at `t` along the rays of the lanes of `lanes`, which
/// all hit cell `cell`: the gradient of the slot that decides the cell's value there, as the
/// scalar `shade::normal` takes it, bit for bit. `room` holds the corners it loads. `None` for
/// a cell without a program (a solid cell) or with more slots than the corner cache keeps.
pub fn cell_gradient8(
    cells: &CellGrid,
    cell: u32,
    rays: &RayPacket,
    t: F8,
    lanes: u32,
    room: &mut Corners8,
) -> Option<[F8; 3]> {
    let (slots, prog) = (cells.cell_slots(cell), cells.program(cell));
    let n = slots.len();
    if n > CACHED || prog.is_empty() {
        return None;
    }
    // Other lanes sample at the ray origin, clamped into the cell like every point.
    let t = select(mask(lanes), t, splat(0.0));
    let (lo, hi) = (cells.lo[cell as usize], cells.hi[cell as usize]);
    let (ext, last) = (
        (hi - lo).to_array().map(splat),
        (hi - lo - Vec3::ONE).to_array().map(splat),
    );
    let side = splat(cells.side as f32);
    let (base, f) = locate8(rays, t, &lo.to_array().map(splat), &ext, &last, side);
    let mut blocks: [&[f32]; CACHED] = [&[]; CACHED];
    for (b, &slot) in blocks.iter_mut().zip(slots) {
        *b = cells.block(slot);
    }
    let corners = &mut room.corners[..n];
    load_voxels(&blocks[..n], cells.side, base, lanes, corners);
    Some(slot_gradient8(prog, corners, f))
}

/// Trilinear interpolation on lanes, in the scalar kernel's operation order.
#[inline(always)]
pub fn interpolate8(c: &[F8; 8], f: [F8; 3]) -> F8 {
    let x00 = c[0] + (c[1] - c[0]) * f[0];
    let x10 = c[2] + (c[3] - c[2]) * f[0];
    let x01 = c[4] + (c[5] - c[4]) * f[0];
    let x11 = c[6] + (c[7] - c[6]) * f[0];
    let y0 = x00 + (x10 - x00) * f[1];
    let y1 = x01 + (x11 - x01) * f[1];
    y0 + (y1 - y0) * f[2]
}

/// The gradient of a cell program on lanes at fractions `f` of the voxels whose slot corners
/// are `corners`: the gradient of the slot that decides the value, negated where the program
/// negates it (the lane twin of `shade::normal`'s gradient before scaling).
#[inline]
pub fn slot_gradient8(prog: &[Op], corners: &[[F8; 8]], f: [F8; 3]) -> [F8; 3] {
    let mut vals = [splat(0.0); CACHED];
    for (val, cs) in vals.iter_mut().zip(corners) {
        *val = interpolate8(cs, f);
    }
    let (decider, negated) = decider8(prog, &vals[..corners.len()]);
    let mut chosen = corners[0];
    for (s, cs) in corners.iter().enumerate().skip(1) {
        let take = eq(decider, splat(s as f32));
        for (ck, &sk) in chosen.iter_mut().zip(cs) {
            *ck = select(take, sk, *ck);
        }
    }
    gradient8(&chosen, f).map(|d| select(negated, -d, d))
}

/// The analytic gradient of the trilinear interpolant on lanes, the twin of
/// `trilinear::gradient` in its operation order.
#[inline(always)]
pub fn gradient8(c: &[F8; 8], f: [F8; 3]) -> [F8; 3] {
    let lerp = |a: F8, b: F8, t: F8| a + (b - a) * t;
    let [gx, gy, gz] = f;
    [
        lerp(
            lerp(c[1] - c[0], c[3] - c[2], gy),
            lerp(c[5] - c[4], c[7] - c[6], gy),
            gz,
        ),
        lerp(
            lerp(c[2] - c[0], c[3] - c[1], gx),
            lerp(c[6] - c[4], c[7] - c[5], gx),
            gz,
        ),
        lerp(
            lerp(c[4] - c[0], c[5] - c[1], gx),
            lerp(c[6] - c[2], c[7] - c[3], gx),
            gy,
        ),
    ]
}
