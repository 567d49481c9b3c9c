//! `kd-packet`: eight rays walk the kd-tree together with one shared stack of far children;
//! each stack entry is a node and per-lane `t` ranges, a lane being inactive where its range is
//! empty. At a leaf, every cell is sampled for all lanes that pass it at once (SIMD sampling),
//! each lane keeping its nearest hit; lanes that have hit retire from the mask. At every node
//! the lanes' ranges are first clipped to the box of the node's cells (`KdTree::bounds`).
//!
//! Policy where lanes disagree: the near child of a split is chosen by the direction's sign on
//! its axis, so the packet is traced together only when all its lanes share the sign on every
//! axis; otherwise its rays are traced one by one. Primary rays of a 4×2 pixel block disagree
//! only next to the image lines through the view axis, so this costs little and keeps the
//! shared walk simple and exactly front to back for every lane.
//!
//! Zero direction components get an infinite inverse of their sign (`simd::inverse`), and a
//! split `t` that comes out NaN (a ray lying in the plane) keeps the lane below the plane, as
//! the single-ray walk does; each lane visits exactly the nodes the single-ray walk visits.

use super::kd::trace_range;
use super::{Isosurface, PacketHits, RayPacket, Scratch, Traversal};
use crate::kdtree::KdNode;
use crate::ray::packet::{clip_box8_with, finite_axes};
use crate::sample::packet::{first_hit_x8, scalar_lanes};
use crate::sample::{CellHit, GridRay, SampleSettings};
use crate::simd::{F8, LANES, arr, bits, eq, le, lt, mask, min_lane, select, splat};

pub struct KdPacket;

