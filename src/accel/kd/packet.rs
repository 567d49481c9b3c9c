//! The kd-tree's packet walk: eight rays walk the kd-tree together with one shared stack of far children;
//! each stack entry is a node and per-lane `t` ranges, a lane being inactive where its range is
//! empty. At a leaf, every cell is sampled for all lanes that pass it at once (SIMD sampling),
//! each lane keeping its nearest hit; lanes that have hit retire from the mask. At every node
//! the lanes' ranges are first clipped to the box of the node's cells (`KdTree::bounds`); a
//! leaf's cells are sampled by the shared [`Nearest8::sample_run`].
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

use super::single::trace_range;
use super::{KdNode, KdTree};
use crate::accel::Scratch;
use crate::accel::leaf::Nearest8;
use crate::cells::CellGrid;
use crate::ray::packet::{clip_box8_with, finite_axes};
use crate::ray::{PacketHits, RayPacket};
use crate::sample::SampleSettings;
use crate::simd::{F8, LANES, arr, bits, le, mask, select, splat};

/// The packet walk; lanes still alive are finished as single rays once no more than
/// `single_at` remain, and a cell that no more than `single_at` lanes pass is sampled lane by
/// lane (0: never).
pub(super) fn trace_packet(
    tree: &KdTree,
    cells: &CellGrid,
    p: &RayPacket,
    settings: &SampleSettings,
    scratch: &mut Scratch,
    single_at: u32,
) -> PacketHits {
    if p.valid == 0 {
        return PacketHits::none();
    }
    let rays = p;
    // All lanes must agree on the direction's sign on every axis to walk together.
    let mut neg = [false; 3];
    for (a, n) in neg.iter_mut().enumerate() {
        let s = bits(rays.dir[a].is_sign_negative()) & p.valid;
        if s != 0 && s != p.valid {
            return single_rays(
                tree,
                cells,
                p,
                p.valid,
                &[f32::NEG_INFINITY; LANES],
                settings,
                scratch,
                PacketHits::none(),
            );
        }
        *n = s != 0;
    }
    crate::count!(scratch.counters.rays += p.valid.count_ones());
    let inv = p.inv;
    let finite = finite_axes(p);
    let t0 = F8::from(p.t0);
    let t1 = F8::from(p.t1);
    let inf = splat(f32::INFINITY);
    let valid = mask(p.valid);
    let mut best = Nearest8::new();
    let mut done = 0u32;

    scratch.packet_stack.clear();
    let mut index = 0usize;
    let mut tmin = select(valid, t0, inf);
    let mut tmax = select(valid, t1, -inf);
    loop {
        let live = bits(le(tmin, tmax)) & p.valid & !done;
        if live == 0 {
            // Nothing left here: the next stack entry with a live lane.
            let mut resumed = false;
            while let Some((i, a, b)) = scratch.packet_stack.pop() {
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
            for &(_, a, b) in scratch.packet_stack.iter() {
                from = from.min(select(le(a, b), a, inf));
            }
            let from = arr(from);
            // Lanes with a hit are done, so every graded lane keeps its hit.
            let found = best.hits(done);
            return single_rays(tree, cells, p, alive, &from, settings, scratch, found);
        }
        crate::count!(scratch.counters.packet_steps += 1);
        crate::count!(scratch.counters.active_lanes += live.count_ones());
        crate::count!(scratch.counters.nodes += 1);
        // Only the part of each lane's range that passes the node's cells' box matters.
        let [lo, hi] = tree.bounds[index];
        let (enter, exit) = clip_box8_with(rays, finite, lo, hi);
        tmin = tmin.fast_max(enter);
        tmax = tmax.fast_min(exit);
        let live = live & bits(le(tmin, tmax));
        if live == 0 {
            tmax = -inf;
            continue;
        }
        let node = tree.nodes[index];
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
                    scratch.packet_stack.push((far as u32, far_min, far_max));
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
        let run = tree.leaf_run(node);
        best.sample_run(cells, run, p, finite, live, settings, scratch, single_at);
        done |= best.found() & live;
        tmax = -inf;
    }
    best.hits(done)
}

/// Traces lanes `lanes` one by one from `from` (or their start), keeping hits already in `out`.
#[allow(clippy::too_many_arguments)]
fn single_rays(
    tree: &KdTree,
    cells: &CellGrid,
    p: &RayPacket,
    lanes: u32,
    from: &[f32; LANES],
    settings: &SampleSettings,
    scratch: &mut Scratch,
    mut out: PacketHits,
) -> PacketHits {
    for (l, &from) in from.iter().enumerate() {
        if lanes & (1 << l) == 0 || from == f32::INFINITY {
            continue;
        }
        crate::count!(scratch.counters.rays += 1);
        let start = from.max(p.t0[l]);
        let ray = p.lane(l);
        let hit = trace_range(
            tree, cells, &ray, start, p.t1[l], p.t0[l], p.t1[l], settings, scratch,
        );
        out.set(l, hit);
    }
    out
}
