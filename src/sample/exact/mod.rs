//! The exact search (Marmitt et al. 2004, "Fast and accurate ray-voxel intersection
//! techniques for iso-surface ray tracing"), extended to CSG; its 8-lane twin is [`lanes`].
//!
//! The ray walks the cell voxel by voxel (a 3D DDA). Inside a voxel each field is trilinear,
//! so along the ray it is a cubic in `t`. Each field's cubic is split at the roots of its
//! derivative into monotone pieces, and every piece that changes sign gives one root, narrowed
//! by [`Cubic::root`] to `ROOT_TOL` of the piece. Between consecutive roots of all the fields
//! no field changes sign, so neither does the CSG value: the first point where the CSG value is
//! `<= 0` is the segment's start or one of those roots. Each root is tested with its field set
//! to exactly 0 and the others evaluated there; the smallest root where the program gives
//! `<= 0` is the hit (each voxel's start is tested too, since rounding can make neighbouring
//! voxels' cubics disagree in sign on their shared face). A sheet thinner than a voxel, made by
//! CSG of two planes, is therefore never stepped over, and two crossings of one field in a
//! voxel are both seen.
//!
//! What cannot hold a root is skipped: the walk starts where the cell's gradient bound stops
//! proving the ray outside ([`super::Skip::reach`]), and voxels whose open bit is clear
//! (`CellGrid::open`: their corner ranges prove the program positive) are stepped over unread.
//!
//! What it cannot see: a field that only touches zero (a double root) where float rounding
//! leaves its minimum a hair above zero.

pub mod lanes;

use std::ops::{Add, Mul, Sub};

use glam::Vec3;

use crate::csg::{self, Op};

use super::{CellSampler, Skip};
use crate::ray::{GridRay, Hit};
use crate::trilinear;

/// Steps of [`Cubic::root`] at most: a fourth of them bisect.
pub const ROOT_STEPS: u32 = 80;

/// [`Cubic::root`] stops when its bracket is this fraction of the piece it started from (or
/// when no float lies inside): a millionth of a voxel or less.
pub const ROOT_TOL: f32 = 1.0 / (1 << 20) as f32;

/// Cells with more fields than this are solved with a heap-allocated scratch.
const INLINE_SLOTS: usize = 8;

/// The coefficients in `s` of the trilinear field of corners `c` along `p + s d`, for `f32`
/// and for lanes alike: the scalar search and its lane twin share this one definition, and so
/// its operation order.
#[inline(always)]
pub(crate) fn cubic_along<T>(c: &[T; 8], p: [T; 3], d: [T; 3]) -> [T; 4]
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<Output = T>,
{
    let a = c[0];
    let b = c[1] - c[0];
    let cc = c[2] - c[0];
    let dd = c[4] - c[0];
    let e = c[3] - c[2] - c[1] + c[0];
    let f = c[5] - c[4] - c[1] + c[0];
    let g = c[6] - c[4] - c[2] + c[0];
    let h = c[7] - c[6] - c[5] - c[3] + c[1] + c[2] + c[4] - c[0];
    let [pu, pv, pw] = p;
    let [du, dv, dw] = d;
    let k0 =
        a + b * pu + cc * pv + dd * pw + e * pu * pv + f * pu * pw + g * pv * pw + h * pu * pv * pw;
    let k1 = b * du
        + cc * dv
        + dd * dw
        + e * (pu * dv + pv * du)
        + f * (pu * dw + pw * du)
        + g * (pv * dw + pw * dv)
        + h * (pu * pv * dw + pu * pw * dv + pv * pw * du);
    let k2 =
        e * du * dv + f * du * dw + g * dv * dw + h * (pu * dv * dw + pv * du * dw + pw * du * dv);
    let k3 = h * du * dv * dw;
    [k0, k1, k2, k3]
}

/// The cubic `k` at `s` by Horner's rule, for `f32` and lanes alike.
#[inline(always)]
pub(crate) fn horner<T>(k: &[T; 4], s: T) -> T
where
    T: Copy + Add<Output = T> + Mul<Output = T>,
{
    ((k[3] * s + k[2]) * s + k[1]) * s + k[0]
}

/// A cubic `k[0] + k[1] s + k[2] s² + k[3] s³` in the voxel-local ray parameter `s`.
#[derive(Clone, Copy, Debug)]
pub struct Cubic(pub [f32; 4]);

impl Cubic {
    /// The trilinear field of `corners` (order 000, 100, 010, 110, 001, 101, 011, 111) along
    /// `p + s d`, with `p` in voxel-local coordinates.
    pub fn along(c: &[f32; 8], p: Vec3, d: Vec3) -> Cubic {
        Cubic(cubic_along(c, p.to_array(), d.to_array()))
    }

