//! Finding the surface inside one cell (thesis 3.1.5): sample the CSG program on the
//! trilinear fields at evenly spaced points of the ray's segment in the cell, take the first
//! sign change, and refine it. Two searches replace the fixed steps: `adaptive` steps by a
//! safe bound from the cell's gradient bound (sphere tracing on the trilinear field), and
//! `exact` walks the cell voxel by voxel and solves the cubics (see [`exact`]). Scalar
//! reference path; the packet path mirrors it per lane.
//!
//! A sample counts as inside when the CSG value is `<= 0`. A segment whose first sample is
//! already inside reports its entry point, flagged, so that shading can give a box face
//! its flat normal (SPEC 1).

pub mod corners;
pub mod exact;
pub mod lanes;
pub mod packet;

use glam::Vec3;

use crate::cells::CellGrid;
use crate::csg::{self, Op};
use crate::ray::{GridRay, Hit};
use crate::trilinear;

/// How the bracket around the first sign change is narrowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refine {
    /// The first inside sample itself.
    None,
    /// Halve the bracket a fixed number of times; the midpoint of the last bracket.
    Bisect,
    /// Secant steps from the bracket's ends, each kept inside the bracket.
    Secant,
    /// Repeated linear interpolation between the bracket's ends (Neubauer et al. 2002),
    /// always replacing the end of the same sign: regula falsi.
    Neubauer,
    /// Steps by the largest distance the cell's gradient bound proves free of surface, then
    /// refines the bracket by secant steps. `samples` is not used.
    Adaptive,
    /// Voxel by voxel, the trilinear cubic along the ray split into monotone pieces and its
    /// roots narrowed to 2^-20 of their piece (Marmitt et al. 2004), CSG resolved at the
    /// fields' roots; voxels proven empty are skipped. `samples` is not used.
    Exact,
}

pub struct RefineInfo {
    pub refine: Refine,
    pub name: &'static str,
    pub about: &'static str,
}

pub static REFINE: &[RefineInfo] = &[
    RefineInfo {
        refine: Refine::None,
        name: "none",
        about: "take the first sample inside the surface",
    },
    RefineInfo {
        refine: Refine::Bisect,
        name: "bisect",
        about: "bisect the bracketing samples (12 halvings)",
    },
    RefineInfo {
        refine: Refine::Secant,
        name: "secant",
        about: "secant steps between the bracketing samples (4 steps, kept in the bracket)",
    },
    RefineInfo {
        refine: Refine::Neubauer,
        name: "neubauer",
        about: "repeated linear interpolation between the bracketing samples (4 steps)",
    },
    RefineInfo {
        refine: Refine::Adaptive,
        name: "adaptive",
        about: "safe steps from the cell's gradient bound instead of fixed samples, then secant",
    },
    RefineInfo {
        refine: Refine::Exact,
        name: "exact",
        about: "voxel walk over the voxels that can hold surface, cubic split into monotone pieces, roots to 2^-20 of their piece; misses nothing",
    },
];

impl Refine {
    pub fn from_name(name: &str) -> Option<Refine> {
        REFINE.iter().find(|r| r.name == name).map(|r| r.refine)
    }

    pub fn name(self) -> &'static str {
        REFINE
            .iter()
            .find(|r| r.refine == self)
            .map(|r| r.name)
            .expect("every method is listed")
    }
}

/// The step counts are spelled out in `REFINE`'s descriptions too.
pub const BISECT_STEPS: u32 = 12;
pub const SECANT_STEPS: u32 = 4;
pub const NEUBAUER_STEPS: u32 = 4;
/// The smallest step of the adaptive search, in voxels along the ray: where the safe step
/// would be shorter (the ray passes close to the surface without meeting it), this is taken
/// instead, so features thinner than it can be stepped over.
pub const ADAPTIVE_MIN_STEP: f32 = 1.0 / 32.0;

/// Sampling settings shared by every structure and traversal mode.
#[derive(Clone, Copy, Debug)]
pub struct SampleSettings {
    /// Samples per cell segment, ends included (at least 2).
    pub samples: u32,
    pub refine: Refine,
    /// Whether any hit on a ray's range will do (shadow rays): the exact search then reports a
    /// lone field's first sign change at the inside end of its monotone piece, unrefined, so
    /// the hit lies on the range's inside part but its `t` is not the surface's.
    pub any_hit: bool,
}

