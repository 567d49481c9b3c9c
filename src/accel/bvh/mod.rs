//! The bounding volume hierarchy over stored cells, built by binned SAH as a triangle ray
//! tracer builds its BVH (Embree's `BVHBuilderBinnedSAH`): each node splits its cells in two
//! by the centroid plane that the surface area heuristic prices lowest, and a node becomes a
//! leaf of at most `leaf_cells` cells where SAH says a split does not pay (`build.rs`).
//!
//! Layout: nodes are one tagged `u32` each ([`BvhNode`]) in one flat array in depth-first
//! order, the two children of a node side by side; per node its box (`bounds`: `lo`, `hi` in
//! grid coordinates, exactly the box of the cells below it) in a parallel array. A walk tests
//! both children's boxes at their parent (one 48-byte read, as Embree's two-wide node holds
//! them), goes to the one the ray enters first and stacks the other with its entry `t`
//! (`single.rs`, `packet.rs`).
//!
//! Invariants (checked by [`Bvh::validate`]): every node is reached once from the root, its
//! children after it; every stored cell is in exactly one leaf; no leaf holds more than
//! `leaf_cells` cells; every node's box is exactly the box of its cells; the depth is at most
//! [`build::MAX_DEPTH`], which bounds the walks' stacks.
//!
//! Unlike a kd-tree's regions, sibling boxes may overlap (cells are disjoint, but the box of a
//! subtree is not its cells), so the walks do not stop at the first leaf with a hit: they go
//! on to every stacked node that the ray enters no later than the hit cell's entry (the rule
//! of `accel::leaf`).

pub mod build;
mod packet;
mod single;
mod validate;

use glam::Vec3;

use super::leaf::counted_run;
use super::{Accel, AccelInfo, Query, Scratch, Shape};
use crate::cells::CellGrid;
use crate::ray::{GridRay, Hit, PacketHits, RayPacket};

pub const INFO: AccelInfo = AccelInfo {
    name: "bvh",
    about: "bounding volume hierarchy: binned SAH over cell centroids, one-u32 nodes, sibling boxes side by side",
    leaves: true,
    build: |cells, opts| Ok(Box::new(Bvh::build(cells, opts.leaf_cells)?)),
    peak_bytes: |cells, _| Bvh::peak_bytes(cells),
};

/// A node: one `u32`.
///
/// | bits | inner node (tag 0)                          | leaf (tag 1)                         |
/// |------|---------------------------------------------|--------------------------------------|
/// | 0    | 0                                           | 1                                    |
/// | 1–31 | index of the first child (the second: +1)   | offset of the leaf's run in `leaves` |
#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(transparent)]
pub struct BvhNode(u32);

const _: () = assert!(std::mem::size_of::<BvhNode>() == 4);

impl BvhNode {
    const LEAF_TAG: u32 = 1;
    /// Largest payload: child indices and leaf offsets stay below this.
    pub const MAX_PAYLOAD: u32 = (1 << 31) - 1;

    #[inline]
    pub const fn inner(first_child: u32) -> BvhNode {
        assert!(first_child <= Self::MAX_PAYLOAD);
        BvhNode(first_child << 1)
    }

    #[inline]
    pub const fn leaf(offset: u32) -> BvhNode {
        assert!(offset <= Self::MAX_PAYLOAD);
        BvhNode((offset << 1) | Self::LEAF_TAG)
    }

    #[inline]
    pub fn is_leaf(self) -> bool {
        self.0 & Self::LEAF_TAG != 0
    }

    /// The first child of an inner node; the second is the next node.
    #[inline]
    pub fn first_child(self) -> usize {
        debug_assert!(!self.is_leaf());
        (self.0 >> 1) as usize
    }

    /// The offset of a leaf's run.
    #[inline]
    pub fn leaf_offset(self) -> usize {
        debug_assert!(self.is_leaf());
        (self.0 >> 1) as usize
    }
}

impl std::fmt::Debug for BvhNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_leaf() {
            write!(f, "Leaf(@{})", self.leaf_offset())
        } else {
            write!(f, "Inner({})", self.first_child())
        }
    }
}

#[derive(Debug)]
pub struct Bvh {
    /// The root first, then depth first, children side by side.
    pub nodes: Vec<BvhNode>,
    /// Per node, the box of its cells in grid coordinates (`lo`, `hi`; the root of no cells has
    /// [`EMPTY_BOX`](crate::accel::EMPTY_BOX)).
    pub bounds: Vec<[Vec3; 2]>,
    /// Leaf runs: a count, then that many cell indices.
    pub leaves: Vec<u32>,
    pub leaf_cells: u32,
    /// Deepest node (the root is depth 0).
    pub depth: u32,
}

impl Bvh {
    /// The cell indices of a leaf.
    #[inline]
    pub fn leaf_run(&self, node: BvhNode) -> &[u32] {
        counted_run(&self.leaves, node.leaf_offset())
    }
}

impl Accel for Bvh {
    fn info(&self) -> &'static AccelInfo {
        &INFO
    }

    fn bounds(&self) -> [Vec3; 2] {
        self.bounds[0]
    }

    fn memory_bytes(&self) -> usize {
        (self.nodes.len() + self.leaves.len()) * 4 + self.bounds.len() * 24
    }

    fn shape(&self) -> Shape {
        Shape {
            nodes: self.nodes.len() as u64,
            depth: self.depth,
            leaf_cells: self.leaf_cells,
        }
    }

    fn describe(&self) -> String {
        let leaves = self.nodes.iter().filter(|n| n.is_leaf()).count();
        let cells = self.leaves.len() - leaves;
        format!(
            "{} nodes, {leaves} leaves ({:.2} cells each on average, at most {}), depth {}",
            self.nodes.len(),
            cells as f64 / leaves.max(1) as f64,
            self.leaf_cells,
            self.depth
        )
    }

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        Bvh::validate(self, cells)
    }

    fn trace(&self, q: Query, ray: &GridRay, t0: f32, t1: f32, s: &mut Scratch) -> Option<Hit> {
        crate::count!(s.counters.rays += 1);
        single::trace(self, q, ray, t0, t1, s).map(|r| r.hit)
    }

    fn trace_packet(&self, q: Query, p: &RayPacket, single_at: u32, s: &mut Scratch) -> PacketHits {
        packet::trace_packet(self, q, p, single_at, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodes_round_trip() {
        for i in [1, 2, 77, BvhNode::MAX_PAYLOAD] {
            let n = BvhNode::inner(i);
            assert!(!n.is_leaf());
            assert_eq!(n.first_child(), i as usize);
            let n = BvhNode::leaf(i);
            assert!(n.is_leaf());
            assert_eq!(n.leaf_offset(), i as usize);
        }
    }
}
