//! `kd-sah`: a kd-tree over the stored cells whose planes are chosen by the surface area
//! heuristic, in a compact depth-first layout, walked by the kd-tree's own walks
//! ([`KdLayout`]).
//!
//! Build (`build.rs`): at each node, every cell boundary between the node's cells on each of
//! the three axes is a candidate; the cost of splitting there is
//! `C_step + C_cell · (A_below · N_below + A_above · N_above) / A`, with `A` the surface area of
//! the box of the node's cells and `A_below`, `A_above` those of the boxes of the cells on each
//! side (the boxes the walks clip to), and the axis with the cheapest candidate wins. A
//! candidate that leaves a slab of the node's box empty between the two sides (the cells below
//! end before the cells above begin) has its cell term scaled by `1 - EMPTY_BONUS`, pbrt's
//! empty bonus: in this tree the slab becomes no node at all, since both children's boxes leave
//! it out and the walks skip it at the box clip. A node becomes a leaf when no candidate is
//! cheaper than `C_cell · N`, unless it holds more than `leaf_cells` cells (a hard maximum,
//! waived only at depth [`build::MAX_DEPTH`]). Each cell goes to one side by its coordinate, as
//! in `kd`: cells are disjoint grid-aligned boxes, so a plane on a cell boundary never cuts
//! one, and every cell is in exactly one leaf.
//!
//! The two costs: see [`build::COST_STEP`] and [`build::COST_CELL`] for the ratio and how it was
//! measured.
//!
//! Layout: nodes depth first, the child below a plane right after its parent and
//! the one above named in the parent's payload; per node one tagged `u32`, one `u32` of `aux`
//! (an inner node's plane in grid coordinates, a leaf's cell count) and its box in `bounds`.
//! Every slot is a reachable node, so memory follows the nodes the tree has.
//!
//! Invariants (checked by [`KdSahTree::validate`]): every node is reached from the root exactly
//! once, the child above after the child below's subtree; every plane lies on a cell boundary
//! inside its node's region; every stored cell is in exactly one leaf, inside that leaf's
//! region, and the runs hold nothing else; no leaf holds more than `leaf_cells` cells above
//! depth [`build::MAX_DEPTH`]; every node's box is exactly the box of the cells below it.

pub mod build;
#[cfg(test)]
mod tests;
mod validate;

use glam::Vec3;

use super::kd::{KdAccel, KdLayout, KdNode};
use super::{AccelInfo, Shape};
use crate::cells::CellGrid;

pub const INFO: AccelInfo = AccelInfo {
    name: "kd-sah",
    about: "kd-tree with surface-area-heuristic planes on cell boundaries (any axis, empty space cut off), compact depth-first layout",
    leaves: true,
    build: |cells, opts| Ok(Box::new(KdSahTree::build(cells, opts.leaf_cells)?)),
    peak_bytes: |cells, _| KdSahTree::peak_bytes(cells),
};

#[derive(Debug)]
pub struct KdSahTree {
    /// Depth first from the root at 0: the thesis tree's [`KdNode`], whose inner payload is
    /// here the index of the child above.
    pub nodes: Vec<KdNode>,
    /// Per node: an inner node's split plane (a grid node coordinate along its axis), a
    /// leaf's cell count.
    pub aux: Vec<u32>,
    /// Per node, the box of the cells below it in grid coordinates (`lo`, `hi`; the root of no
    /// cells has [`EMPTY_BOX`](crate::accel::EMPTY_BOX)).
    pub bounds: Vec<[Vec3; 2]>,
    /// The leaves' cell indices, run after run, each cell once.
    pub runs: Vec<u32>,
    pub leaf_cells: u32,
    /// Deepest node (the root is depth 0).
    pub depth: u32,
}

impl KdSahTree {
    /// Leaves, and how many of them hold more than `leaf_cells` cells (at the depth limit).
    pub fn leaves(&self) -> (usize, usize) {
        let leaves = self
            .nodes
            .iter()
            .zip(&self.aux)
            .filter(|(n, _)| n.is_leaf());
        let (mut all, mut over) = (0, 0);
        for (_, &count) in leaves {
            all += 1;
            over += (count > self.leaf_cells) as usize;
        }
        (all, over)
    }
}

impl KdLayout for KdSahTree {
    type Node = KdNode;

    #[inline(always)]
    fn node(&self, index: usize) -> KdNode {
        self.nodes[index]
    }

    #[inline(always)]
    fn node_bounds(&self, index: usize) -> [Vec3; 2] {
        self.bounds[index]
    }

    #[inline(always)]
    fn plane(&self, index: usize, _node: KdNode) -> f32 {
        self.aux[index] as f32
    }

    #[inline(always)]
    fn children(&self, index: usize, node: KdNode) -> (usize, usize) {
        (index + 1, node.payload() as usize)
    }

    #[inline(always)]
    fn leaf_run(&self, index: usize, node: KdNode) -> &[u32] {
        let o = node.leaf_offset() as usize;
        &self.runs[o..o + self.aux[index] as usize]
    }
}

impl KdAccel for KdSahTree {
    const INFO: &'static AccelInfo = &INFO;

    fn memory_bytes(&self) -> usize {
        (self.nodes.len() + self.aux.len() + self.runs.len()) * 4 + self.bounds.len() * 24
    }

    fn shape(&self) -> Shape {
        Shape {
            nodes: self.nodes.len() as u64,
            depth: self.depth,
            leaf_cells: self.leaf_cells,
        }
    }

    fn describe(&self) -> String {
        let (leaves, over) = self.leaves();
        format!(
            "{} nodes ({} leaves, {} over the limit at depth {}), depth {}, at most {} cells per leaf",
            self.nodes.len(),
            leaves,
            over,
            build::MAX_DEPTH,
            self.depth,
            self.leaf_cells
        )
    }

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        KdSahTree::validate(self, cells)
    }
}