impl SampleSettings {
    /// `refine` after `samples` fixed samples (for the methods that take them), nearest hits.
    pub const fn new(samples: u32, refine: Refine) -> SampleSettings {
        SampleSettings {
            samples,
            refine,
            any_hit: false,
        }
    }
}

/// The defaults come from the speed-against-accuracy front (docs/ACCURACY.md): `exact` misses
/// nothing and renders about as fast as bisection after 10 fixed samples, which steps over
/// what is thinner than a step. `samples` is what the fixed-step methods take when named.
impl Default for SampleSettings {
    fn default() -> Self {
        SampleSettings::new(10, Refine::Exact)
    }
}

/// Evaluates one cell's CSG program along a ray.
pub struct CellSampler<'a> {
    cells: &'a CellGrid,
    cell: u32,
    prog: &'a [Op],
    slots: &'a [crate::cells::Slot],
    blocks: [&'a [f32]; 8],
    nslots: usize,
    lo: Vec3,
    ext: glam::UVec3,
    ext_f: Vec3,
}

impl<'a> CellSampler<'a> {
    /// Cells with more slots than this fall back to `CellGrid::eval` per sample.
    const FAST_SLOTS: usize = 8;

    pub fn new(cells: &'a CellGrid, cell: u32) -> Self {
        let c = cell as usize;
        let slots = cells.cell_slots(cell);
        let mut blocks: [&[f32]; 8] = [&[]; 8];
        for (b, &s) in blocks.iter_mut().zip(slots) {
            *b = cells.block(s);
        }
        let ext_f = cells.hi[c] - cells.lo[c];
        CellSampler {
            cells,
            cell,
            prog: cells.program(cell),
            slots,
            blocks,
            nslots: slots.len(),
            lo: cells.lo[c],
            ext: ext_f.as_uvec3(),
            ext_f,
        }
    }

    /// The CSG value at grid point `p` (clamped into the cell).
    #[inline]
    pub fn value(&self, p: Vec3) -> f32 {
        if self.prog.is_empty() {
            return -1.0;
        }
        if self.nslots > Self::FAST_SLOTS {
            return self.cells.eval(self.cell, p).0;
        }
        let (base, f) = self.locate(p);
        let mut vals = [0.0f32; Self::FAST_SLOTS];
        for (v, block) in vals.iter_mut().zip(&self.blocks[..self.nslots]) {
            *v = trilinear::interpolate(&trilinear::corners(block, base, self.cells.side), f);
        }
        csg::run_value(self.prog, &vals[..self.nslots])
    }

    /// The voxel holding grid point `p` clamped into the cell (its block index) and the
    /// fractions inside it.
    #[inline]
    fn locate(&self, p: Vec3) -> (usize, Vec3) {
        let local = (p - self.lo).clamp(Vec3::ZERO, self.ext_f);
        trilinear::locate(local, self.ext, self.cells.side)
    }

    /// The first surface point on `[t0, t1]`, or `None`.
    pub fn first_hit(&self, ray: &GridRay, t0: f32, t1: f32, s: &SampleSettings) -> Option<Hit> {
        match s.refine {
            Refine::Exact => return self.exact_hit(ray, t0, t1, s.any_hit),
            Refine::Adaptive => return self.adaptive_hit(ray, t0, t1),
            _ => {}
        }
        let at = |t: f32| self.value(ray.origin + ray.dir * t);
        let n = s.samples.max(2);
        let step = (t1 - t0) / (n - 1) as f32;
        let sample_t = |i: u32| if i == n - 1 { t1 } else { t0 + step * i as f32 };
        let v0 = at(t0);
        if v0 <= 0.0 {
            return Some(Hit {
                t: t0,
                cell: self.cell,
                entered_inside: true,
            });
        }
        let skip = Skip::new(
            self.cells.gradient_bound[self.cell as usize],
            ray.origin.to_array(),
            ray.dir.to_array(),
            t0,
            t1,
            step,
            self.cells.hi[self.cell as usize].max_element(),
        );
        // The last sample taken and its value; the samples the bound proves outside are
        // skipped, which changes nothing but the work (see `Skip`).
        let (mut i, mut v) = (0u32, v0);
        loop {
            let next = i + 1 + skip.count(v, n);
            if next >= n {
                return None;
            }
            let (t, vn) = (sample_t(next), at(sample_t(next)));
            if vn <= 0.0 {
                // The bracket is the sample before, which the fixed steps would have taken.
                let (prev_t, prev_v) = if next == i + 1 {
                    (sample_t(i), v)
                } else {
                    (sample_t(next - 1), at(sample_t(next - 1)))
                };
                debug_assert!(prev_v > 0.0, "a skipped sample was inside");
                let t = match s.refine {
                    Refine::Bisect => self.bisect(ray, prev_t, prev_v, t, vn),
                    how => refine(&at, prev_t, prev_v, t, vn, how),
                };
                return Some(Hit {
                    t,
                    cell: self.cell,
                    entered_inside: false,
                });
            }
            (i, v) = (next, vn);
        }
    }
}

