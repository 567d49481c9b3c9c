//! Eight rays sampled in one cell at once: the 8-lane twin of [`super::CellSampler`].
//!
//! Each lane has its own segment `[a, b]` in the cell and takes the same evenly spaced samples
//! as the scalar path, in the same operation order (no fused multiply-adds), so the lanes give
//! bit for bit the scalar results; the tests hold them to that. Corner values come from the
//! corner cache ([`super::corners`]); interpolation ([`super::lanes`]), the CSG program
//! (`crate::csg::lanes`, or one of the short forms here), the sign-change search and the
//! refinement run on all lanes together. The sampler, and the exact search of
//! [`super::exact::lanes`], are compiled once for each form a cell's CSG program takes (`±a`,
//! `±min/max(±a, ±b)`, the interpreter), chosen once a cell: no sample tests its cell's form.

use crate::cells::CellGrid;
use crate::csg::lanes::run8;
use crate::csg::{Op, Short};
use crate::simd::{F8, LANES, arr, bits, eq, gather_corners, ge, le, lt, mask, select, splat};

use super::corners::{CACHED, Corners8, load_voxels, locate8};
use super::exact::lanes::exact_x8;
use super::lanes::{gradient8, interpolate8, slot_gradient8};

use super::{
    BISECT_STEPS, CellSampler, NEUBAUER_STEPS, Refine, SECANT_STEPS, SKIP_SLACK, SampleSettings,
};
use crate::ray::{GridRay, PacketHits, RayPacket};

/// How a cell's program makes its value from its slots' values on lanes. The form is chosen
/// once a cell ([`first_hit_x8`]) and the samplers are compiled for each, so that every sample
/// runs straight code: no test of the form, no call, no slot array per sample. Each form runs
/// `run8`'s operations in `run8`'s order (the tests hold them to it), so the values are the
/// interpreter's bit for bit.
pub(super) trait Eval: Copy {
    /// Whether the slots' corners are kept across samples in `Sampler8::corners` (cells of at
    /// most [`CACHED`] slots); otherwise they are gathered for every sample.
    const KEEP: bool;
    /// The value from `slot(s)`, the value of slot `s`; only the slots the form reads are
    /// asked for.
    fn run(&self, slot: impl Fn(usize) -> F8) -> F8;

    /// The gradient of `prog` (this form's program) at fractions `f` of the voxels whose slot
    /// corners are `corners`: [`slot_gradient8`]'s, bit for bit.
    #[inline(always)]
    fn gradient(&self, prog: &[Op], corners: &[[F8; 8]], f: [F8; 3]) -> [F8; 3] {
        slot_gradient8(prog, corners, f)
    }
}

/// [`csg::Short`] on lanes: a sign is `-0.0` where the program negates (`NEG` flips the sign
/// bit, as `x ^ -0.0` does) and `0.0` where it does not, so that no lane branches.
#[derive(Clone, Copy)]
pub(super) struct One {
    slot: usize,
    sign: F8,
}

impl Eval for One {
    const KEEP: bool = true;
    #[inline(always)]
    fn run(&self, slot: impl Fn(usize) -> F8) -> F8 {
        slot(self.slot) ^ self.sign
    }

    /// The one slot decides everywhere: its gradient, negated as `slot_gradient8` negates
    /// (the same sign flip), without the values that choose a decider.
    #[inline(always)]
    fn gradient(&self, _prog: &[Op], corners: &[[F8; 8]], f: [F8; 3]) -> [F8; 3] {
        gradient8(&corners[self.slot], f).map(|d| d ^ self.sign)
    }
}

/// `±min(±a, ±b)` or `±max(±a, ±b)`, signs as in [`One`].
#[derive(Clone, Copy)]
pub(super) struct Two {
    a: usize,
    b: usize,
    sign_a: F8,
    sign_b: F8,
    sign: F8,
    max: bool,
}

impl Eval for Two {
    const KEEP: bool = true;
    #[inline(always)]
    fn run(&self, slot: impl Fn(usize) -> F8) -> F8 {
        // The operand order of `run8`'s min and max, which decides ties of ±0.
        let (x, y) = (slot(self.a) ^ self.sign_a, slot(self.b) ^ self.sign_b);
        (if self.max {
            x.fast_max(y)
        } else {
            x.fast_min(y)
        }) ^ self.sign
    }
}

