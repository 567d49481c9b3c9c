//! The macrocell grid's packet walk, slice by slice as Wald et al.'s coherent grid traversal
//! (2006) walks a grid: along the major axis, the one every lane crosses with one sign (the
//! fastest for the slowest lane), the packet steps through the lattice's slices together. In
//! each slice it takes the rectangle of macrocells that the lanes' segments there span on the
//! other two axes, and samples their cells for every lane at once (the shared
//! [`Nearest8::sample_run`]).
//!
//! The rectangle comes from the lanes' positions where they enter and leave the slice, widened
//! by the rounding those positions can carry, so it holds every macrocell whose cells a lane's
//! clip meets there: a superset, whose extra cells the exact clip of each cell leaves out. A
//! lane retires once its hit cell is entered before the slice's far plane, where every cell
//! behind lies (monotone crossing times, as in `dda.rs`); a tie goes on to the next slice.
//!
//! A packet with no major axis (a lane with a zero component or a sign of its own on every
//! axis) is traced lane by lane by the DDA, and so are the lanes still looking once no more
//! than `single_at` remain.

use super::MacroGrid;
use super::dda::walk;
use crate::accel::leaf::{Nearest8, Ranked};
use crate::accel::{Query, Scratch, trace_lanes};
use crate::ray::packet::{clip_box8_with, finite_axes};
use crate::ray::{PacketHits, RayPacket};
use crate::simd::{F8, arr, bits, finite, ge, le, lt, mask, min_lane, select, splat};

pub(super) fn trace_packet(
    g: &MacroGrid,
    q: Query,
    p: &RayPacket,
    single_at: u32,
    s: &mut Scratch,
) -> PacketHits {
    if p.valid == 0 {
        return PacketHits::none();
    }
    let Some(m) = major_axis(p) else {
        return trace_lanes(g, q, p, s);
    };
    crate::count!(s.counters.rays += p.valid.count_ones());
    let fin = finite_axes(p);
    let [lo, hi] = g.bounds;
    let (enter, exit) = clip_box8_with(p, fin, lo, hi);
    let inf = splat(f32::INFINITY);
    let valid = mask(p.valid);
    let tmin = select(valid, enter.fast_max(F8::from(p.t0)), inf);
    let tmax = select(valid, exit.fast_min(F8::from(p.t1)), -inf);
    let mut live = p.valid & bits(le(tmin, tmax));
    let mut best = Nearest8::new();
    if live == 0 {
        return best.hits(p.valid);
    }
    let neg = p.dir[m].as_array()[live.trailing_zeros() as usize] < 0.0;
    let step = if neg { -1 } else { 1 };
    let n = g.lattice.dims[m] as i32;
    // The slices between the lanes' first and last, one more each side for rounding (a slice
    // no lane's segment meets costs a clip).
    let (first, last) = slices(g, p, m, [tmin, tmax], live);
    let (from, to) = if neg { (last, first) } else { (first, last) };
    let mut k = (from - step).clamp(0, n - 1);
    let end = (to + step).clamp(0, n - 1);
    let (o, inv) = (p.origin[m], p.inv[m]);
    let mut done = 0u32;
    let mut run = std::mem::take(&mut s.cell_run);
    loop {
        let todo = live & !done;
        if todo == 0 {
            break;
        }
        let (near, far) = if neg { (k + 1, k) } else { (k, k + 1) };
        let ts0 = (splat(g.plane(m, near)) - o) * inv;
        let ts1 = (splat(g.plane(m, far)) - o) * inv;
        let a = tmin.fast_max(ts0);
        let b = tmax.fast_min(ts1);
        let want = todo & bits(le(a, b));
        if want != 0 && want.count_ones() <= single_at {
            s.cell_run = run;
            return finish(g, q, p, todo, a, best, s);
        }
        if want != 0 {
            crate::count!(s.counters.packet_steps += 1);
            crate::count!(s.counters.active_lanes += want.count_ones());
            run.clear();
            let rect = rectangle(g, p, m, want, a, b);
            let mut reach = 0;
            if let Some(rect) = rect {
                let (_macros, nearest) = gather(g, m, k, rect, &mut run);
                crate::count!(s.counters.nodes += _macros);
                reach = nearest as i32 - 1;
            }
            if !run.is_empty() {
                best.sample_run(q, &run, p, fin, want, single_at, s);
                done |= want & best.found() & bits(lt(best.enter, ts1));
            } else if reach >= 1 && k != end {
                // Every macrocell of the slice is empty, and so is every macrocell within
                // `reach` of them: the slices up to `reach` on are skipped where the lanes stay
                // within `reach` of the rectangle there.
                let last = if neg {
                    (k - reach).max(end)
                } else {
                    (k + reach).min(end)
                };
                let far = if neg { last } else { last + 1 };
                let t_last = (splat(g.plane(m, far)) - o) * inv;
                let (la, lb) = (tmin.fast_max(ts1), tmax.fast_min(t_last));
                let lanes = todo & bits(le(la, lb));
                let inside = |r: [[i32; 2]; 3], of: [[i32; 2]; 3]| {
                    (0..3).all(|x| {
                        x == m || (r[x][0] >= of[x][0] - reach && r[x][1] <= of[x][1] + reach)
                    })
                };
                let stays = match (rect, rectangle(g, p, m, lanes, la, lb)) {
                    _ if lanes == 0 => true,
                    (Some(of), Some(r)) => inside(r, of),
                    (Some(_), None) => true,
                    _ => false,
                };
                if stays {
                    crate::count!(s.counters.nodes += 1);
                    live &= bits(ge(tmax, t_last));
                    k = last;
                    if k == end {
                        break;
                    }
                    k += step;
                    continue;
                }
            }
        }
        // A lane whose range ends before the far plane is through.
        live &= bits(ge(tmax, ts1));
        if k == end {
            break;
        }
        k += step;
    }
    s.cell_run = run;
    best.hits(p.valid)
}

