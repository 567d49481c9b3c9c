//! The macrocell grid's single-ray walk: a 3D DDA (Amanatides and Woo 1987) from macrocell to
//! macrocell in the order the ray enters them, each macrocell's cells handed to the shared
//! sampler with the best hit so far.
//!
//! The walk is event by event: at each crossing `t` (the nearest exit plane over the axes) it
//! visits every macrocell the ray touches at `t` and has not visited yet, so a ray through an
//! edge or a corner of the lattice also visits the macrocells it only touches there (a cell in
//! them may be a single-point candidate by the rule of `accel::leaf`). Crossing times are
//! `(plane - o) · (1 / d)`, `clip_box`'s formula, so where the cells' clips tie the walk's
//! events tie too. An axis the ray does not cross (a zero component, or one whose inverse is
//! infinite) keeps the macrocells whose slab holds the origin: one, or both where the origin
//! lies in a lattice plane, as `clip_box` keeps the cells on both sides of a plane the ray lies
//! in.

use super::MacroGrid;
use crate::accel::leaf::{Ranked, first_hit_in_run};
use crate::accel::{Query, Scratch};
use crate::ray::{GridRay, clip_box};

/// One axis of a walk: the macrocell indices visited at the current event, from `first` to
/// `cur` in walk order (`step` apart).
#[derive(Clone, Copy)]
struct Axis {
    moving: bool,
    step: i32,
    first: i32,
    cur: i32,
    n: i32,
    o: f32,
    d: f32,
    inv: f32,
    /// When the ray leaves slab `cur` (infinite on an axis it does not cross).
    t_exit: f32,
}

impl Axis {
    #[inline(always)]
    fn inside(&self, k: i32) -> bool {
        (0..self.n).contains(&k)
    }

    /// When the ray crosses lattice plane `k` of this axis.
    #[inline(always)]
    fn cross(&self, g: &MacroGrid, a: usize, k: i32) -> f32 {
        (g.plane(a, k) - self.o) * self.inv
    }

    /// When the ray enters and leaves macrocell slab `k`.
    #[inline(always)]
    fn entry(&self, g: &MacroGrid, a: usize, k: i32) -> f32 {
        self.cross(g, a, k + (self.step < 0) as i32)
    }

    #[inline(always)]
    fn exit(&self, g: &MacroGrid, a: usize, k: i32) -> f32 {
        self.cross(g, a, k + (self.step > 0) as i32)
    }

    /// The slab that coordinate `x` is in, clamped to the lattice.
    #[inline(always)]
    fn guess(&self, g: &MacroGrid, a: usize, x: f32) -> i32 {
        let k = ((x - g.origin[a]) / g.size).floor();
        (k.clamp(-1.0, self.n as f32) as i32).clamp(0, self.n - 1)
    }

    /// Sets the slabs a moving ray is in at `t`: `cur` the last it enters by then, `first`
    /// the first it has not left before then (they differ where `t` is on a plane). The
    /// position's rounding puts the guess at most a slab off; the crossing times settle it.
    fn locate(&mut self, g: &MacroGrid, a: usize, t: f32) {
        let mut c = self.guess(g, a, self.o + t * self.d);
        while self.entry(g, a, c) > t && self.inside(c - self.step) {
            c -= self.step;
        }
        while self.inside(c + self.step) && self.entry(g, a, c + self.step) <= t {
            c += self.step;
        }
        let mut f = c;
        while self.inside(f - self.step) && self.exit(g, a, f - self.step) >= t {
            f -= self.step;
        }
        (self.first, self.cur) = (f, c);
        self.t_exit = self.exit(g, a, c);
    }
}