/// Any other program, through `run8`; `KEEP` tells whether its `n` slots' corners are kept.
#[derive(Clone, Copy)]
pub(super) struct Program<'a, const KEEP: bool> {
    prog: &'a [Op],
    n: usize,
}

impl<const K: bool> Eval for Program<'_, K> {
    const KEEP: bool = K;
    #[inline(always)]
    fn run(&self, slot: impl Fn(usize) -> F8) -> F8 {
        let mut vals = [splat(0.0); SLOTS];
        for (s, v) in vals[..self.n].iter_mut().enumerate() {
            *v = slot(s);
        }
        run8(self.prog, &vals[..self.n])
    }
}

/// The short forms of a cell program on lanes, or `Program` for any other: what
/// [`with_form!`] and the exact search's dispatch in [`first_hit_x8`] choose from.
enum Form {
    One(One),
    Two(Two),
    Program,
}

impl Form {
    /// The form of `prog`, whose cell has `n` slots.
    #[inline(always)]
    fn of(prog: &[Op], n: usize) -> Form {
        let sign = |neg: bool| splat(if neg { -0.0 } else { 0.0 });
        match Short::new(prog, n) {
            Short::One { slot, neg } => Form::One(One {
                slot,
                sign: sign(neg),
            }),
            Short::Two {
                a,
                b,
                neg_a,
                neg_b,
                neg,
                max,
            } => Form::Two(Two {
                a,
                b,
                sign_a: sign(neg_a),
                sign_b: sign(neg_b),
                sign: sign(neg),
                max,
            }),
            Short::Program => Form::Program,
        }
    }
}

/// Runs `$body` with `$e` bound to the form of `prog` (whose cell has `n` slots).
macro_rules! with_form {
    ($prog:expr, $n:expr, |$e:ident| $body:expr) => {{
        let (prog, n): (&[Op], usize) = ($prog, $n);
        if n > CACHED {
            let $e = Program::<false> { prog, n };
            $body
        } else {
            match Form::of(prog, n) {
                Form::One($e) => $body,
                Form::Two($e) => $body,
                Form::Program => {
                    let $e = Program::<true> { prog, n };
                    $body
                }
            }
        }
    }};
}

/// Samples cell `cell` for the lanes in `want` over their segments `[a, b]`.
#[allow(clippy::too_many_arguments)]
pub fn first_hit_x8(
    cells: &CellGrid,
    cell: u32,
    rays: &RayPacket,
    a: F8,
    b: F8,
    want: u32,
    s: &SampleSettings,
    room: &mut Corners8,
) -> PacketHits {
    let prog = cells.program(cell);
    if prog.is_empty() {
        return PacketHits {
            t: arr(a),
            hit: want,
            cell: [cell; LANES],
            entered: want,
            graded: 0,
            grad: [splat(0.0); 3],
        };
    }
    let slots = cells.cell_slots(cell);
    let n = slots.len();
    if s.refine == Refine::Exact && n <= SLOTS {
        // Working arrays sized to the cell's slots, so that no call clears more than it uses;
        // the one- and two-field forms straight, the rest through the interpreter.
        let (c, r, seg, any) = (cells, rays, (a, b), s.any_hit);
        return match Form::of(prog, n) {
            Form::One(e) if n == 1 => exact_x8(&CellLanes::<1>::new(c, cell), e, r, seg, want, any),
            Form::Two(e) if n == 2 => exact_x8(&CellLanes::<2>::new(c, cell), e, r, seg, want, any),
            _ => {
                let e = Program::<true> { prog, n };
                match n {
                    1 => exact_x8(&CellLanes::<1>::new(c, cell), e, r, seg, want, any),
                    2 => exact_x8(&CellLanes::<2>::new(c, cell), e, r, seg, want, any),
                    3 | 4 => exact_x8(&CellLanes::<4>::new(c, cell), e, r, seg, want, any),
                    _ => exact_x8(&CellLanes::<SLOTS>::new(c, cell), e, r, seg, want, any),
                }
            }
        };
    }
    // The adaptive search branches per lane (its step lengths), which lanes cannot share: its
    // lanes run the scalar search one by one, as do cells with many slots.
    if slots.len() > SLOTS || matches!(s.refine, Refine::Adaptive | Refine::Exact) {
        return scalar_lanes(cells, cell, rays, a, b, want, s);
    }
    let mut smp = Sampler8::new(cells, cell, rays, &mut room.corners);
    let mut h = with_form!(prog, slots.len(), |e| smp.first_hit(e, a, b, want, s));
    h.cell = [cell; LANES];
    h
}

