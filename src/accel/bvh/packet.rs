//! The hierarchy's packet walk: eight rays walk together with one shared stack of nodes, each
//! stacked with per-lane `t` ranges, a lane being inactive where its range is empty. At an
//! inner node both children's boxes are clipped for all lanes; the packet goes on into the
//! child it enters first (by its smallest lane entry, as Embree's packet walk orders children;
//! the first child on a tie) and stacks the other for the lanes that enter it. A leaf's cells
//! go to the shared [`Nearest8::sample_run`]; lanes with a hit retire, and stay in the walk
//! only for stacked nodes that they enter no later than their hit cell's entry (the rule of
//! `accel::leaf`, as in `single.rs`). The order of the children is a guess for speed only:
//! every lane visits every node whose box its range meets before its best hit, in whatever
//! order, so lanes need not agree on direction signs.
//!
//! Zero direction components get an infinite inverse of their sign and are clipped by
//! `clip_box8_with`'s zero case; a lane with a NaN range is never live.

use super::Bvh;
use super::single::{Stack, walk};
use crate::accel::leaf::{Nearest8, Ranked};
use crate::accel::{Query, Scratch};
use crate::ray::packet::{clip_box8_with, finite_axes};
use crate::ray::{PacketHits, RayPacket};
use crate::simd::{F8, LANES, arr, bits, le, mask, min_lane, select, splat};

/// The packet walk; lanes still looking are finished as single rays once no more than
/// `single_at` remain, and a cell that no more than `single_at` lanes pass is sampled lane by
/// lane (0: never).
pub(super) fn trace_packet(
    bvh: &Bvh,
    q: Query,
    p: &RayPacket,
    single_at: u32,
    scratch: &mut Scratch,
) -> PacketHits {
    if p.valid == 0 {
        return PacketHits::none();
    }
    crate::count!(scratch.counters.rays += p.valid.count_ones());
    let finite = finite_axes(p);
    let inf = splat(f32::INFINITY);
    let mut best = Nearest8::new();
    let mut done = 0u32;

    // The root's box for every valid lane.
    let [lo, hi] = bvh.bounds[0];
    let (enter, exit) = clip_box8_with(p, finite, lo, hi);
    let valid = mask(p.valid);
    let mut tmin = select(valid, F8::from(p.t0).fast_max(enter), inf);
    let mut tmax = select(valid, F8::from(p.t1).fast_min(exit), -inf);
    let mut index = 0usize;
    scratch.packet_stack.clear();
    loop {
        let at = (&mut index, &mut tmin, &mut tmax);
        let live = best.live_lanes(&mut scratch.packet_stack, p.valid, at);
        if live == 0 {
            break;
        }
        if (p.valid & !done).count_ones() <= single_at {
            return single_rays(bvh, q, p, (index, tmin, tmax), &best, done, scratch);
        }
        crate::count!(scratch.counters.packet_steps += 1);
        crate::count!(scratch.counters.active_lanes += live.count_ones());
        crate::count!(scratch.counters.nodes += 1);
        let node = bvh.nodes[index];
        if node.is_leaf() {
            // A leaf: every cell for the lanes that pass it; each lane keeps its nearest hit.
            let run = bvh.leaf_run(node);
            best.sample_run(q, run, p, finite, live, single_at, scratch);
            done |= best.found() & live;
            tmax = -inf;
            continue;
        }
        // Both children's boxes for every live lane, within the lane's range here (a child's
        // box lies in its parent's).
        let c = node.first_child();
        let lm = mask(live);
        let [lo, hi] = bvh.bounds[c];
        let (e0, x0) = clip_box8_with(p, finite, lo, hi);
        let (a0, b0) = (tmin.fast_max(e0), tmax.fast_min(x0));
        let h0 = lm & le(a0, b0);
        let [lo, hi] = bvh.bounds[c + 1];
        let (e1, x1) = clip_box8_with(p, finite, lo, hi);
        let (a1, b1) = (tmin.fast_max(e1), tmax.fast_min(x1));
        let h1 = lm & le(a1, b1);
        let lane_range = |h: F8, a: F8, b: F8| (select(h, a, inf), select(h, b, -inf));
        let (r0, r1) = (lane_range(h0, a0, b0), lane_range(h1, a1, b1));
        let (hit0, hit1) = (bits(h0) != 0, bits(h1) != 0);
        let c = c as u32;
        let (near, far) = match (hit0, hit1) {
            (true, true) => {
                if min_lane(r1.0) < min_lane(r0.0) {
                    ((c + 1, r1), Some((c, r0)))
                } else {
                    ((c, r0), Some((c + 1, r1)))
                }
            }
            (true, false) => ((c, r0), None),
            (false, true) => ((c + 1, r1), None),
            (false, false) => {
                tmax = -inf;
                continue;
            }
        };
        if let Some((f, (a, b))) = far {
            scratch.packet_stack.push((f, a, b));
        }
        (index, (tmin, tmax)) = (near.0 as usize, near.1);
    }
    best.hits(done)
}

/// Finishes the packet as single rays: each lane still looking, and each lane with a hit that a
/// stacked node could still come before (almost never), walks from the node the packet is at
/// (`here`, with the lanes' ranges there) and the stacked nodes it enters, keeping the hits
/// the packet found unless a cell comes before them by the rule.
fn single_rays(
    bvh: &Bvh,
    q: Query,
    p: &RayPacket,
    (index, tmin, tmax): (usize, F8, F8),
    best: &Nearest8,
    done: u32,
    scratch: &mut Scratch,
) -> PacketHits {
    let mut out = best.hits(done);
    let enter = arr(best.enter);
    let (here_a, here_b) = (arr(tmin), arr(tmax));
    for l in 0..LANES {
        if p.valid & (1 << l) == 0 {
            continue;
        }
        // The lane's nodes, bottom of the stack first, so that the node the packet is at is
        // walked first.
        let mut stack = Stack::new();
        for &(i, a, b) in scratch.packet_stack.iter() {
            let (a, b) = (a.as_array()[l], b.as_array()[l].min(enter[l]));
            if a <= b {
                stack.push(i, a);
            }
        }
        if here_a[l] <= here_b[l].min(enter[l]) {
            stack.push(index as u32, here_a[l]);
        }
        if stack.is_empty() {
            continue;
        }
        // Counted as a ray of the packet already.
        let ray = p.lane(l);
        let before = out.lane(l).map(|hit| Ranked {
            hit,
            enter: enter[l],
        });
        let found = walk(bvh, q, &ray, [p.t0[l], p.t1[l]], stack, before, scratch);
        // A hit kept keeps its gradient.
        if found.map(|b| (b.hit, b.enter)) != before.map(|b| (b.hit, b.enter)) {
            out.set(l, found.map(|b| b.hit));
        }
    }
    out
}