    #[inline]
    pub fn at(&self, s: f32) -> f32 {
        horner(&self.0, s)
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

    /// The cubic's monotone pieces on `[0, len]`: the breakpoints `0 <= q1 <= q2 <= len` (the
    /// turning points inside, the missing ones replaced by `len`, which leaves empty pieces)
    /// and the cubic's values at them. A piece whose ends differ in sign (a value `<= 0`
    /// counts as inside) holds exactly one sign change.
    pub fn pieces(&self, len: f32) -> ([f32; 4], [f32; 4]) {
        let (tp, n) = self.turning_points(len);
        let q = [
            0.0,
            if n >= 1 { tp[0] } else { len },
            if n >= 2 { tp[1] } else { len },
            len,
        ];
        (q, q.map(|x| self.at(x)))
    }

    /// Whether the piece from `q[j]` to `q[j + 1]` changes sign.
    #[inline]
    pub fn changes(f: &[f32; 4], j: usize) -> bool {
        (f[j] <= 0.0) != (f[j + 1] <= 0.0)
    }

    /// The first sign change on `[0, len]`: the inside end of the narrowed bracket of the
    /// first piece whose ends differ in sign, or with `any` the inside end of the piece itself.
    pub fn first_sign_change(&self, len: f32, any: bool) -> Option<f32> {
        let (q, f) = self.pieces(len);
        let j = (0..3).find(|&j| Self::changes(&f, j))?;
        Some(match (any, f[j] <= 0.0) {
            (true, true) => q[j],
            (true, false) => q[j + 1],
            _ => self.root(q[j], f[j], q[j + 1], f[j + 1]),
        })
    }

    /// The derivative at `s`.
    #[inline]
    pub fn slope(&self, s: f32) -> f32 {
        let k = &self.0;
        (3.0 * k[3] * s + 2.0 * k[2]) * s + k[1]
    }

    /// Narrows `[lo, hi]`, whose ends differ in sign (`flo` and `fhi` the values there),
    /// until it is at most [`ROOT_TOL`] of its first width or no float lies between its ends;
    /// returns the end that is inside. Each step evaluates a Newton estimate (the secant at
    /// first), then probes just past the next estimate on the far side, which closes the
    /// bracket around a simple root in a step or two; every fourth step bisects instead, so
    /// that within [`ROOT_STEPS`] the bracket has halved at least 20 times whatever the shape.
    pub fn root(&self, mut lo: f32, flo: f32, mut hi: f32, fhi: f32) -> f32 {
        let lo_inside = flo <= 0.0;
        let tol = (hi - lo) * ROOT_TOL;
        let mut x = lo + (hi - lo) * (flo / (flo - fhi));
        for i in 0..ROOT_STEPS {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi || hi - lo <= tol {
                break;
            }
            let m = if i % 4 == 3 || !(x > lo && x < hi) {
                mid
            } else {
                x
            };
            let fm = self.at(m);
            let low = (fm <= 0.0) == lo_inside;
            if low {
                lo = m;
            } else {
                hi = m;
            }
            x = m - fm / self.slope(m);
            let half = 0.5 * (lo + hi);
            let y = if low {
                min_ps(x + tol, half)
            } else {
                max_ps(x - tol, half)
            };
            if y > lo && y < hi && hi - lo > tol {
                if (self.at(y) <= 0.0) == lo_inside {
                    lo = y;
                } else {
                    hi = y;
                }
            }
        }
        if lo_inside { lo } else { hi }
    }
}

/// `a < b ? a : b`: the lanes' minimum (`F8::fast_min`) in scalar form, so that both pick the
/// same one of two equal values (`-0.0` and `0.0`).
#[inline(always)]
pub(crate) fn min_ps(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `a > b ? a : b`: the lanes' maximum (`F8::fast_max`) in scalar form.
#[inline(always)]
pub(crate) fn max_ps(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// The smallest and largest of a voxel's 8 corner values: the trilinear field stays between
/// them in the whole voxel (the cells' open-voxel bits are made from these).
#[inline(always)]
pub(crate) fn corner_range(c: &[f32; 8]) -> (f32, f32) {
    let (mut lo, mut hi) = (c[0], c[0]);
    for &x in &c[1..] {
        lo = min_ps(lo, x);
        hi = max_ps(hi, x);
    }
    (lo, hi)
}

/// Working memory of one walk, a slot each: the cubics and the fields' values at a point.
struct Work<'w> {
    cubics: &'w mut [Cubic],
    vals: &'w mut [f32],
}

impl CellSampler<'_> {
    /// The exact first hit on `[t0, t1]` (with `any`, see `SampleSettings::any_hit`).
    pub(super) fn exact_hit(&self, ray: &GridRay, t0: f32, t1: f32, any: bool) -> Option<Hit> {
        let v0 = self.value(ray.origin + ray.dir * t0);
        if v0 <= 0.0 {
            return Some(Hit {
                t: t0,
                cell: self.cell,
                entered_inside: true,
            });
        }
        // The cell's gradient bound proves the ray outside for a while: the walk starts there.
        let c = self.cell as usize;
        let skip = Skip::new(
            self.cells.gradient_bound[c],
            ray.origin.to_array(),
            ray.dir.to_array(),
            t0,
            t1,
            1.0,
            self.cells.hi[c].max_element(),
        );
        let reach = skip.reach(v0);
        let t0 = t0 + reach;
        if t0 >= t1 && reach > 0.0 {
            return None;
        }
        let n = self.slots.len();
        if n > INLINE_SLOTS {
            let (mut k, mut v) = (vec![Cubic([0.0; 4]); n], vec![0.0; n]);
            let w = Work {
                cubics: &mut k,
                vals: &mut v,
            };
            return self.exact_walk(ray, t0, t1, w, any);
        }
        // Working memory on the stack for the usual few fields.
        let (mut k, mut v) = ([Cubic([0.0; 4]); INLINE_SLOTS], [0.0; INLINE_SLOTS]);
        let w = Work {
            cubics: &mut k[..n],
            vals: &mut v[..n],
        };
        self.exact_walk(ray, t0, t1, w, any)
    }

    fn exact_walk(&self, ray: &GridRay, t0: f32, t1: f32, w: Work, any: bool) -> Option<Hit> {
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
        let cell = self.cells.grid.cell as usize;
        let open = self.cells.open_bits(self.cell);
        let mut ta = t0;
        loop {
            let tb = max_ps(min_ps(min_ps(min_ps(next[0], next[1]), next[2]), t1), ta);
            // A voxel whose corner ranges prove the program positive everywhere in it holds no
            // surface (its open bit is clear): it is stepped over unread.
            let bit = vox[0] as usize + cell * (vox[1] as usize + cell * vox[2] as usize);
            if open[bit / 64] & (1 << (bit % 64)) != 0 {
                let base = vox[0] as usize + side * (vox[1] as usize + side * vox[2] as usize);
                let v = glam::Vec3::new(vox[0] as f32, vox[1] as f32, vox[2] as f32);
                let p = o + d * ta - v;
                for (cubic, &slot) in w.cubics.iter_mut().zip(self.slots) {
                    let c = trilinear::corners(self.cells.block(slot), base, side);
                    *cubic = Cubic::along(&c, p, d);
                }
                if let Some(s) = self.first_root_inside(w.cubics, w.vals, tb - ta, any) {
                    return Some(Hit {
                        t: (ta + s).clamp(t0, t1),
                        cell: self.cell,
                        entered_inside: false,
                    });
                }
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

    /// The first root of any field on `[0, len]` where the CSG program is `<= 0`: the smallest
    /// such root, which is the first in order.
    fn first_root_inside(
        &self,
        cubics: &[Cubic],
        vals: &mut [f32],
        len: f32,
        any: bool,
    ) -> Option<f32> {
        // The voxel's start first: the previous voxel ended outside by its own cubics, but
        // rounding may put this voxel's start inside (a surface through the shared face).
        for (v, c) in vals.iter_mut().zip(cubics) {
            *v = c.0[0];
        }
        if csg::run_value(self.prog, vals) <= 0.0 {
            return Some(0.0);
        }
        // A lone field: its first sign change is an entry, since the segment starts outside.
        if let [Op(s)] = self.prog {
            return cubics[*s as usize].first_sign_change(len, any);
        }
        let mut best = f32::INFINITY;
        for (k, c) in cubics.iter().enumerate() {
            let (q, f) = c.pieces(len);
            for j in 0..3 {
                // A piece starting at or after the best root so far cannot better it.
                if !Cubic::changes(&f, j) || q[j] >= best {
                    continue;
                }
                let s = c.root(q[j], f[j], q[j + 1], f[j + 1]);
                if s >= best {
                    continue;
                }
                for (i, (v, ci)) in vals.iter_mut().zip(cubics).enumerate() {
                    *v = if i == k { 0.0 } else { ci.at(s) };
                }
                if csg::run_value(self.prog, vals) <= 0.0 {
                    best = s;
                }
            }
        }
        (best < f32::INFINITY).then_some(best)
    }
}
