//! The kd-trees' packet walk, for any [`KdLayout`]: eight rays walk the tree together with one
//! shared stack of far children; each stack entry is a node and per-lane `t` ranges, a lane
//! being inactive where its range is empty. At a leaf, every cell is sampled for all lanes that
//! pass it at once (SIMD sampling), each lane keeping its nearest hit; lanes that have hit
//! retire from the mask. At every node the lanes' ranges are first clipped to the box of the
//! node's cells (`KdLayout::node_bounds`); a leaf's cells are sampled by the shared
//! [`Nearest8::sample_run`].
//!
//! Policy where lanes disagree: the near child of a split is chosen by the direction's sign on
//! its axis, so the packet is traced together only when all its lanes share the sign on every
//! axis; otherwise its rays are traced one by one. Primary rays of a 4×2 pixel block disagree
//! only next to the image lines through the view axis, so this costs little and keeps the
//! shared walk simple and exactly front to back for every lane.
//!
//! Zero direction components get an infinite inverse of their sign (`simd::inverse`), and a
//! split `t` that comes out NaN (a ray lying in the plane) sends the lane to both sides, as
//! the single-ray walk does; each lane visits exactly the nodes the single-ray walk visits.
//! A lane with a hit stays in the walk only for stacked far children that start no later than
//! its hit cell's entry (the rule of `accel::leaf`).
//!
//! A packet starts at `RayPacket::entry`, which [`entry`] finds for a tile's frustum: the
//! steps above it, where every lane would go to one child, are not taken.

use super::layout::{KdLayout, TaggedNode};
use super::single::trace_range;
use crate::accel::leaf::{Nearest8, Ranked};
use crate::accel::{Query, Scratch};
use crate::ray::packet::{clip_box8_with, finite_axes};
use crate::ray::{Frustum, PacketHits, RayPacket};
use crate::simd::{F8, LANES, arr, bits, le, lt, mask, select, splat};

/// The packet walk; lanes still alive are finished as single rays once no more than
/// `single_at` remain, and a cell that no more than `single_at` lanes pass is sampled lane by
/// lane (0: never).
pub(crate) fn trace_packet<T: KdLayout>(
    tree: &T,
    q: Query,
    p: &RayPacket,
    single_at: u32,
    scratch: &mut Scratch,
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
            let none = (PacketHits::none(), [f32::INFINITY; LANES]);
            let from = [f32::NEG_INFINITY; LANES];
            return single_rays(tree, q, p, p.valid, &from, none, scratch);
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
    // Per axis, the infinity on the far side (taken by index in the loop: a branch on the
    // axis there was mispredicted as often as the axes change).
    let beyond = neg.map(|n| if n { -inf } else { inf });
    let mut best = Nearest8::new();
    let mut done = 0u32;

    scratch.packet_stack.clear();
    let mut index = p.entry as usize;
    let mut tmin = select(valid, t0, inf);
    let mut tmax = select(valid, t1, -inf);
    loop {
        // Where nothing is left here, the walk goes on at the next stack entry with a live
        // lane: a lane is live there while it has no hit, or where the entry starts no later
        // than its hit cell's entry (a cell there could come first by the rule).
        let at = (&mut index, &mut tmin, &mut tmax);
        let live = best.live_lanes(&mut scratch.packet_stack, p.valid, at);
        if live == 0 {
            break;
        }
        let alive = p.valid & !done;
        if alive.count_ones() <= single_at {
            // Few lanes left: finish each from where it got to, as a single ray.
            let mut from = select(mask(live), tmin, inf);
            for &(_, a, b) in scratch.packet_stack.iter() {
                from = from.min(select(le(a, b.fast_min(best.enter)), a, inf));
            }
            // The lanes still looking, and those with a hit that a stacked cell could still
            // come before (almost never).
            let rest = alive | (done & bits(lt(from, inf)));
            let found = (best.hits(done), arr(best.enter));
            return single_rays(tree, q, p, rest, &arr(from), found, scratch);
        }
        crate::count!(scratch.counters.packet_steps += 1);
        crate::count!(scratch.counters.active_lanes += live.count_ones());
        crate::count!(scratch.counters.nodes += 1);
        // Only the part of each lane's range that passes the node's cells' box matters.
        let [lo, hi] = tree.node_bounds(index);
        let (enter, exit) = clip_box8_with(rays, finite, lo, hi);
        tmin = tmin.fast_max(enter);
        tmax = tmax.fast_min(exit);
        let live = live & bits(le(tmin, tmax));
        if live == 0 {
            tmax = -inf;
            continue;
        }
        let node = tree.node(index);
        if !node.is_leaf() {
            let axis = node.axis();
            let plane = splat(tree.plane(index, node));
            // Per lane the single-ray walk's choices. A lane lying in the plane (0 · ∞ = NaN)
            // goes to both sides over its whole range; its `ts` is made infinite so that no
            // operand below is NaN and the plain min and max serve.
            let ts = (plane - rays.origin[axis]) * inv[axis];
            let in_plane = ts.is_nan();
            let flat = bits(in_plane) & live;
            let ts = select(in_plane, beyond[axis], ts);
            let (below, above) = tree.children(index, node);
            let (near, far) = if neg[axis] {
                (above, below)
            } else {
                (below, above)
            };
            let lm = mask(live);
            let (mut go_near, mut go_far) = (lm & le(tmin, ts), lm & le(ts, tmax));
            let (mut far_lo, mut near_hi) = (tmin.fast_max(ts), tmax.fast_min(ts));
            if flat != 0 {
                let f = mask(flat);
                (go_near, go_far) = (go_near | f, go_far | f);
                (far_lo, near_hi) = (select(f, tmin, far_lo), select(f, tmax, near_hi));
            }
            let (any_near, any_far) = (bits(go_near) != 0, bits(go_far) != 0);
            if any_far {
                let far_min = select(go_far, far_lo, inf);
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
                tmax = select(go_near, near_hi, -inf);
                tmin = select(go_near, tmin, inf);
            } else {
                tmax = -inf;
            }
            continue;
        }
        // A leaf: every cell for the lanes that pass it; each lane keeps its nearest hit.
        let run = tree.leaf_run(index, node);
        best.sample_run(q, run, p, finite, live, single_at, scratch);
        done |= best.found() & live;
        tmax = -inf;
    }
    best.hits(done)
}