/// The lanes of `want` one by one with the scalar sampler: the fallback for cells with many
/// fields, and for cells only a lane or two pass (the hybrid mode).
pub fn scalar_lanes(
    cells: &CellGrid,
    cell: u32,
    rays: &RayPacket,
    a: F8,
    b: F8,
    want: u32,
    s: &SampleSettings,
) -> PacketHits {
    let smp = CellSampler::new(cells, cell);
    let (a, b) = (arr(a), arr(b));
    let (o, d) = (rays.origin.map(arr), rays.dir.map(arr));
    let mut out = PacketHits::none();
    for l in 0..LANES {
        if want & (1 << l) == 0 {
            continue;
        }
        let ray = GridRay {
            origin: glam::Vec3::new(o[0][l], o[1][l], o[2][l]),
            dir: glam::Vec3::new(d[0][l], d[1][l], d[2][l]),
        };
        out.set(l, smp.first_hit(&ray, a[l], b[l], s));
    }
    out
}

/// A cell as the lane kernels read it: its program, its slots' blocks (`N` at most) and its
/// box on lanes.
pub struct CellLanes<'a, const N: usize> {
    pub cells: &'a CellGrid,
    pub cell: u32,
    pub prog: &'a [Op],
    blocks: [&'a [f32]; N],
    n: usize,
    /// Samples along a block edge, as an integer and on lanes.
    pub side: usize,
    pub side_f: F8,
    pub lo: [F8; 3],
    pub ext: [F8; 3],
    /// The last voxel index along each axis (`ext - 1`).
    pub last: [F8; 3],
}

impl<'a, const N: usize> CellLanes<'a, N> {
    /// Cell `cell`, which has a program and at most `N` slots.
    #[inline(always)]
    pub fn new(cells: &'a CellGrid, cell: u32) -> Self {
        let c = cell as usize;
        let slots = cells.cell_slots(cell);
        debug_assert!(slots.len() <= N);
        let mut blocks: [&[f32]; N] = [&[]; N];
        for (b, &s) in blocks.iter_mut().zip(slots) {
            *b = cells.block(s);
        }
        let ext = cells.hi[c] - cells.lo[c];
        CellLanes {
            cells,
            cell,
            prog: cells.program(cell),
            blocks,
            n: slots.len(),
            side: cells.side,
            side_f: splat(cells.side as f32),
            lo: cells.lo[c].to_array().map(splat),
            ext: ext.to_array().map(splat),
            last: (ext - glam::Vec3::ONE).to_array().map(splat),
        }
    }

    /// The slots' blocks.
    #[inline(always)]
    pub fn blocks(&self) -> &[&'a [f32]] {
        &self.blocks[..self.n]
    }

    /// Per lane, the block index of the voxel holding `origin + dir * t` clamped into the cell,
    /// and the fractions inside it (`locate8`).
    #[inline(always)]
    pub fn locate(&self, rays: &RayPacket, t: F8) -> (F8, [F8; 3]) {
        locate8(rays, t, &self.lo, &self.ext, &self.last, self.side_f)
    }
}

struct Sampler8<'a> {
    cell: CellLanes<'a, SLOTS>,
    rays: &'a RayPacket,
    /// The cell's gradient bound and largest grid coordinate, for `Skip8`.
    bound: glam::Vec3,
    hi: f32,
    /// Per lane, the block index of the voxel whose corners `corners` holds (NaN: none yet).
    /// Successive samples and refinement steps of a lane mostly stay in one voxel, and then
    /// its corners are not loaded again; they are the same values, so nothing else changes.
    cached: F8,
    corners: &'a mut [[F8; 8]; CACHED],
}

/// The lane twin of [`super::Skip`], in its operation order.
pub(super) struct Skip8 {
    slack: F8,
    inv: F8,
}

impl Skip8 {
    #[inline]
    pub(super) fn new(
        bound: glam::Vec3,
        rays: &RayPacket,
        a: F8,
        b: F8,
        step: F8,
        hi: f32,
    ) -> Skip8 {
        let (o, d) = (rays.origin.map(|x| x.abs()), rays.dir.map(|x| x.abs()));
        let rate = splat(bound.x) * d[0] + splat(bound.y) * d[1] + splat(bound.z) * d[2];
        let reach = splat(1.0)
            + o[0].max(o[1]).max(o[2])
            + d[0].max(d[1]).max(d[2]) * a.abs().max(b.abs())
            + splat(hi);
        Skip8 {
            slack: splat(bound.x + bound.y + bound.z) * reach * splat(SKIP_SLACK),
            inv: splat(1.0) / (rate * step.abs() * splat(1.0 + 4.0 * SKIP_SLACK)),
        }
    }