/// Walks the macrocells the ray meets on `walk = [from, to]` of its clipped range `[t0, t1]`;
/// cells are sampled over their whole segment within `[t0, t1]`, so a walk resumed part way
/// (the packet walk's single rays) samples what a full walk would. `best` is a hit found
/// before, which a cell of this walk replaces only where it comes first by the rule.
pub(super) fn walk(
    g: &MacroGrid,
    q: Query,
    ray: &GridRay,
    [from, to]: [f32; 2],
    [t0, t1]: [f32; 2],
    mut best: Option<Ranked>,
    s: &mut Scratch,
) -> Option<Ranked> {
    // `clip_box` itself, not `clip_range`: where a component's inverse is infinite (a
    // subnormal one) and the origin lies on a face, `0 · ∞` is NaN, which `clip_box` (so
    // `linear`) passes over and `clip_range`'s min would turn into an empty range.
    let [lo, hi] = g.bounds;
    let Some((enter, exit, _)) = clip_box(ray.origin, ray.dir, lo, hi) else {
        return best;
    };
    let (ta, tb) = (enter.max(from), exit.min(to));
    if ta > tb || ta.is_nan() || tb.is_nan() {
        return best;
    }
    let dims = g.lattice.dims.as_ivec3();
    let mut axes = [Axis {
        moving: false,
        step: 1,
        first: 0,
        cur: 0,
        n: 1,
        o: 0.0,
        d: 0.0,
        inv: 0.0,
        t_exit: f32::INFINITY,
    }; 3];
    for (a, ax) in axes.iter_mut().enumerate() {
        let (o, d) = (ray.origin[a], ray.dir[a]);
        let inv = 1.0 / d;
        ax.n = dims[a];
        (ax.o, ax.d, ax.inv) = (o, d, inv);
        ax.moving = d != 0.0 && inv.is_finite();
        if ax.moving {
            ax.step = if d < 0.0 { -1 } else { 1 };
            ax.locate(g, a, ta);
        } else {
            // The slabs that hold the origin: the guess is at most one off.
            let guess = ax.guess(g, a, o);
            let holds = |k: i32| g.plane(a, k) <= o && o <= g.plane(a, k + 1);
            let lo = (guess - 1).max(0);
            let hi = (guess + 1).min(ax.n - 1);
            let Some(f) = (lo..=hi).find(|&k| holds(k)) else {
                return best;
            };
            let c = (lo..=hi).rev().find(|&k| holds(k)).unwrap_or(f);
            (ax.first, ax.cur) = (f, c);
        }
    }
    // Everything the ray is in at `ta`.
    visit(g, q, ray, [t0, t1], &axes, [false; 3], &mut best, s);
    if !axes.iter().any(|ax| ax.moving) {
        return best;
    }
    loop {
        let single = axes.iter().all(|ax| ax.first == ax.cur);
        let here = g.lattice.index(axes.map(|ax| ax.cur as u32).into());
        // In one empty macrocell, `empty` cubes around it are empty too: the ray leaps to where
        // it leaves the largest of them and picks up the slabs it is in there. A leap costs a
        // few steps' work, so it is taken where it crosses at least two macrocells an axis.
        let reach = g.empty[here] as i32 - 1;
        let t_next = next_crossing(&axes);
        if reach >= LEAP && single {
            let mut t_leap = f32::INFINITY;
            for (a, ax) in axes.iter().enumerate().filter(|(_, ax)| ax.moving) {
                let k = (ax.cur + ax.step * reach).clamp(0, ax.n - 1);
                t_leap = t_leap.min(ax.exit(g, a, k));
            }
            if t_leap > tb || best.is_some_and(|b| t_leap > b.enter) {
                return best;
            }
            // Where the cube ends at the lattice's edge the leap may be no further than the
            // next plane: the step below then leaves the lattice.
            if t_leap > t_next {
                crate::count!(s.counters.nodes += 1);
                for (a, ax) in axes.iter_mut().enumerate().filter(|(_, ax)| ax.moving) {
                    ax.locate(g, a, t_leap);
                }
                visit(g, q, ray, [t0, t1], &axes, [false; 3], &mut best, s);
                continue;
            }
        }
        if t_next > tb || best.is_some_and(|b| t_next > b.enter) {
            return best;
        }
        // The common step: one axis crosses alone into a slab it does not only touch.
        let tied = axes.map(|ax| ax.t_exit == t_next);
        if single && tied.iter().filter(|&&t| t).count() == 1 {
            let a = tied.iter().position(|&t| t).unwrap_or(0);
            let ax = &mut axes[a];
            let k = ax.cur + ax.step;
            if !ax.inside(k) {
                return best;
            }
            let t_exit = ax.exit(g, a, k);
            if t_exit != t_next {
                (ax.first, ax.cur, ax.t_exit) = (k, k, t_exit);
                crate::count!(s.counters.nodes += 1);
                let run = g.run(g.lattice.index(axes.map(|ax| ax.cur as u32).into()));
                if !run.is_empty()
                    && let Some(h) = first_hit_in_run(q, ray, run, [t0, t1], best, s)
                {
                    best = Some(h);
                }
                continue;
            }
        }
        // Each axis crossing at `t_next` steps into its next slab (and past any slab it
        // only touches there); the ray is then in every combination of the old and new slabs.
        let (mut stepped, mut leaving) = ([false; 3], false);
        let mut next = axes;
        for (a, ax) in axes.iter().enumerate() {
            if !ax.moving {
                continue;
            }
            next[a].first = ax.cur;
            if !tied[a] {
                continue;
            }
            let mut k = ax.cur + ax.step;
            if !ax.inside(k) {
                leaving = true;
                continue;
            }
            while ax.inside(k + ax.step) && ax.exit(g, a, k) == t_next {
                k += ax.step;
            }
            (next[a].cur, next[a].t_exit) = (k, ax.exit(g, a, k));
            stepped[a] = true;
        }
        if stepped.iter().any(|&s| s) {
            visit(g, q, ray, [t0, t1], &next, stepped, &mut best, s);
        } else if !leaving {
            // No axis crosses at `t_next`: every axis that moves has NaN crossing times (a NaN
            // origin) and `t_next` is a fixed axis's infinite exit; the walk would not move.
            return best;
        }
        if leaving {
            return best;
        }
        for ax in next.iter_mut().filter(|ax| ax.moving) {
            ax.first = ax.cur;
        }
        axes = next;
    }
}

