//! The kd-trees' single-ray walk, for any [`KdLayout`]: one ray through the tree, front to back
//! with an explicit stack of far children (thesis 3.1.4; Havran's classification of the nine
//! entry/exit cases reduces to three outcomes: near side only, far side only, or near then far).
//!
//! The near child of a split is the one the direction's sign points away from (below for a
//! positive component), which handles planes behind the origin and an origin on the plane
//! alike. A direction component of exactly zero never crosses its planes: the ray stays on its
//! origin's side, or walks both sides where it lies in the plane, and nothing is divided by it.
//! At every node the range is first clipped to the box of the node's cells
//! (`KdLayout::node_bounds`).
//!
//! The answer follows the rule of `accel::leaf`. A far child's cells are entered no earlier
//! than where the ray crosses its plane, so once a leaf has a hit the walk only goes on to the
//! stacked far children that start no later than the hit cell's entry (there a cell could tie
//! with it), which for almost every ray is none; the far side of a plane the ray lies in is
//! such a child.

use glam::Vec3;

use super::layout::{KdLayout, TaggedNode};
use crate::accel::leaf::{Ranked, first_hit_in_run};
use crate::accel::{Query, Scratch};
use crate::ray::{GridRay, clip_range};

/// Stack depth: more than the deepest tree either builder makes (a ray stacks at most one far
/// child per level).
pub(crate) const STACK: usize = 64;

/// Walks the leaves the ray meets on `walk = [from, to]` of its clipped range `[t0, t1]`; cells are
/// sampled over their whole segment within `[t0, t1]`, so a walk resumed part way (the hybrid
/// mode) samples exactly what a full walk would. `best` is a hit found before (by a packet
/// walk), which a cell of this walk replaces only where it comes first by the rule.
pub(crate) fn trace_range<T: KdLayout>(
    tree: &T,
    q: Query,
    ray: &GridRay,
    [from, to]: [f32; 2],
    [t0, t1]: [f32; 2],
    mut best: Option<Ranked>,
    scratch: &mut Scratch,
) -> Option<Ranked> {
    // Zero components are never divided by; their planes are handled apart.
    let inv = Vec3::select(ray.dir.cmpeq(Vec3::ZERO), Vec3::ZERO, ray.dir.recip());
    let mut stack = [(0u32, 0f32, 0f32); STACK];
    let mut sp = 0;
    let (mut index, mut t_min, mut t_max) = (0usize, from, to);
    loop {
        crate::count!(scratch.counters.nodes += 1);
        // Only the part of the range that passes the node's cells' box matters.
        let [lo, hi] = tree.node_bounds(index);
        (t_min, t_max) = clip_range(ray, inv, lo, hi, t_min, t_max);
        if t_min <= t_max {
            let node = tree.node(index);
            if !node.is_leaf() {
                // Follow the ray through the split: the near side (by the direction's sign) for
                // `t` up to the plane, the far side after it, pushed on the stack.
                let axis = node.axis();
                let plane = tree.plane(index, node);
                let (o, d) = (ray.origin[axis], ray.dir[axis]);
                let neg = d.is_sign_negative();
                let (below, above) = tree.children(index, node);
                let (near, far) = if neg { (above, below) } else { (below, above) };
                let t_split = if d == 0.0 {
                    if o == plane {
                        // Lying in the plane: the cells on both sides touch the ray, so both
                        // are walked over the whole range.
                        stack[sp] = (far as u32, t_min, t_max);
                        sp += 1;
                        index = near;
                        continue;
                    }
                    // Never crosses: stay on the origin's side.
                    if (o < plane) != neg {
                        f32::INFINITY
                    } else {
                        f32::NEG_INFINITY
                    }
                } else {
                    (plane - o) * inv[axis]
                };
                let go_near = t_min <= t_split;
                let go_far = t_split <= t_max;
                match (go_near, go_far) {
                    (true, true) => {
                        stack[sp] = (far as u32, t_split.max(t_min), t_max);
                        sp += 1;
                        index = near;
                        t_max = t_split.min(t_max);
                        continue;
                    }
                    (true, false) => {
                        index = near;
                        t_max = t_split.min(t_max);
                        continue;
                    }
                    (false, true) => {
                        index = far;
                        t_min = t_split.max(t_min);
                        continue;
                    }
                    (false, false) => {}
                }
            } else {
                // A leaf: its cells in order of entry distance; the first hit is the answer.
                let run = tree.leaf_run(index, node);
                if !run.is_empty()
                    && let Some(hit) = first_hit_in_run(q, ray, run, [t0, t1], best, scratch)
                {
                    best = Some(hit);
                }
            }
        }
        // The next stacked far child that could hold a cell before the best hit.
        let limit = best.map_or(f32::INFINITY, |b| b.enter);
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let (i, a, b) = stack[sp];
            if a <= limit {
                (index, t_min, t_max) = (i as usize, a, b.min(limit));
                break;
            }
        }
    }
}