    /// The twin of [`super::Skip::reach`].
    #[inline]
    pub(super) fn reach(&self, v: F8) -> F8 {
        let q = (v - v * splat(SKIP_SLACK) - self.slack) * self.inv;
        select(lt(splat(0.0), q), q, splat(0.0))
    }

    /// Per lane, how many samples after one of value `v` are proven outside (at most `n`).
    #[inline]
    fn count(&self, v: F8, n: F8) -> F8 {
        let q = (v - v * splat(SKIP_SLACK) - self.slack) * self.inv;
        select(ge(q, splat(1.0)), q.min(n).floor(), splat(0.0))
    }
}

/// Cells with more slots than this are sampled lane by lane with the scalar path.
const SLOTS: usize = 8;

impl<'a> Sampler8<'a> {
    fn new(
        cells: &'a CellGrid,
        cell: u32,
        rays: &'a RayPacket,
        corners: &'a mut [[F8; 8]; CACHED],
    ) -> Self {
        let c = cell as usize;
        Sampler8 {
            cell: CellLanes::new(cells, cell),
            rays,
            bound: cells.gradient_bound[c],
            hi: cells.hi[c].max_element(),
            // Nothing cached yet: whatever `corners` holds is never read before a load.
            cached: splat(f32::NAN),
            corners,
        }
    }

    /// The CSG value (form `e`) at `origin + dir * t` per lane, clamped into the cell. Only
    /// the lanes of `care` are read by the caller; the others get some finite value.
    #[inline(always)]
    fn value<E: Eval>(&mut self, e: &E, t: F8, care: u32) -> F8 {
        if E::KEEP {
            let f = self.kept_corners_at(t, care);
            let c = &self.corners;
            e.run(|s| interpolate8(&c[s], f))
        } else {
            let (base, f) = self.cell.locate(self.rays, t);
            let idx: [u32; LANES] = bytemuck::cast(base.fast_trunc_int());
            let (blocks, side) = (self.cell.blocks(), self.cell.side);
            e.run(|s| interpolate8(&gather_corners(blocks[s], &idx, side, care), f))
        }
    }

    /// Makes the kept corners those of each `care` lane's voxel at `t` (loading where they are
    /// another's) and returns the lanes' fractions in their voxels.
    #[inline(always)]
    fn kept_corners_at(&mut self, t: F8, care: u32) -> [F8; 3] {
        let (base, f) = self.cell.locate(self.rays, t);
        if bits(eq(base, self.cached)) & care != care {
            self.load(base, care);
        }
        f
    }

    /// Loads the corners of the voxels at block indices `base` into `corners`, for the lanes
    /// of `care` whose cached voxel is another.
    #[inline]
    fn load(&mut self, base: F8, care: u32) {
        let blocks = self.cell.blocks();
        let want = !bits(eq(base, self.cached)) & care;
        let loaded = load_voxels(
            blocks,
            self.cell.side,
            base,
            want,
            &mut self.corners[..blocks.len()],
        );
        self.cached = select(mask(loaded), base, self.cached);
    }