impl CellSampler<'_> {
    /// `refine`'s bisection of the bracket `[a, b]` (`f(a) > 0 >= f(b)`), with the corners
    /// of the last voxel sampled kept: the halvings mostly stay in one voxel, and its corners
    /// are the same values, so only the loads change.
    fn bisect(&self, ray: &GridRay, mut a: f32, fa: f32, mut b: f32, fb: f32) -> f32 {
        let n = self.nslots;
        if self.prog.is_empty() || n > Self::FAST_SLOTS {
            let at = |t: f32| self.value(ray.origin + ray.dir * t);
            return refine(&at, a, fa, b, fb, Refine::Bisect);
        }
        let side = self.cells.side;
        let mut cached = usize::MAX;
        let mut corners = [[0.0f32; 8]; Self::FAST_SLOTS];
        let mut vals = [0.0f32; Self::FAST_SLOTS];
        for _ in 0..BISECT_STEPS {
            let m = 0.5 * (a + b);
            // `value`'s steps, with the corners loaded only for a new voxel.
            let (base, f) = self.locate(ray.origin + ray.dir * m);
            if base != cached {
                for (c, block) in corners.iter_mut().zip(&self.blocks[..n]) {
                    *c = trilinear::corners(block, base, side);
                }
                cached = base;
            }
            for (v, c) in vals.iter_mut().zip(&corners[..n]) {
                *v = trilinear::interpolate(c, f);
            }
            if csg::run_value(self.prog, &vals[..n]) <= 0.0 {
                b = m;
            } else {
                a = m;
            }
        }
        0.5 * (a + b)
    }
}

/// Relative slack of [`Skip`]'s bound, far above the rounding of the sampled values (a few
/// dozen ulps), so that a sample it proves outside is outside as computed, not only in exact
/// arithmetic.
pub const SKIP_SLACK: f32 = 1.0 / 4096.0;

/// Which fixed samples of a ray's segment in a cell are provably outside, from one sample's
/// value. Along the ray the trilinear CSG field changes by at most `rate = B · |dir|` per unit
/// of `t` (`B` the cell's per-axis gradient bound; min, max and negation keep the largest
/// operand bound; clamping into the cell only shortens moves), so from a sample with value
/// `v > 0` every sample closer than `v / rate` is `> 0` too. Skipping those keeps the result
/// bit for bit: the fixed search only reads the first sample `<= 0` and the one before it,
/// and takes the one before again where it was skipped. The bound is shrunk by the rounding
/// of the samples' positions and values: a relative `SKIP_SLACK` of `v`, and an absolute one
/// of `B` times the magnitude of the coordinates involved.
pub struct Skip {
    /// Absolute slack taken off each value.
    slack: f32,
    /// `1 / (rate · |step|)`, slightly shrunk.
    inv: f32,
}

impl Skip {
    pub fn new(
        bound: Vec3,
        origin: [f32; 3],
        dir: [f32; 3],
        t0: f32,
        t1: f32,
        step: f32,
        hi: f32,
    ) -> Skip {
        let rate = bound.x * dir[0].abs() + bound.y * dir[1].abs() + bound.z * dir[2].abs();
        let reach = 1.0
            + origin[0].abs().max(origin[1].abs()).max(origin[2].abs())
            + dir[0].abs().max(dir[1].abs()).max(dir[2].abs()) * t0.abs().max(t1.abs())
            + hi;
        Skip {
            slack: (bound.x + bound.y + bound.z) * reach * SKIP_SLACK,
            inv: 1.0 / (rate * step.abs() * (1.0 + 4.0 * SKIP_SLACK)),
        }
    }