impl Traversal for KdPacket {
    fn trace(
        &self,
        iso: &Isosurface,
        ray: &GridRay,
        t0: f32,
        t1: f32,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> Option<CellHit> {
        super::kd::Kd.trace(iso, ray, t0, t1, settings, scratch)
    }

    fn trace_packet(
        &self,
        iso: &Isosurface,
        p: &RayPacket,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> PacketHits {
        trace_packet(iso, p, settings, scratch, 0)
    }
}

/// The packet walk; lanes still alive are finished as single rays once no more than
/// `single_at` remain, and a cell that no more than `single_at` lanes pass is sampled lane by
/// lane (0: never).
pub(super) fn trace_packet(
    iso: &Isosurface,
    p: &RayPacket,
    settings: &SampleSettings,
    scratch: &mut Scratch,
    single_at: u32,
) -> PacketHits {
    let out = [None; LANES];
    if p.valid == 0 {
        return PacketHits::new(out);
    }
    let rays = &p.soa;
    // All lanes must agree on the direction's sign on every axis to walk together.
    let mut neg = [false; 3];
    for (a, n) in neg.iter_mut().enumerate() {
        let s = bits(rays.dir[a].is_sign_negative()) & p.valid;
        if s != 0 && s != p.valid {
            return PacketHits::new(single_rays(
                iso,
                p,
                p.valid,
                &[f32::NEG_INFINITY; LANES],
                settings,
                scratch,
                out,
            ));
        }
        *n = s != 0;
    }
    crate::count!(scratch.counters.rays += p.valid.count_ones());
    let inv = p.inv;
    let finite = finite_axes(&inv);
    let t0 = F8::from(p.t0);
    let t1 = F8::from(p.t1);
    let inf = splat(f32::INFINITY);
    let valid = mask(p.valid);
    let mut best_t = inf;
    let mut best_enter = inf;
    let mut best_cell = splat(0.0);
    let mut best_grad = [splat(0.0); 3];
    let mut graded = 0u32;
    let mut entered = 0u32;
    let mut done = 0u32;

    let stack = &mut scratch.packet_stack;
    stack.clear();
    let mut index = 0usize;
    let mut tmin = select(valid, t0, inf);
    let mut tmax = select(valid, t1, -inf);
    loop {
        let live = bits(le(tmin, tmax)) & p.valid & !done;
        if live == 0 {
            // Nothing left here: the next stack entry with a live lane.
            let mut resumed = false;
            while let Some((i, a, b)) = stack.pop() {
                if bits(le(a, b)) & !done != 0 {
                    (index, tmin, tmax) = (i as usize, a, b);
                    resumed = true;
                    break;
                }
            }
            if !resumed {
                break;
            }
            continue;
        }
        let alive = p.valid & !done;
        if alive.count_ones() <= single_at {
            // Few lanes left: finish each from where it got to, as a single ray.
            let mut from = select(mask(live), tmin, inf);
            for &(_, a, b) in stack.iter() {
                from = from.min(select(le(a, b), a, inf));
            }
            let from = arr(from);
            // Lanes with a hit are done, so every graded lane keeps its hit.
            let found = collect(done, best_t, best_cell, entered);
            return PacketHits {
                hits: single_rays(iso, p, alive, &from, settings, scratch, found),
                graded: graded & !alive,
                grad: best_grad,
            };
        }
        crate::count!(scratch.counters.packet_steps += 1);
        crate::count!(scratch.counters.active_lanes += live.count_ones());
        crate::count!(scratch.counters.nodes += 1);
        // Only the part of each lane's range that passes the node's cells' box matters.
        let [lo, hi] = iso.tree.bounds[index];
        let (enter, exit) = clip_box8_with(rays, &inv, finite, lo, hi);
        tmin = tmin.fast_max(enter);
        tmax = tmax.fast_min(exit);
        let live = live & bits(le(tmin, tmax));
        if live == 0 {
            tmax = -inf;
            continue;
        }
        let node = iso.tree.nodes[index];
        if !node.is_leaf() {
            let axis = node.axis();
            let plane = splat(node.split() as f32);
            // Per lane the single-ray walk's choices: a lane lying in the plane (0 · ∞ = NaN)
            // stays below it. After that no operand is NaN, so the plain min and max serve.
            let ts = (plane - rays.origin[axis]) * inv[axis];
            let ts = select(ts.is_nan(), if neg[axis] { -inf } else { inf }, ts);
            let below = KdNode::below(index);
            let (near, far) = if neg[axis] {
                (below + 1, below)
            } else {
                (below, below + 1)
            };
            let lm = mask(live);
            let go_near = lm & le(tmin, ts);
            let go_far = lm & le(ts, tmax);
            let (any_near, any_far) = (bits(go_near) != 0, bits(go_far) != 0);
            if any_far {
                let far_min = select(go_far, tmin.fast_max(ts), inf);
                let far_max = select(go_far, tmax, -inf);
                if any_near {
                    stack.push((far as u32, far_min, far_max));
                } else {
                    (index, tmin, tmax) = (far, far_min, far_max);
                    continue;
                }
            }
            if any_near {
                index = near;
                tmax = select(go_near, tmax.fast_min(ts), -inf);
                tmin = select(go_near, tmin, inf);
            } else {
                tmax = -inf;
            }
            continue;
        }
        // A leaf: every cell for the lanes that pass it; each lane keeps its nearest hit.
        // Cells in order of their nearest lane entry, so that a lane that hits early skips
        // the cells behind its hit.
        let (order, segs) = (&mut scratch.packet_cells, &mut scratch.packet_segs);
        order.clear();
        segs.clear();
        let lm = mask(live);
        for &cell in iso.tree.leaf_run(node) {
            let c = cell as usize;
            let (enter, exit) =
                clip_box8_with(rays, &inv, finite, iso.cells.lo[c], iso.cells.hi[c]);
            let a = enter.max(t0) + splat(0.0);
            let b = exit.min(t1);
            let key = min_lane(select(lm & le(a, b), a, inf));
            if key < f32::INFINITY {
                order.push((key, cell, segs.len() as u32));
                segs.push((a, b));
            }
        }
        sort_cells(order);
        for i in 0..scratch.packet_cells.len() {
            let (_, cell, k) = scratch.packet_cells[i];
            let (a, b) = scratch.packet_segs[k as usize];
            let want = live & bits(le(a, b)) & bits(le(a, best_enter));
            if want == 0 {
                continue;
            }
            crate::count!(scratch.counters.cells += want.count_ones());
            crate::count!(scratch.counters.samples += want.count_ones() * settings.samples);
            let h = if want.count_ones() <= single_at {
                scalar_lanes(&iso.cells, cell, rays, a, b, want, settings)
            } else {
                first_hit_x8(
                    &iso.cells,
                    cell,
                    rays,
                    a,
                    b,
                    want,
                    settings,
                    &mut scratch.corners,
                )
            };
            if h.hit == 0 {
                continue;
            }
            let (ta, aa) = (F8::from(h.t), a);
            // Nearest hit; a tie goes to the cell entered first, then the lower index, as the
            // single-ray path orders them.
            let better = lt(ta, best_t) | (eq(ta, best_t) & lt(aa, best_enter));
            let take = bits(better) & h.hit;
            if take == 0 {
                continue;
            }
            let m = mask(take);
            best_t = select(m, ta, best_t);
            best_enter = select(m, aa, best_enter);
            // The cell index rides in the bits of a float lane: a blend, not a branch a lane.
            best_cell = select(m, F8::from(f32::from_bits(cell)), best_cell);
            entered = (entered & !take) | (h.entered & take);
            graded = (graded & !take) | (h.graded & take);
            for (g, &hg) in best_grad.iter_mut().zip(&h.grad) {
                *g = select(m, hg, *g);
            }
        }
        done |= bits(lt(best_t, inf)) & live;
        tmax = -inf;
    }
    PacketHits {
        hits: collect(done, best_t, best_cell, entered),
        graded: graded & done,
        grad: best_grad,
    }
}

/// Orders a leaf's cells by their key, then index. Leaves hold a few cells, for which an
/// insertion sort is cheaper than the general sort's set-up.
fn sort_cells(order: &mut [(f32, u32, u32)]) {
    let before = |x: &(f32, u32, u32), y: &(f32, u32, u32)| (x.0, x.1) < (y.0, y.1);
    if order.len() > 8 {
        order.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        return;
    }
    for i in 1..order.len() {
        let mut j = i;
        while j > 0 && before(&order[j], &order[j - 1]) {
            order.swap(j, j - 1);
            j -= 1;
        }
    }
}

/// The hits of the lanes in `done`; `best_cell` holds cell indices as float bits.
fn collect(done: u32, best_t: F8, best_cell: F8, entered: u32) -> [Option<CellHit>; LANES] {
    let bt = arr(best_t);
    let best_cell = arr(best_cell).map(f32::to_bits);
    std::array::from_fn(|l| {
        (done & (1 << l) != 0 && bt[l] < f32::INFINITY).then(|| CellHit {
            t: bt[l],
            cell: best_cell[l],
            entered_inside: entered & (1 << l) != 0,
        })
    })
}

/// Traces lanes `lanes` one by one from `from` (or their start), keeping hits already in `out`.
fn single_rays(
    iso: &Isosurface,
    p: &RayPacket,
    lanes: u32,
    from: &[f32; LANES],
    settings: &SampleSettings,
    scratch: &mut Scratch,
    mut out: [Option<CellHit>; LANES],
) -> [Option<CellHit>; LANES] {
    for l in 0..LANES {
        if lanes & (1 << l) == 0 || from[l] == f32::INFINITY {
            continue;
        }
        crate::count!(scratch.counters.rays += 1);
        let start = from[l].max(p.t0[l]);
        out[l] = trace_range(
            iso, &p.rays[l], start, p.t1[l], p.t0[l], p.t1[l], settings, scratch,
        );
    }
    out
}
