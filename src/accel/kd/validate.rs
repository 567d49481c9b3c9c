//! The tree's invariants, checked from the root down.

use glam::Vec3;

use super::build::MAX_DEPTH;
use super::{KdNode, KdTree};
use crate::accel::{EMPTY_BOX, check_leaf_run};
use crate::cells::CellGrid;

impl KdTree {
    /// Checks every invariant of the module doc against `cells`; says which one fails.
    pub fn validate(&self, cells: &CellGrid) -> Result<(), String> {
        let mut seen = vec![false; cells.len()];
        let mut reachable = 0u32;
        let mut depth = 0u32;
        let lo = Vec3::ZERO;
        let hi = cells.grid.grid_max().as_vec3();
        let mut stack = vec![(0usize, 0u32, lo, hi)];
        while let Some((index, d, lo, hi)) = stack.pop() {
            let node = *self
                .nodes
                .get(index)
                .ok_or(format!("node {index} is past the array"))?;
            reachable += 1;
            depth = depth.max(d);
            if node.is_leaf() {
                let run = self.leaf_run(node);
                if run.len() > self.leaf_cells as usize && d < MAX_DEPTH {
                    return Err(format!(
                        "leaf {index} holds {} cells, more than {}",
                        run.len(),
                        self.leaf_cells
                    ));
                }
                check_leaf_run(cells, index, run, &mut seen, Some([lo, hi]))?;
                continue;
            }
            let axis = node.axis();
            if axis != (d % 3) as usize {
                return Err(format!(
                    "node {index} at depth {d} splits axis {axis}, not {}",
                    d % 3
                ));
            }
            let split = node.split();
            let on_boundary = split % cells.grid.cell == 0 || split == cells.grid.dims[axis] - 1;
            let [below, above] = split_region(index, axis, split, on_boundary, [lo, hi])?;
            let child = KdNode::below(index);
            stack.push((child, d + 1, below[0], below[1]));
            stack.push((child + 1, d + 1, above[0], above[1]));
        }
        if let Some(c) = seen.iter().position(|s| !s) {
            return Err(format!("cell {c} is in no leaf"));
        }
        self.check_bounds(cells, 0)?;
        if reachable != self.reachable || depth != self.depth {
            return Err(format!(
                "counted {reachable} nodes to depth {depth}, the tree says {} to {}",
                self.reachable, self.depth
            ));
        }
        Ok(())
    }

    /// Node `index`'s box is exactly the box of the cells below it; returns that box.
    fn check_bounds(&self, cells: &CellGrid, index: usize) -> Result<[Vec3; 2], String> {
        let node = self.nodes[index];
        let mut b = [Vec3::INFINITY, Vec3::NEG_INFINITY];
        if node.is_leaf() {
            for &c in self.leaf_run(node) {
                b = [
                    b[0].min(cells.lo[c as usize]),
                    b[1].max(cells.hi[c as usize]),
                ];
            }
        } else {
            let child = KdNode::below(index);
            for k in [child, child + 1] {
                let [lo, hi] = self.check_bounds(cells, k)?;
                if lo != EMPTY_BOX[0] {
                    b = [b[0].min(lo), b[1].max(hi)];
                }
            }
        }
        if b[0].x > b[1].x {
            b = EMPTY_BOX;
        }
        let have = self.bounds.get(index).copied();
        if have != Some(b) {
            return Err(format!(
                "node {index}'s box is {have:?}, its cells' box is {b:?}"
            ));
        }
        Ok(b)
    }
}

/// Checks inner node `index`'s plane `split` on `axis` against the node's region `[lo, hi]`: it
/// lies in the region, and on a cell boundary where `on_boundary` (the trees differ in which
/// planes count as one). Returns the regions below and above the plane.
pub(crate) fn split_region(
    index: usize,
    axis: usize,
    split: u32,
    on_boundary: bool,
    [lo, hi]: [Vec3; 2],
) -> Result<[[Vec3; 2]; 2], String> {
    let plane = split as f32;
    if plane < lo[axis] || plane > hi[axis] {
        return Err(format!(
            "node {index}'s plane {split} is outside its region"
        ));
    }
    if !on_boundary {
        return Err(format!(
            "node {index}'s plane {split} is not on a cell boundary"
        ));
    }
    let (mut hi_below, mut lo_above) = (hi, lo);
    hi_below[axis] = plane;
    lo_above[axis] = plane;
    Ok([[lo, hi_below], [lo_above, hi]])
}