    /// The lane twin of `CellSampler::first_hit`: each lane steps through its own fixed
    /// samples, skipping those its `Skip` bound proves outside, so lanes may be at different
    /// sample indices; every step samples all lanes still searching at once.
    fn first_hit<E: Eval>(
        &mut self,
        e: E,
        a: F8,
        b: F8,
        want: u32,
        s: &SampleSettings,
    ) -> PacketHits {
        // Lanes not wanted may have no segment here (infinite ends); they get `[0, 0]`, so
        // that every lane's sample points are finite.
        let wm = mask(want);
        let (a, b) = (select(wm, a, splat(0.0)), select(wm, b, splat(0.0)));
        let n = s.samples.max(2);
        let last = splat((n - 1) as f32);
        let step = (b - a) / last;
        let sample_t = |i: F8| select(eq(i, last), b, a + step * i);
        let zero = splat(0.0);
        let one = splat(1.0);
        let v0 = self.value(&e, a, want);
        let entered = bits(le(v0, zero)) & want;
        let mut found = entered;
        let skip = Skip8::new(self.bound, self.rays, a, b, step, self.hi);
        // Per lane: the last sample taken, its index and value.
        let (mut i, mut t, mut v) = (zero, a, v0);
        // The bracket of each lane's first sign change.
        let (mut lo_t, mut lo_v, mut hi_t, mut hi_v) = (a, v0, a, v0);
        // Lanes still stepping forward, and lanes that met an inside sample after a skip and
        // take the sample before it.
        let mut run = want & !found;
        let mut back = 0u32;
        let nf = splat(n as f32);
        while run | back != 0 {
            let forward = i + one + skip.count(v, nf);
            // Lanes whose remaining samples are all proven outside miss.
            run &= bits(lt(forward, nf));
            if run | back == 0 {
                break;
            }
            let bm = mask(back);
            let next = select(bm, i - one, forward);
            let tn = sample_t(next);
            let vn = self.value(&e, tn, run | back);
            let inside = bits(le(vn, zero));
            // Back lanes: the sample before the inside one closes the bracket.
            let closed = back;
            // Forward lanes inside right after the last sample taken close it with that one.
            let adjacent = run & inside & bits(eq(next, i + one));
            let skipped = run & inside & !adjacent;
            if closed | adjacent != 0 {
                let cm = mask(closed);
                let am = mask(adjacent);
                lo_t = select(cm, tn, select(am, t, lo_t));
                lo_v = select(cm, vn, select(am, v, lo_v));
                hi_t = select(am, tn, hi_t);
                hi_v = select(am, vn, hi_v);
                found |= closed | adjacent;
            }
            if skipped != 0 {
                let sm = mask(skipped);
                hi_t = select(sm, tn, hi_t);
                hi_v = select(sm, vn, hi_v);
            }
            // Lanes stepping on (outside) and back lanes move to the sample just taken.
            let moved = mask((run & !inside) | skipped);
            i = select(moved, next, i);
            t = select(moved, tn, t);
            v = select(moved, vn, v);
            back = skipped;
            run &= !inside;
        }
        let bracketed = found & !entered;
        let mut t_hit = a;
        if bracketed != 0 {
            let r = self.refine(&e, lo_t, lo_v, hi_t, hi_v, s.refine, bracketed);
            t_hit = select(mask(bracketed), r, t_hit);
        }
        let (graded, grad) = if E::KEEP && found != 0 {
            (found, self.gradient(&e, t_hit, found))
        } else {
            (0, [splat(0.0); 3])
        };
        PacketHits {
            t: arr(t_hit),
            hit: found,
            cell: [0; LANES],
            entered,
            graded,
            grad,
        }
    }

    /// The gradient at `t` of the lanes in `lanes`, from the kept corners (loaded where a
    /// lane's hit voxel is not the one kept): the steps of `gradient_normals8`, so its bits.
    #[inline]
    fn gradient<E: Eval>(&mut self, e: &E, t: F8, lanes: u32) -> [F8; 3] {
        let f = self.kept_corners_at(select(mask(lanes), t, splat(0.0)), lanes);
        e.gradient(self.cell.prog, &self.corners[..self.cell.n], f)
    }