    /// How far past a point of value `v > 0` the ray is proven outside, in units of `step`
    /// (0 where nothing is proven; NaN or infinite inputs prove nothing).
    #[inline]
    pub fn reach(&self, v: f32) -> f32 {
        let q = (v - v * SKIP_SLACK - self.slack) * self.inv;
        if q > 0.0 { q } else { 0.0 }
    }

    /// How many samples after one of value `v > 0` are proven outside (at most `n`). NaN or
    /// infinite inputs prove nothing.
    #[inline]
    pub fn count(&self, v: f32, n: u32) -> u32 {
        let q = (v - v * SKIP_SLACK - self.slack) * self.inv;
        if q >= 1.0 { q.min(n as f32) as u32 } else { 0 }
    }
}

impl CellSampler<'_> {
    /// Sphere tracing on the cell's trilinear CSG field: from a point outside at value `v`,
    /// no surface is nearer than `v / rate`, where `rate` bounds `|dv/dt|` from the cell's
    /// per-axis gradient bound (min, max and negation keep the largest operand bound).
    fn adaptive_hit(&self, ray: &GridRay, t0: f32, t1: f32) -> Option<Hit> {
        let at = |t: f32| self.value(ray.origin + ray.dir * t);
        let hit = |t, entered_inside| {
            Some(Hit {
                t,
                cell: self.cell,
                entered_inside,
            })
        };
        let mut t = t0;
        let mut v = at(t);
        if v <= 0.0 {
            return hit(t0, true);
        }
        let rate = self.cells.gradient_bound[self.cell as usize].dot(ray.dir.abs());
        if rate <= 0.0 {
            // The field is constant along the ray in this cell, and outside.
            return None;
        }
        let min_step = ADAPTIVE_MIN_STEP / ray.dir.length();
        while t < t1 {
            let tn = (t + (v / rate).max(min_step)).min(t1);
            let vn = at(tn);
            if vn <= 0.0 {
                return hit(refine(&at, t, v, tn, vn, Refine::Secant), false);
            }
            (t, v) = (tn, vn);
        }
        None
    }
}

/// The bracket `(a, f(a), b, f(b))` with `f(a) > 0 >= f(b)` narrowed to the side of `x`
/// (inside it, with `fx = f(x)`) that keeps the sign change.
#[inline(always)]
fn narrow((a, fa, b, fb): (f32, f32, f32, f32), x: f32, fx: f32) -> (f32, f32, f32, f32) {
    if fx <= 0.0 {
        (a, fa, x, fx)
    } else {
        (x, fx, b, fb)
    }
}

/// Narrows a bracket with `f(a) > 0 >= f(b)`.
pub fn refine(
    f: &impl Fn(f32) -> f32,
    mut a: f32,
    mut fa: f32,
    mut b: f32,
    mut fb: f32,
    how: Refine,
) -> f32 {
    match how {
        Refine::None => b,
        Refine::Neubauer => {
            for _ in 0..NEUBAUER_STEPS {
                // fa > 0 >= fb, so the denominator is positive.
                let x = a + (b - a) * (fa / (fa - fb));
                (a, fa, b, fb) = narrow((a, fa, b, fb), x, f(x));
            }
            a + (b - a) * (fa / (fa - fb))
        }
        Refine::Bisect => {
            for _ in 0..BISECT_STEPS {
                let m = 0.5 * (a + b);
                let fm = f(m);
                if fm <= 0.0 {
                    b = m;
                } else {
                    a = m;
                }
            }
            0.5 * (a + b)
        }
        // The searches refine with secant steps of their own.
        Refine::Secant | Refine::Adaptive | Refine::Exact => {
            // Secant through the last two iterates, clamped into the bracket, which each step
            // also narrows so that a bad step cannot leave the root behind.
            let (mut x0, mut f0, mut x1, mut f1) = (a, fa, b, fb);
            for _ in 0..SECANT_STEPS {
                let denom = f1 - f0;
                if denom == 0.0 || f1 == 0.0 {
                    break;
                }
                let x = (x1 - f1 * (x1 - x0) / denom).clamp(a, b);
                let fx = f(x);
                (a, fa, b, fb) = narrow((a, fa, b, fb), x, fx);
                (x0, f0, x1, f1) = (x1, f1, x, fx);
            }
            // One last interpolation across the final bracket.
            let denom = fa - fb;
            if denom > 0.0 {
                a + (b - a) * (fa / denom)
            } else {
                b
            }
        }
    }
}
