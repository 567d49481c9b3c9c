//! The exact search (Marmitt et al. 2004, "Fast and accurate ray-voxel intersection
//! techniques for iso-surface ray tracing"), extended to CSG.
//!
//! The ray walks the cell voxel by voxel (a 3D DDA). Inside a voxel each field is trilinear,
//! so along the ray it is a cubic in `t`. Each field's cubic is split at the roots of its
//! derivative into monotone pieces, and every piece that changes sign gives one root, solved
//! by bisection to float precision. Between consecutive roots of all the fields no field
//! changes sign, so neither does the CSG value: the first point where the CSG value is `<= 0`
//! is the segment's start or one of those roots. Each root is tested in order with its field
//! set to exactly 0 and the others evaluated there; the first root where the program gives
//! `<= 0` is the hit (each voxel's start is tested too, since rounding can make neighbouring
//! voxels' cubics disagree in sign on their shared face). A sheet thinner than a voxel, made by CSG of two planes, is therefore
//! never stepped over, and two crossings of one field in a voxel are both seen.
//!
//! What it cannot see: a field that only touches zero (a double root) where float rounding
//! leaves its minimum a hair above zero.

use glam::Vec3;

use crate::csg;

use super::CellSampler;
use crate::ray::{GridRay, Hit};
use crate::trilinear;

/// Cells with more fields than this are solved with a heap-allocated scratch.
const INLINE_SLOTS: usize = 8;

/// A cubic `k[0] + k[1] s + k[2] s² + k[3] s³` in the voxel-local ray parameter `s`.
#[derive(Clone, Copy, Debug)]
pub struct Cubic(pub [f32; 4]);

impl Cubic {
    /// The trilinear field of `corners` (order 000, 100, 010, 110, 001, 101, 011, 111) along
    /// `p + s d`, with `p` in voxel-local coordinates.
    pub fn along(c: &[f32; 8], p: Vec3, d: Vec3) -> Cubic {
        let a = c[0];
        let b = c[1] - c[0];
        let cc = c[2] - c[0];
        let dd = c[4] - c[0];
        let e = c[3] - c[2] - c[1] + c[0];
        let f = c[5] - c[4] - c[1] + c[0];
        let g = c[6] - c[4] - c[2] + c[0];
        let h = c[7] - c[6] - c[5] - c[3] + c[1] + c[2] + c[4] - c[0];
        let (pu, pv, pw) = (p.x, p.y, p.z);
        let (du, dv, dw) = (d.x, d.y, d.z);
        let k0 = a
            + b * pu
            + cc * pv
            + dd * pw
            + e * pu * pv
            + f * pu * pw
            + g * pv * pw
            + h * pu * pv * pw;
        let k1 = b * du
            + cc * dv
            + dd * dw
            + e * (pu * dv + pv * du)
            + f * (pu * dw + pw * du)
            + g * (pv * dw + pw * dv)
            + h * (pu * pv * dw + pu * pw * dv + pv * pw * du);
        let k2 = e * du * dv
            + f * du * dw
            + g * dv * dw
            + h * (pu * dv * dw + pv * du * dw + pw * du * dv);
        let k3 = h * du * dv * dw;
        Cubic([k0, k1, k2, k3])
    }

    #[inline]
    pub fn at(&self, s: f32) -> f32 {
        let k = &self.0;
        ((k[3] * s + k[2]) * s + k[1]) * s + k[0]
    }

    /// The roots of the derivative strictly inside `(0, len)`, ascending.
    fn turning_points(&self, len: f32) -> ([f32; 2], usize) {
        let (a, b, c) = (3.0 * self.0[3], 2.0 * self.0[2], self.0[1]);
        let mut r = [0.0f32; 2];
        let mut n = 0;
        let mut push = |x: f32| {
            if x > 0.0 && x < len {
                r[n] = x;
                n += 1;
            }
        };
        if a == 0.0 {
            if b != 0.0 {
                push(-c / b);
            }
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                // The cancellation-free pair of quadratic roots.
                let q = -0.5 * (b + disc.sqrt().copysign(b));
                push(q / a);
                if q != 0.0 {
                    push(c / q);
                }
            }
        }
        if n == 2 && r[0] > r[1] {
            r.swap(0, 1);
        }
        (r, n)
    }

    /// Each sign change on `[0, len]` (a value `<= 0` counts as inside), ascending: for each
    /// monotone piece whose ends differ in sign, the point on the inside of the bisected
    /// bracket.
    pub fn sign_changes(&self, len: f32, out: &mut impl FnMut(f32)) {
        let (tp, n) = self.turning_points(len);
        let mut p = 0.0f32;
        let mut fp = self.at(p);
        for &q in tp[..n].iter().chain(std::iter::once(&len)) {
            let fq = self.at(q);
            if (fp <= 0.0) != (fq <= 0.0) {
                out(self.bisect(p, fp, q));
            }
            (p, fp) = (q, fq);
        }
    }

    /// Bisects `[lo, hi]`, whose ends differ in sign, until no float lies between its ends;
    /// returns the end that is inside.
    fn bisect(&self, mut lo: f32, flo: f32, mut hi: f32) -> f32 {
        let lo_inside = flo <= 0.0;
        // 2^-40 of a voxel is far below f32 resolution: the loop ends by the midpoint test.
        for _ in 0..40 {
            let m = 0.5 * (lo + hi);
            if m <= lo || m >= hi {
                break;
            }
            if (self.at(m) <= 0.0) == lo_inside {
                lo = m;
            } else {
                hi = m;
            }
        }
        if lo_inside { lo } else { hi }
    }
}

