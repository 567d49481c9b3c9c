//! The kd-tree over stored cells (thesis 2.2): split planes on cell boundaries, axes x, y, z
//! in turn, median splits, at most `leaf_cells` cells per leaf; nodes are single `u32`s in
//! one flat array (see [`node`] for the bit table and the implicit child layout).
//!
//! Invariants (checked by [`KdTree::validate`]): every reachable inner node's plane lies in
//! its region and on a cell boundary; every stored cell is in exactly one leaf, inside that
//! leaf's region; no leaf holds more than `leaf_cells` cells; every node's box (`bounds`) is
//! exactly the box of the cells below it.

pub mod build;
pub mod node;
mod validate;

pub use node::KdNode;

/// Default maximum cells per leaf.
pub const DEFAULT_LEAF_CELLS: u32 = 4;

#[derive(Debug)]
pub struct KdTree {
    pub nodes: Vec<KdNode>,
    /// Leaf runs: a count, then that many cell indices.
    pub leaves: Vec<u32>,
    pub leaf_cells: u32,
    /// Per node, the box of the cells below it in grid coordinates (`lo`, `hi`; a node without
    /// cells has [`build::EMPTY_BOX`]). A ray's range in a node is clipped to it, so a walk
    /// skips the empty space a node's region holds around its cells.
    pub bounds: Vec<[glam::Vec3; 2]>,
    /// Deepest reachable node (the root is depth 0).
    pub depth: u32,
    /// Reachable nodes (inner and leaves).
    pub reachable: u32,
}

impl KdTree {
    /// The cell indices of a leaf.
    #[inline]
    pub fn leaf_run(&self, node: KdNode) -> &[u32] {
        let o = node.leaf_offset() as usize;
        let n = self.leaves[o] as usize;
        &self.leaves[o + 1..o + 1 + n]
    }

    pub fn memory_bytes(&self) -> usize {
        (self.nodes.len() + self.leaves.len()) * 4 + self.bounds.len() * 24
    }
}
