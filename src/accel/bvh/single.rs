//! The hierarchy's single-ray walk (Embree's `BVHNIntersector1`): at an inner node both
//! children's boxes are clipped, the walk goes on into the one the ray enters first (the first
//! child on a tie) and stacks the other with its entry `t`.
//!
//! The answer follows the rule of `accel::leaf`. Sibling boxes can overlap, so a leaf's hit
//! does not end the walk: every stacked node that the ray enters no later than the hit cell's
//! entry could still hold a cell that comes first, and is walked, over a range cut at that
//! entry; a leaf hands over only the cells that come before the best hit so far. A node's box
//! holds its cells' boxes, and both are clipped with the same reciprocals, so a node is entered
//! no later than any of its cells.
//!
//! A direction component of exactly zero is never divided by: its slab keeps the whole line
//! where the origin lies in it and nothing otherwise (`ray::clip_range`).

use glam::Vec3;

use super::Bvh;
use super::build::MAX_DEPTH;
use crate::accel::leaf::{Ranked, first_hit_in_run};
use crate::accel::{Query, Scratch};
use crate::ray::{GridRay, clip_range};

/// Stack depth: a depth-first walk holds at most one node per level below the root, and a walk
/// finished from a packet's stack (`packet.rs`) at most one more.
pub(super) const STACK: usize = MAX_DEPTH as usize + 2;

/// Nodes to walk, each with the `t` at which the ray enters its box.
pub(super) struct Stack {
    entries: [(u32, f32); STACK],
    len: usize,
}

impl Stack {
    pub(super) fn new() -> Stack {
        Stack {
            entries: [(0, 0.0); STACK],
            len: 0,
        }
    }

    #[inline]
    pub(super) fn push(&mut self, node: u32, enter: f32) {
        self.entries[self.len] = (node, enter);
        self.len += 1;
    }

    pub(super) fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    fn pop(&mut self) -> Option<(u32, f32)> {
        self.len = self.len.checked_sub(1)?;
        Some(self.entries[self.len])
    }
}

/// The first hit of a ray on `[t0, t1]`, from the root.
pub(super) fn trace(
    bvh: &Bvh,
    q: Query,
    ray: &GridRay,
    t0: f32,
    t1: f32,
    scratch: &mut Scratch,
) -> Option<Ranked> {
    let inv = inverse(ray);
    let [lo, hi] = bvh.bounds[0];
    let (a, b) = clip_range(ray, inv, lo, hi, t0, t1);
    if a > b {
        return None;
    }
    let mut stack = Stack::new();
    stack.push(0, a);
    walk(bvh, q, ray, [t0, t1], stack, None, scratch)
}

/// `1 / dir`, with zero components (never divided by) zero.
#[inline]
pub(super) fn inverse(ray: &GridRay) -> Vec3 {
    Vec3::select(ray.dir.cmpeq(Vec3::ZERO), Vec3::ZERO, ray.dir.recip())
}

/// Walks the nodes of `stack` (and what lies below them) for the ray's range `[t0, t1]`,
/// keeping `best`, a hit found before, unless a cell comes before it by the rule.
pub(super) fn walk(
    bvh: &Bvh,
    q: Query,
    ray: &GridRay,
    [t0, t1]: [f32; 2],
    mut stack: Stack,
    mut best: Option<Ranked>,
    scratch: &mut Scratch,
) -> Option<Ranked> {
    let inv = inverse(ray);
    // The next stacked node that could hold a cell before the best hit.
    while let Some((mut index, enter)) = stack.pop() {
        let limit = best.map_or(t1, |b| b.enter.min(t1));
        if enter > limit {
            continue;
        }
        loop {
            crate::count!(scratch.counters.nodes += 1);
            let node = bvh.nodes[index as usize];
            if node.is_leaf() {
                // A leaf: its cells in order of entry; the first hit is the best so far.
                let run = bvh.leaf_run(node);
                if let Some(hit) = first_hit_in_run(q, ray, run, [t0, t1], best, scratch) {
                    best = Some(hit);
                }
                break;
            }
            // Both children's boxes; the nearer first, the other stacked.
            let c = node.first_child();
            let [lo, hi] = bvh.bounds[c];
            let (a0, b0) = clip_range(ray, inv, lo, hi, t0, limit);
            let [lo, hi] = bvh.bounds[c + 1];
            let (a1, b1) = clip_range(ray, inv, lo, hi, t0, limit);
            let c = c as u32;
            index = match (a0 <= b0, a1 <= b1) {
                (true, true) => {
                    let (near, far, a_far) = if a1 < a0 {
                        (c + 1, c, a0)
                    } else {
                        (c, c + 1, a1)
                    };
                    stack.push(far, a_far);
                    near
                }
                (true, false) => c,
                (false, true) => c + 1,
                (false, false) => break,
            };
        }
    }
    best
}
