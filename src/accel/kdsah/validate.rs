//! The compact tree's invariants (module doc of [`kdsah`](super)), checked from the root down.

use glam::Vec3;

use super::KdSahTree;
use super::build::MAX_DEPTH;
use crate::accel::kd::validate::split_region;
use crate::accel::{EMPTY_BOX, check_leaf_run};
use crate::cells::CellGrid;

impl KdSahTree {
    /// Checks every invariant of the module doc against `cells`; says which one fails.
    pub fn validate(&self, cells: &CellGrid) -> Result<(), String> {
        let len = self.nodes.len();
        if len == 0 || self.aux.len() != len || self.bounds.len() != len {
            return Err(format!(
                "{len} nodes, {} aux words and {} boxes: not one of each per node, or none",
                self.aux.len(),
                self.bounds.len()
            ));
        }
        let mut reached = vec![false; len];
        let mut seen = vec![false; cells.len()];
        let mut depth = 0u32;
        let hi = cells.grid.grid_max().as_vec3();
        let mut stack = vec![(0usize, 0u32, Vec3::ZERO, hi)];
        while let Some((index, d, lo, hi)) = stack.pop() {
            if index >= len {
                return Err(format!("node {index} is past the array"));
            }
            if std::mem::replace(&mut reached[index], true) {
                return Err(format!("node {index} is reached twice"));
            }
            if d > MAX_DEPTH {
                return Err(format!("node {index} is at depth {d}, below {MAX_DEPTH}"));
            }
            depth = depth.max(d);
            let node = self.nodes[index];
            if node.is_leaf() {
                let (o, n) = (node.leaf_offset() as usize, self.aux[index] as usize);
                let run = self.runs.get(o..o + n).ok_or(format!(
                    "leaf {index}'s run {o}..{} is past the runs",
                    o + n
                ))?;
                if n > self.leaf_cells as usize && d < MAX_DEPTH {
                    return Err(format!(
                        "leaf {index} holds {n} cells, more than {}",
                        self.leaf_cells
                    ));
                }
                check_leaf_run(cells, index, run, &mut seen, Some([lo, hi]))?;
                continue;
            }
            let axis = node.axis();
            let split = self.aux[index];
            let on_boundary = split.is_multiple_of(cells.grid.cell);
            let [below, above_region] = split_region(index, axis, split, on_boundary, [lo, hi])?;
            let above = node.payload() as usize;
            if above <= index + 1 {
                return Err(format!(
                    "node {index}'s child above is {above}, not after the one below"
                ));
            }
            stack.push((above, d + 1, above_region[0], above_region[1]));
            stack.push((index + 1, d + 1, below[0], below[1]));
        }
        if let Some(i) = reached.iter().position(|r| !r) {
            return Err(format!("node {i} is not reached from the root"));
        }
        if let Some(c) = seen.iter().position(|s| !s) {
            return Err(format!("cell {c} is in no leaf"));
        }
        if self.runs.len() != cells.len() {
            return Err(format!(
                "the runs hold {} entries for {} cells",
                self.runs.len(),
                cells.len()
            ));
        }
        if depth != self.depth {
            return Err(format!(
                "counted depth {depth}, the tree says {}",
                self.depth
            ));
        }
        self.check_bounds(cells, 0)?;
        Ok(())
    }

    /// Node `index`'s box is exactly the box of the cells below it; returns that box. Called
    /// once the shape is known to be a tree no deeper than `MAX_DEPTH`.
    fn check_bounds(&self, cells: &CellGrid, index: usize) -> Result<[Vec3; 2], String> {
        let node = self.nodes[index];
        let mut b = [Vec3::INFINITY, Vec3::NEG_INFINITY];
        if node.is_leaf() {
            let o = node.leaf_offset() as usize;
            for &c in &self.runs[o..o + self.aux[index] as usize] {
                b = [
                    b[0].min(cells.lo[c as usize]),
                    b[1].max(cells.hi[c as usize]),
                ];
            }
        } else {
            for k in [index + 1, node.payload() as usize] {
                let [lo, hi] = self.check_bounds(cells, k)?;
                if lo != EMPTY_BOX[0] {
                    b = [b[0].min(lo), b[1].max(hi)];
                }
            }
        }
        if b[0].x > b[1].x {
            b = EMPTY_BOX;
        }
        if self.bounds[index] != b {
            return Err(format!(
                "node {index}'s box is {:?}, its cells' box is {b:?}",
                self.bounds[index]
            ));
        }
        Ok(b)
    }
}
