//! What the kd walks read of a tree, whatever its layout: the node at an index, its split
//! plane, its two children's indices, the box of its cells and a leaf's run. The walks of
//! `single.rs` and `packet.rs` are generic over [`KdLayout`] and monomorphised per tree, so
//! each layout compiles to a walk of its own with every accessor inlined.
//!
//! A layout keeps the invariants the walks rely on (module doc of [`kd`](super)): each stored
//! cell in exactly one leaf, inside that leaf's region; planes on cell boundaries inside their
//! node's region; each node's box exactly the box of the cells below it. The root is index 0.

use glam::Vec3;

use super::{KdNode, KdTree};

/// A node's tag, the only part of a node the walks decode themselves.
pub trait TaggedNode: Copy {
    fn is_leaf(self) -> bool;
    /// The split axis of an inner node.
    fn axis(self) -> usize;
}

/// A kd-tree as the walks see it. Indices are `usize` (stacked as `u32`); `node` is the node
/// at `index`, read once per visit and handed back to the other accessors.
pub trait KdLayout {
    type Node: TaggedNode;

    fn node(&self, index: usize) -> Self::Node;

    /// The box of the cells below node `index` ([`EMPTY_BOX`](crate::accel::EMPTY_BOX) for
    /// none).
    fn node_bounds(&self, index: usize) -> [Vec3; 2];

    /// The split plane of an inner node, in grid coordinates along its axis.
    fn plane(&self, index: usize, node: Self::Node) -> f32;

    /// The children of an inner node: below the plane, then above.
    fn children(&self, index: usize, node: Self::Node) -> (usize, usize);

    /// The cell indices of a leaf.
    fn leaf_run(&self, index: usize, node: Self::Node) -> &[u32];
}

impl TaggedNode for KdNode {
    #[inline(always)]
    fn is_leaf(self) -> bool {
        KdNode::is_leaf(self)
    }

    #[inline(always)]
    fn axis(self) -> usize {
        KdNode::axis(self)
    }
}

/// The thesis's implicit layout: node `i`'s children at `2i + 1` and `2i + 2`.
impl KdLayout for KdTree {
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
    fn plane(&self, _index: usize, node: KdNode) -> f32 {
        node.split() as f32
    }

    #[inline(always)]
    fn children(&self, index: usize, _node: KdNode) -> (usize, usize) {
        let below = KdNode::below(index);
        (below, below + 1)
    }

    #[inline(always)]
    fn leaf_run(&self, _index: usize, node: KdNode) -> &[u32] {
        KdTree::leaf_run(self, node)
    }
}