impl CellSampler<'_> {
    /// The exact first hit on `[t0, t1]`.
    pub(super) fn exact_hit(&self, ray: &GridRay, t0: f32, t1: f32) -> Option<Hit> {
        let hit = |t, entered_inside| {
            Some(Hit {
                t,
                cell: self.cell,
                entered_inside,
            })
        };
        if self.value(ray.origin + ray.dir * t0) <= 0.0 {
            return hit(t0, true);
        }
        let n = self.slots.len();
        if n > INLINE_SLOTS {
            let (mut c, mut r, mut v) = (
                vec![Cubic([0.0; 4]); n],
                vec![(0.0, 0); 3 * n],
                vec![0.0; n],
            );
            return self.exact_walk(ray, t0, t1, (&mut c, &mut r, &mut v));
        }
        // Working memory on the stack for the usual few fields.
        let mut c = [Cubic([0.0; 4]); INLINE_SLOTS];
        let mut r = [(0.0, 0); 3 * INLINE_SLOTS];
        let mut v = [0.0; INLINE_SLOTS];
        self.exact_walk(ray, t0, t1, (&mut c[..n], &mut r[..3 * n], &mut v[..n]))
    }

    fn exact_walk(
        &self,
        ray: &GridRay,
        t0: f32,
        t1: f32,
        (cubics, roots, vals): (&mut [Cubic], &mut [(f32, usize)], &mut [f32]),
    ) -> Option<Hit> {
        // The DDA in cell-local voxel coordinates.
        let o = ray.origin - self.lo;
        let d = ray.dir;
        let p0 = o + d * t0;
        let last = self.ext.as_ivec3() - glam::IVec3::ONE;
        let mut vox = [0i32; 3];
        let mut step = [0i32; 3];
        let mut next = [f32::INFINITY; 3];
        for a in 0..3 {
            let mut v = (p0[a].floor() as i32).clamp(0, last[a]);
            // On a voxel face and heading down: the ray is in the voxel below.
            if d[a] < 0.0 && v > 0 && p0[a] <= v as f32 {
                v -= 1;
            }
            vox[a] = v;
            if d[a] > 0.0 {
                step[a] = 1;
                next[a] = ((v + 1) as f32 - o[a]) / d[a];
            } else if d[a] < 0.0 {
                step[a] = -1;
                next[a] = (v as f32 - o[a]) / d[a];
            }
        }
        let side = self.cells.side;
        let mut ta = t0;
        loop {
            let tb = next[0].min(next[1]).min(next[2]).min(t1).max(ta);
            let base = vox[0] as usize + side * (vox[1] as usize + side * vox[2] as usize);
            let v = glam::Vec3::new(vox[0] as f32, vox[1] as f32, vox[2] as f32);
            let p = o + d * ta - v;
            for (cubic, &slot) in cubics.iter_mut().zip(self.slots) {
                let c = trilinear::corners(self.cells.block(slot), base, side);
                *cubic = Cubic::along(&c, p, d);
            }
            if let Some(s) = self.first_root_inside(cubics, roots, vals, tb - ta) {
                return Some(Hit {
                    t: (ta + s).clamp(t0, t1),
                    cell: self.cell,
                    entered_inside: false,
                });
            }
            if tb >= t1 {
                return None;
            }
            let a = if next[0] <= next[1] && next[0] <= next[2] {
                0
            } else if next[1] <= next[2] {
                1
            } else {
                2
            };
            vox[a] += step[a];
            if vox[a] < 0 || vox[a] > last[a] {
                return None;
            }
            let face = vox[a] + i32::from(step[a] > 0);
            next[a] = (face as f32 - o[a]) / d[a];
            ta = tb;
        }
    }

    /// The first root of any field on `[0, len]` where the CSG program is `<= 0`.
    fn first_root_inside(
        &self,
        cubics: &[Cubic],
        roots: &mut [(f32, usize)],
        vals: &mut [f32],
        len: f32,
    ) -> Option<f32> {
        // The voxel's start first: the previous voxel ended outside by its own cubics, but
        // rounding may put this voxel's start inside (a surface through the shared face).
        for (v, c) in vals.iter_mut().zip(cubics) {
            *v = c.0[0];
        }
        if csg::run_value(self.prog, vals) <= 0.0 {
            return Some(0.0);
        }
        // Roots of every field, as (s, slot); at most three per field.
        let mut count = 0;
        for (k, c) in cubics.iter().enumerate() {
            c.sign_changes(len, &mut |s| {
                roots[count] = (s, k);
                count += 1;
            });
        }
        let roots = &mut roots[..count];
        if roots.is_empty() {
            return None;
        }
        // A lone field: its first sign change is an entry, since the segment starts outside.
        if self.prog.len() == 1 {
            return Some(roots[0].0);
        }
        roots.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        for &(s, k) in roots.iter() {
            for (j, (v, c)) in vals.iter_mut().zip(cubics).enumerate() {
                *v = if j == k { 0.0 } else { c.at(s) };
            }
            if csg::run_value(self.prog, vals) <= 0.0 {
                return Some(s);
            }
        }
        None
    }
}
