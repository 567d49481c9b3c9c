//! The exact search on 8 lanes: the twin of [`super`]'s scalar search, bit for bit.
//!
//! Each lane walks its own voxels of the cell; every step of the loop takes the current voxel
//! of all lanes still walking at once: the open-voxel bits that let a voxel without surface be
//! stepped over unread, and where any lane needs it the corners in one gather per slot, the
//! cubics, their monotone pieces and the narrowing of the pieces that change sign. Lanes retire as
//! they hit or leave the cell. Every value is computed in the scalar twin's operation order
//! (no fused multiply-adds; `fast_min`/`fast_max` against `min_ps`/`max_ps`), and each lane's
//! control flow is the scalar one's, so the results agree to the bit. The CSG value comes
//! through the cell's form (`Eval`, chosen by `first_hit_x8`), in the interpreter's order; the
//! gradient at each hit is handed over to the renderer from the hit voxel's corners.

use super::{ROOT_STEPS, ROOT_TOL, cubic_along, horner};
use crate::csg::Op;
use crate::ray::{PacketHits, RayPacket};
use crate::sample::corners::CACHED;
use crate::sample::lanes::interpolate8;
use crate::sample::packet::{CellLanes, Eval, Skip8};
use crate::simd::{
    F8, LANES, arr, bits, eq, gather_corners, ge, le, lt, mask, select, splat, word_bits,
};

/// A cubic on lanes, the twin of [`super::Cubic`].
#[derive(Clone, Copy)]
pub struct Cubic8(pub [F8; 4]);

impl Cubic8 {
    /// The twin of [`super::Cubic::along`]: the same definition on lanes.
    #[inline(always)]
    pub fn along(c: &[F8; 8], p: [F8; 3], d: [F8; 3]) -> Cubic8 {
        Cubic8(cubic_along(c, p, d))
    }

    #[inline(always)]
    pub fn at(&self, s: F8) -> F8 {
        horner(&self.0, s)
    }

    /// The twin of [`super::Cubic::pieces`]: breakpoints and values.
    #[inline(always)]
    pub fn pieces(&self, len: F8) -> ([F8; 4], [F8; 4]) {
        let zero = splat(0.0);
        let (a, b, c) = (splat(3.0) * self.0[3], splat(2.0) * self.0[2], self.0[1]);
        let inside = |x: F8| lt(zero, x) & lt(x, len);
        let flat = eq(a, zero);
        // a == 0: the one root of the linear derivative.
        let lin = -c / b;
        let lin_ok = flat & !eq(b, zero) & inside(lin);
        // Otherwise the cancellation-free pair of quadratic roots, in the scalar push order.
        let disc = b * b - splat(4.0) * a * c;
        let real = !flat & ge(disc, zero);
        let q = splat(-0.5) * (b + (disc.sqrt().abs() | (b & splat(-0.0))));
        let x1 = q / a;
        let x2 = c / q;
        let ok1 = real & inside(x1);
        let ok2 = real & !eq(q, zero) & inside(x2);
        // The first and second roots pushed, then sorted when there are two.
        let first_ok = lin_ok | ok1 | ok2;
        let first = select(lin_ok, lin, select(ok1, x1, x2));
        let two = ok1 & ok2;
        let swap = two & lt(x2, x1);
        let r0 = select(swap, x2, first);
        let r1 = select(swap, x1, x2);
        let q = [zero, select(first_ok, r0, len), select(two, r1, len), len];
        (q, q.map(|x| self.at(x)))
    }

    #[inline(always)]
    pub fn slope(&self, s: F8) -> F8 {
        let k = &self.0;
        (splat(3.0) * k[3] * s + splat(2.0) * k[2]) * s + k[1]
    }