/// The least reach of an empty cube (in macrocells beyond the one the ray is in) that the
/// walk leaps over.
const LEAP: i32 = 2;

/// The nearest exit plane over the axes.
#[inline(always)]
fn next_crossing(axes: &[Axis; 3]) -> f32 {
    axes[0].t_exit.min(axes[1].t_exit).min(axes[2].t_exit)
}

/// Samples the cells of every macrocell in the product of the axes' ranges, leaving out those
/// at the range's start on every axis of `stepped` (visited before) when any axis stepped.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn visit(
    g: &MacroGrid,
    q: Query,
    ray: &GridRay,
    range: [f32; 2],
    axes: &[Axis; 3],
    stepped: [bool; 3],
    best: &mut Option<Ranked>,
    s: &mut Scratch,
) {
    let any_stepped = stepped.iter().any(|&x| x);
    let mut k = [0i32; 3];
    k[2] = axes[2].first;
    loop {
        k[1] = axes[1].first;
        loop {
            k[0] = axes[0].first;
            loop {
                let old = (0..3).all(|a| !stepped[a] || k[a] == axes[a].first);
                if !(any_stepped && old) {
                    crate::count!(s.counters.nodes += 1);
                    let m = g.lattice.index(k.map(|x| x as u32).into());
                    let run = g.run(m);
                    if !run.is_empty()
                        && let Some(h) = first_hit_in_run(q, ray, run, range, *best, s)
                    {
                        *best = Some(h);
                    }
                }
                if k[0] == axes[0].cur {
                    break;
                }
                k[0] += axes[0].step;
            }
            if k[1] == axes[1].cur {
                break;
            }
            k[1] += axes[1].step;
        }
        if k[2] == axes[2].cur {
            break;
        }
        k[2] += axes[2].step;
    }
}