/// The deepest node on the path from the root along which every ray of `frustum` goes to
/// one child only, the other child's box being out of the frustum's reach: a walk started
/// there finds what it finds from the root. Its ranges there are those the walk from the
/// root would have (the node's box lies inside every box and on the side of every plane
/// above it, and the clip is monotone), and the walk from the root takes no lane into the
/// subtrees left out, or none past their box clip.
pub(crate) fn entry<T: KdLayout>(tree: &T, frustum: &Frustum) -> u32 {
    let mut index = 0usize;
    loop {
        let node = tree.node(index);
        if node.is_leaf() {
            return index as u32;
        }
        let (below, above) = tree.children(index, node);
        let meets = |i: usize| frustum.may_meet(tree.node_bounds(i));
        index = match (meets(below), meets(above)) {
            (true, false) => below,
            (false, true) => above,
            _ => return index as u32,
        };
    }
}

/// Traces lanes `lanes` one by one from `from` (or their start), keeping the hits already in
/// `found.0` (with their cells' entries, `found.1`) unless a cell comes before them by the rule.
fn single_rays<T: KdLayout>(
    tree: &T,
    q: Query,
    p: &RayPacket,
    lanes: u32,
    from: &[f32; LANES],
    found: (PacketHits, [f32; LANES]),
    scratch: &mut Scratch,
) -> PacketHits {
    let (mut out, enter) = found;
    for (l, &from) in from.iter().enumerate() {
        if lanes & (1 << l) == 0 || from == f32::INFINITY {
            continue;
        }
        crate::count!(scratch.counters.rays += 1);
        let start = from.max(p.t0[l]);
        let ray = p.lane(l);
        let before = out.lane(l).map(|hit| Ranked {
            hit,
            enter: enter[l],
        });
        let (t0, t1) = (p.t0[l], p.t1[l]);
        let best = trace_range(tree, q, &ray, [start, t1], [t0, t1], before, scratch);
        // A hit kept keeps its gradient.
        if best.map(|b| (b.hit, b.enter)) != before.map(|b| (b.hit, b.enter)) {
            out.set(l, best.map(|b| b.hit));
        }
    }
    out
}