    /// The twin of [`super::Cubic::root`] for the lanes of `run`: each lane takes the scalar
    /// loop's steps and stops where it would.
    #[inline(always)]
    pub fn root(&self, mut lo: F8, flo: F8, mut hi: F8, fhi: F8, mut run: F8) -> F8 {
        let zero = splat(0.0);
        let half = splat(0.5);
        let lo_inside = le(flo, zero);
        let tol = (hi - lo) * splat(ROOT_TOL);
        let mut x = lo + (hi - lo) * (flo / (flo - fhi));
        for i in 0..ROOT_STEPS {
            let mid = half * (lo + hi);
            run &= !(le(mid, lo) | ge(mid, hi) | le(hi - lo, tol));
            if bits(run) == 0 {
                break;
            }
            let m = if i % 4 == 3 {
                mid
            } else {
                select(lt(lo, x) & lt(x, hi), x, mid)
            };
            let fm = self.at(m);
            // Inside at `m` as the low end is: the low end moves.
            let low = !(le(fm, zero) ^ lo_inside);
            lo = select(run & low, m, lo);
            hi = select(run & !low, m, hi);
            x = select(run, m - fm / self.slope(m), x);
            let mid = half * (lo + hi);
            let y = select(low, (x + tol).fast_min(mid), (x - tol).fast_max(mid));
            let probe = run & lt(lo, y) & lt(y, hi) & lt(tol, hi - lo);
            if bits(probe) != 0 {
                let low = !(le(self.at(y), zero) ^ lo_inside);
                lo = select(probe & low, y, lo);
                hi = select(probe & !low, y, hi);
            }
        }
        select(lo_inside, lo, hi)
    }
}

/// Whether a piece's ends differ in sign, per lane.
#[inline(always)]
fn changes(f: &[F8; 4], j: usize) -> F8 {
    let zero = splat(0.0);
    le(f[j], zero) ^ le(f[j + 1], zero)
}

