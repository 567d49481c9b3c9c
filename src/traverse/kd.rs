//! `kd`: one ray through the kd-tree, front to back with an explicit stack of far children
//! (thesis 3.1.4; Havran's classification of the nine entry/exit cases reduces to three
//! outcomes: near side only, far side only, or near then far).
//!
//! A direction component of exactly zero never crosses its planes: the ray stays on the side
//! of its origin and nothing is divided by it. An origin exactly on a plane goes to the side
//! the ray moves into.

use super::{Isosurface, Scratch, Traversal, consider, first_hit_in};
use crate::kdtree::KdNode;
use crate::sample::{CellHit, GridRay, SampleSettings};

pub struct Kd;

/// Stack depth: more than the deepest tree the builder makes.
const STACK: usize = 64;

impl Traversal for Kd {
    fn trace(
        &self,
        iso: &Isosurface,
        ray: &GridRay,
        t0: f32,
        t1: f32,
        settings: &SampleSettings,
        scratch: &mut Scratch,
    ) -> Option<CellHit> {
        crate::count!(scratch.counters.rays += 1);
        trace_range(iso, ray, t0, t1, t0, t1, settings, scratch)
    }
}

/// Walks the leaves the ray meets on `[from, to]` of its clipped range `[t0, t1]`; cells are
/// sampled over their whole segment within `[t0, t1]`, so a walk resumed part way (the hybrid
/// variant) samples exactly what a full walk would.
#[allow(clippy::too_many_arguments)]
pub(super) fn trace_range(
    iso: &Isosurface,
    ray: &GridRay,
    from: f32,
    to: f32,
    t0: f32,
    t1: f32,
    settings: &SampleSettings,
    scratch: &mut Scratch,
) -> Option<CellHit> {
    let tree = &iso.tree;
    let inv = ray.dir.recip();
    let mut stack = [(0u32, 0f32, 0f32); STACK];
    let mut sp = 0;
    let (mut index, mut t_min, mut t_max) = (0usize, from, to);
    loop {
        crate::count!(scratch.counters.nodes += 1);
        let node = tree.nodes[index];
        if !node.is_leaf() {
            // Follow the ray through the split: near side first, far side on the stack.
            let axis = node.axis();
            let plane = node.split() as f32;
            let (o, d) = (ray.origin[axis], ray.dir[axis]);
            let below_first = o < plane || (o == plane && d <= 0.0);
            let below = KdNode::below(index);
            let (near, far) = if below_first {
                (below, below + 1)
            } else {
                (below + 1, below)
            };
            if d == 0.0 {
                index = near;
                continue;
            }
            let t_split = (plane - o) * inv[axis];
            if t_split > t_max || t_split <= 0.0 {
                index = near;
            } else if t_split < t_min {
                index = far;
            } else {
                stack[sp] = (far as u32, t_split, t_max);
                sp += 1;
                index = near;
                t_max = t_split;
            }
            continue;
        }
        // A leaf: its cells in order of entry distance; the first hit is the answer.
        let run = tree.leaf_run(node);
        if !run.is_empty() {
            let cand = &mut scratch.candidates;
            cand.clear();
            for &cell in run {
                consider(&iso.cells, ray, cell, t0, t1, cand);
            }
            if let Some(hit) = first_hit_in(&iso.cells, ray, cand, settings, &mut scratch.counters)
            {
                return Some(hit);
            }
        }
        if sp == 0 {
            return None;
        }
        sp -= 1;
        let (i, a, b) = stack[sp];
        (index, t_min, t_max) = (i as usize, a, b);
    }
}