/// The axis every valid lane crosses with one sign and a finite inverse, taken where the
/// slowest lane's component is largest; `None` where there is none.
fn major_axis(p: &RayPacket) -> Option<usize> {
    let mut pick = None;
    let mut rate = 0.0;
    for a in 0..3 {
        let neg = bits(p.dir[a].is_sign_negative()) & p.valid;
        if bits(finite(p.inv[a])) & p.valid != p.valid || (neg != 0 && neg != p.valid) {
            continue;
        }
        let slowest = min_lane(select(mask(p.valid), p.dir[a].abs(), splat(f32::INFINITY)));
        if slowest > rate {
            (pick, rate) = (Some(a), slowest);
        }
    }
    pick
}

/// The macrocells, on the two axes other than `m`, that the lanes of `want` pass over their
/// segments `[a, b]`: per axis the first and last index, or `None` where that is outside the
/// lattice.
fn rectangle(
    g: &MacroGrid,
    p: &RayPacket,
    m: usize,
    want: u32,
    a: F8,
    b: F8,
) -> Option<[[i32; 2]; 3]> {
    let wm = mask(want);
    let inf = splat(f32::INFINITY);
    let mut rect = [[0; 2]; 3];
    for axis in (0..3).filter(|&x| x != m) {
        let (o, d) = (p.origin[axis], p.dir[axis]);
        let (xa, xb) = (o + a * d, o + b * d);
        let lo = min_lane(select(wm, xa.fast_min(xb), inf));
        let hi = -min_lane(select(wm, -xa.fast_max(xb), inf));
        let omax = -min_lane(select(wm, -o.abs(), inf));
        // `o + t d` is off by a few units in the last place of its terms.
        let slack = 8.0 * f32::EPSILON * (lo.abs().max(hi.abs()) + omax) + 1e-6;
        let to_index = |x: f32| ((x - g.origin[axis]) / g.size).floor();
        let n = g.lattice.dims[axis] as f32;
        let (i0, i1) = (
            to_index(lo - slack).max(0.0),
            to_index(hi + slack).min(n - 1.0),
        );
        if i0 > i1 {
            return None;
        }
        rect[axis] = [i0 as i32, i1 as i32];
    }
    Some(rect)
}

/// Appends the cells of the macrocells of `rect` in slice `k` of axis `m` to `run`; returns
/// how many macrocells that is and the least of their distances to an occupied one.
fn gather(
    g: &MacroGrid,
    m: usize,
    k: i32,
    mut rect: [[i32; 2]; 3],
    run: &mut Vec<u32>,
) -> (u32, u8) {
    rect[m] = [k, k];
    let (mut macros, mut nearest) = (0, u8::MAX);
    for z in rect[2][0]..=rect[2][1] {
        for y in rect[1][0]..=rect[1][1] {
            for x in rect[0][0]..=rect[0][1] {
                let c = g
                    .lattice
                    .index(glam::UVec3::new(x as u32, y as u32, z as u32));
                run.extend_from_slice(g.run(c));
                macros += 1;
                nearest = nearest.min(g.empty[c]);
            }
        }
    }
    (macros, nearest)
}

/// The lowest and highest slice of axis `m` that the lanes of `lanes` are in at the ends of
/// their ranges, from -1 to the slice count.
fn slices(g: &MacroGrid, p: &RayPacket, m: usize, ends: [F8; 2], lanes: u32) -> (i32, i32) {
    let (inf, lm) = (splat(f32::INFINITY), mask(lanes));
    let (mut lo, mut hi) = (inf, inf);
    for t in ends {
        let x = p.origin[m] + t * p.dir[m];
        let k = ((x - splat(g.origin[m])) / splat(g.size)).floor();
        lo = lo.fast_min(select(lm, k, inf));
        hi = hi.fast_min(select(lm, -k, inf));
    }
    let clamp = |k: f32| k.clamp(-1.0, g.lattice.dims[m] as f32) as i32;
    (clamp(min_lane(lo)), clamp(-min_lane(hi)))
}

/// Finishes the lanes of `lanes` one by one by the DDA from `from`, keeping the hits the
/// packet found unless a cell comes before them by the rule.
fn finish(
    g: &MacroGrid,
    q: Query,
    p: &RayPacket,
    lanes: u32,
    from: F8,
    best: Nearest8,
    s: &mut Scratch,
) -> PacketHits {
    let mut out = best.hits(p.valid);
    let (from, enter) = (arr(from), arr(best.enter));
    for (l, &from) in from.iter().enumerate() {
        if lanes & (1 << l) == 0 {
            continue;
        }
        crate::count!(s.counters.rays += 1);
        let ray = p.lane(l);
        let before = out.lane(l).map(|hit| Ranked {
            hit,
            enter: enter[l],
        });
        let (t0, t1) = (p.t0[l], p.t1[l]);
        let found = walk(g, q, &ray, [from.max(t0), t1], [t0, t1], before, s);
        if found.map(|b| (b.hit, b.enter)) != before.map(|b| (b.hit, b.enter)) {
            out.set(l, found.map(|b| b.hit));
        }
    }
    out
}