/// The exact first hit in cell `c` (at most `N` slots, with a program) of the lanes of
/// `want` over their segments `[a, b]` (with `any`, see `SampleSettings::any_hit`).
///
/// Cells of at most [`CACHED`] slots hand the gradient at each hit over (`graded`), as
/// `gradient_normals8` would find it from scratch, bit for bit, from the corners of the hit
/// voxels gathered once more while the cell's blocks are at hand, so that the renderer does
/// not locate and load them again for normals.
pub(in crate::sample) fn exact_x8<const N: usize, E: Eval>(
    c: &CellLanes<N>,
    e: E,
    rays: &RayPacket,
    (a, b): (F8, F8),
    want: u32,
    any: bool,
) -> PacketHits {
    let (cells, cell, prog) = (c.cells, c.cell, c.prog);
    let blocks = c.blocks();
    let (n, side) = (blocks.len(), c.side);
    let zero = splat(0.0);
    let one = splat(1.0);
    // Lanes not wanted get the segment [0, 0], so that all their points are finite.
    let wm = mask(want);
    let (t0, t1) = (select(wm, a, zero), select(wm, b, zero));
    let (lo, last, side_f) = (c.lo, c.last, c.side_f);

    // The segment's start, as `CellSampler::value` takes it.
    let (base0, f0) = c.locate(rays, t0);
    let idx0: [u32; LANES] = bytemuck::cast(base0.fast_trunc_int());
    let mut vals = [zero; N];
    for (v, bl) in vals.iter_mut().zip(blocks) {
        *v = interpolate8(&gather_corners(bl, &idx0, side, want), f0);
    }
    let value = e.run(|s| vals[s]);
    let entered = bits(le(value, zero)) & want;
    let mut out = PacketHits {
        t: arr(t0),
        hit: entered,
        cell: [cell; LANES],
        entered,
        graded: 0,
        grad: [zero; 3],
    };
    // The cell's gradient bound proves each lane outside for a while: its walk starts there.
    let skip = Skip8::new(
        cells.gradient_bound[cell as usize],
        rays,
        t0,
        t1,
        one,
        cells.hi[cell as usize].max_element(),
    );
    let reach = skip.reach(value);
    let start = t0;
    let t0 = t0 + reach;
    let past = bits(ge(t0, t1) & lt(zero, reach));
    let mut walking = want & !entered & !past;
    if walking == 0 {
        hand_over(c, e, rays, &mut out, start);
        return out;
    }

    // The DDA in cell-local voxel coordinates, as in the scalar walk.
    let o: [F8; 3] = std::array::from_fn(|k| rays.origin[k] - lo[k]);
    let d = rays.dir;
    let mut vox = [zero; 3];
    let mut step = [zero; 3];
    let mut next = [splat(f32::INFINITY); 3];
    for k in 0..3 {
        let p0 = o[k] + d[k] * t0;
        // `floor as i32` then the clamp, for every finite value the walk meets.
        let mut v = p0.floor().fast_max(zero).fast_min(last[k]);
        let down = lt(d[k], zero);
        let up = lt(zero, d[k]);
        v = select(down & lt(zero, v) & le(p0, v), v - one, v);
        vox[k] = v;
        step[k] = select(up, one, select(down, -one, zero));
        let face = select(up, v + one, v);
        next[k] = select(up | down, (face - o[k]) / d[k], next[k]);
    }
    let mut ta = t0;
    let mut t_hit = t0;
    let cell_f = splat(cells.grid.cell as f32);
    let open_bits = cells.open_bits(cell);
    let mut cubics = [Cubic8([zero; 4]); N];
    let lone = match prog {
        [Op(s)] => Some(*s as usize),
        _ => None,
    };
    while walking != 0 {
        let tb = next[0]
            .fast_min(next[1])
            .fast_min(next[2])
            .fast_min(t1)
            .fast_max(ta);
        // Lanes whose voxel may hold surface (its open bit is set); the others step over it
        // unread.
        let bit = vox[0] + cell_f * (vox[1] + cell_f * vox[2]);
        let bit: [u32; LANES] = bytemuck::cast(bit.fast_trunc_int());
        let mut open = 0u32;
        if let [word] = open_bits {
            open = word_bits(*word, bit);
        } else {
            for (l, &v) in bit.iter().enumerate() {
                open |= (((open_bits[v as usize / 64] >> (v % 64)) & 1) as u32) << l;
            }
        }
        open &= walking;
        if open != 0 {
            let base = vox[0] + side_f * (vox[1] + side_f * vox[2]);
            let idx: [u32; LANES] = bytemuck::cast(base.fast_trunc_int());
            let p: [F8; 3] = std::array::from_fn(|k| o[k] + d[k] * ta - vox[k]);
            for (cubic, bl) in cubics.iter_mut().zip(blocks) {
                *cubic = Cubic8::along(&gather_corners(bl, &idx, side, open), p, d);
            }
            let len = tb - ta;
            let (found, s) = first_root_inside::<N, E>(e, lone, &cubics[..n], len, open, any);
            if found != 0 {
                let t = ta + s;
                let t = select(lt(t, t0), t0, t);
                let t = select(lt(t1, t), t1, t);
                t_hit = select(mask(found), t, t_hit);
                out.hit |= found;
                walking &= !found;
            }
        }
        // Lanes at their segment's end miss.
        walking &= !bits(ge(tb, t1));
        if walking == 0 {
            break;
        }
        // One step along the axis of the nearest face.
        let x = le(next[0], next[1]) & le(next[0], next[2]);
        let y = !x & le(next[1], next[2]);
        let wmask = mask(walking);
        let axes = [x, y, !x & !y];
        let mut moved = [zero; 3];
        let (mut num, mut den) = (zero, one);
        for k in 0..3 {
            let m = axes[k] & wmask;
            let v = vox[k] + step[k];
            // Lanes leaving the cell miss; their voxel stays a valid one to gather.
            let left = m & (lt(v, zero) | lt(last[k], v));
            walking &= !bits(left);
            moved[k] = m & !left;
            vox[k] = select(moved[k], v, vox[k]);
            let face = select(lt(zero, step[k]), v + one, v);
            // The next face of the axis each lane moves along, divided once for all axes.
            num = select(moved[k], face - o[k], num);
            den = select(moved[k], d[k], den);
        }
        let q = num / den;
        for k in 0..3 {
            next[k] = select(moved[k], q, next[k]);
        }
        ta = select(wmask, tb, ta);
    }
    hand_over(c, e, rays, &mut out, t_hit);
    out
}