    /// The lane twin of `super::refine`: the same steps, lanes frozen where the scalar loop
    /// would have stopped.
    #[allow(clippy::too_many_arguments)]
    fn refine<E: Eval>(
        &mut self,
        e: &E,
        mut a: F8,
        mut fa: F8,
        mut b: F8,
        mut fb: F8,
        how: Refine,
        care: u32,
    ) -> F8 {
        let zero = splat(0.0);
        match how {
            Refine::None => b,
            Refine::Bisect => {
                for _ in 0..BISECT_STEPS {
                    let m = splat(0.5) * (a + b);
                    let fm = self.value(e, m, care);
                    let inside = le(fm, zero);
                    b = select(inside, m, b);
                    a = select(inside, a, m);
                }
                splat(0.5) * (a + b)
            }
            Refine::Neubauer => {
                // Lanes without a bracket (a == b) get a harmless denominator; bracketed
                // lanes have fa > 0 >= fb, as in the scalar twin.
                let ratio = |fa: F8, fb: F8| {
                    let d = fa - fb;
                    fa / select(crate::simd::lt(zero, d), d, splat(1.0))
                };
                for _ in 0..NEUBAUER_STEPS {
                    let x = a + (b - a) * ratio(fa, fb);
                    let fx = self.value(e, x, care);
                    let inside = le(fx, zero);
                    b = select(inside, x, b);
                    fb = select(inside, fx, fb);
                    a = select(inside, a, x);
                    fa = select(inside, fa, fx);
                }
                a + (b - a) * ratio(fa, fb)
            }
            Refine::Secant | Refine::Adaptive | Refine::Exact => {
                let (mut x0, mut f0, mut x1, mut f1) = (a, fa, b, fb);
                let mut running = splat(f32::from_bits(u32::MAX));
                for _ in 0..SECANT_STEPS {
                    let denom = f1 - f0;
                    running &= !(crate::simd::eq(denom, zero) | crate::simd::eq(f1, zero));
                    if bits(running) == 0 {
                        break;
                    }
                    let x = (x1 - f1 * (x1 - x0) / denom).max(a).min(b);
                    let fx = self.value(e, x, care);
                    let inside = le(fx, zero);
                    let upd_b = running & inside;
                    let upd_a = running & !inside;
                    b = select(upd_b, x, b);
                    fb = select(upd_b, fx, fb);
                    a = select(upd_a, x, a);
                    fa = select(upd_a, fx, fa);
                    x0 = select(running, x1, x0);
                    f0 = select(running, f1, f0);
                    x1 = select(running, x, x1);
                    f1 = select(running, fx, f1);
                }
                let denom = fa - fb;
                let pos = crate::simd::lt(zero, denom);
                let safe = select(pos, denom, splat(1.0));
                select(pos, a + (b - a) * (fa / safe), b)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every form gives `run8`'s value bit for bit, ties of equal values and of ±0 included;
    /// longer programs are left to the interpreter.
    #[test]
    fn short_forms_match_run8() {
        let vals = [
            F8::from([0.0, -0.0, 1.5, -2.0, 0.0, 3.0, -0.0, 1e-30]),
            F8::from([-0.0, 0.0, 1.5, 2.0, -1.0, -3.0, -0.0, -1e-30]),
        ];
        let operands = [
            [Op(0)].as_slice(),
            &[Op(0), Op::NEG],
            &[Op(1)],
            &[Op(1), Op::NEG],
        ];
        let mut programs: Vec<Vec<Op>> = operands.iter().map(|o| o.to_vec()).collect();
        for x in operands {
            for y in operands {
                for op in [Op::MIN, Op::MAX] {
                    for neg in [false, true] {
                        let mut p = [x, y].concat();
                        p.push(op);
                        if neg {
                            p.push(Op::NEG);
                        }
                        programs.push(p);
                    }
                }
            }
        }
        assert_eq!(programs.len(), 4 + 4 * 4 * 2 * 2);
        for prog in &programs {
            assert_ne!(
                Short::new(prog, 2),
                Short::Program,
                "{prog:?}: no short form"
            );
            let got = with_form!(prog, 2, |e| e.run(|s| vals[s]));
            let want = run8(prog, &vals);
            assert_eq!(
                arr(got).map(f32::to_bits),
                arr(want).map(f32::to_bits),
                "{prog:?}"
            );
        }
        for prog in [
            vec![Op(0), Op(1), Op::MIN, Op(2), Op::MAX],
            vec![Op(0), Op::NEG, Op::NEG],
            vec![Op(0), Op(1), Op::MIN, Op::NEG, Op::NEG],
            vec![Op(0), Op(2), Op::MIN],
        ] {
            assert_eq!(Short::new(&prog, 2), Short::Program, "{prog:?}");
        }
        // The interpreter's forms, with corners kept (3 slots) and gathered (more than
        // `CACHED`), are `run8` itself.
        let vals: Vec<F8> = (0..6)
            .map(|k| vals[k % 2] * splat(k as f32 - 2.5))
            .collect();
        for n in [3, CACHED + 2] {
            let prog = [Op(0), Op(1), Op::MIN, Op(n as u8 - 1), Op::NEG, Op::MAX];
            let got = with_form!(&prog, n, |e| e.run(|s| vals[s]));
            let want = run8(&prog, &vals[..n]);
            assert_eq!(
                arr(got).map(f32::to_bits),
                arr(want).map(f32::to_bits),
                "{n} slots"
            );
        }
    }
}