/// Sets the hits' `t` and, for cells of at most [`CACHED`] slots, hands their gradient over:
/// the steps of `cell_gradient8` (the hit point located in the cell, the corners of its voxel
/// gathered, the deciding slot's gradient there).
#[inline(always)]
fn hand_over<const N: usize, E: Eval>(
    c: &CellLanes<N>,
    e: E,
    rays: &RayPacket,
    out: &mut PacketHits,
    t_hit: F8,
) {
    out.t = arr(t_hit);
    if N > CACHED || out.hit == 0 {
        return;
    }
    // Other lanes are located at the ray origin, clamped into the cell, as
    // `cell_gradient8` does.
    let (base, f) = c.locate(rays, select(mask(out.hit), t_hit, splat(0.0)));
    let idx: [u32; LANES] = bytemuck::cast(base.fast_trunc_int());
    let blocks = c.blocks();
    let mut corners = [[splat(0.0); 8]; N];
    for (cs, bl) in corners.iter_mut().zip(blocks) {
        *cs = gather_corners(bl, &idx, c.side, out.hit);
    }
    out.grad = e.gradient(c.prog, &corners[..blocks.len()], f);
    out.graded = out.hit;
}

/// The twin of `CellSampler::first_root_inside` for the lanes of `open`: the lanes with a
/// root where the program is `<= 0`, and that root per lane.
#[inline(always)]
fn first_root_inside<const N: usize, E: Eval>(
    e: E,
    lone: Option<usize>,
    cubics: &[Cubic8],
    len: F8,
    open: u32,
    any_hit: bool,
) -> (u32, F8) {
    let zero = splat(0.0);
    // The voxel's start.
    let start = bits(le(e.run(|s| cubics[s].0[0]), zero)) & open;
    let mut found = start;
    let mut best = select(mask(start), zero, splat(f32::INFINITY));
    let rest = open & !start;
    if rest == 0 {
        return (found, best);
    }
    if let Some(k) = lone {
        // The first piece that changes sign, per lane, narrowed once.
        let c = &cubics[k];
        let (q, f) = c.pieces(len);
        let (c0, c1, c2) = (changes(&f, 0), changes(&f, 1), changes(&f, 2));
        let any = bits(c0 | c1 | c2) & rest;
        if any != 0 {
            let lo = select(c0, q[0], select(c1, q[1], q[2]));
            let flo = select(c0, f[0], select(c1, f[1], f[2]));
            let hi = select(c0, q[1], select(c1, q[2], q[3]));
            let fhi = select(c0, f[1], select(c1, f[2], f[3]));
            let s = if any_hit {
                select(le(flo, zero), lo, hi)
            } else {
                c.root(lo, flo, hi, fhi, mask(any))
            };
            best = select(mask(any), s, best);
            found |= any;
        }
        return (found, best);
    }
    for (k, c) in cubics.iter().enumerate() {
        let (q, f) = c.pieces(len);
        for j in 0..3 {
            // A piece starting at or after the best root so far cannot better it.
            let run = changes(&f, j) & lt(q[j], best) & mask(rest);
            if bits(run) == 0 {
                continue;
            }
            let s = c.root(q[j], f[j], q[j + 1], f[j + 1], run);
            let better = run & lt(s, best);
            if bits(better) == 0 {
                continue;
            }
            let at_root = e.run(|i| if i == k { zero } else { cubics[i].at(s) });
            let inside = better & le(at_root, zero);
            best = select(inside, s, best);
            found |= bits(inside);
        }
    }
    (found, best)
}
