//! The compact tree's node: one `u32`, tagged as [`KdNode`](crate::accel::kd::KdNode) is, with
//! the payload an index instead of a plane (pbrt's kd-tree layout).
//!
//! | bits  | inner node (tag 0, 1, 2)                       | leaf (tag 3)                        |
//! |-------|------------------------------------------------|-------------------------------------|
//! | 0–1   | split axis: 0 = x, 1 = y, 2 = z                | 3                                   |
//! | 2–31  | index of the child above the plane             | offset of the leaf's run in `runs`  |
//!
//! Nodes are stored depth first: an inner node's child below the plane is the next node, so
//! only the other child needs naming. What else a node has lives in the tree's parallel arrays
//! under the same index: `aux` (an inner node's plane, a leaf's cell count) and `bounds`.

use bytemuck::{Pod, Zeroable};

use crate::accel::kd::TaggedNode;

#[derive(Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
#[repr(transparent)]
pub struct SahNode(u32);

const _: () = assert!(std::mem::size_of::<SahNode>() == 4);

impl SahNode {
    const TAG_BITS: u32 = 2;
    const TAG_MASK: u32 = 0b11;
    const LEAF_TAG: u32 = 3;
    /// Largest payload: node indices and leaf offsets must stay below this.
    pub const MAX_PAYLOAD: u32 = (1 << 30) - 1;

    #[inline]
    pub const fn inner(axis: usize, above: u32) -> SahNode {
        assert!(axis < 3 && above <= Self::MAX_PAYLOAD);
        SahNode((above << Self::TAG_BITS) | axis as u32)
    }

    #[inline]
    pub const fn leaf(offset: u32) -> SahNode {
        assert!(offset <= Self::MAX_PAYLOAD);
        SahNode((offset << Self::TAG_BITS) | Self::LEAF_TAG)
    }

    #[inline]
    pub fn is_leaf(self) -> bool {
        self.0 & Self::TAG_MASK == Self::LEAF_TAG
    }

    /// The split axis of an inner node.
    #[inline]
    pub fn axis(self) -> usize {
        debug_assert!(!self.is_leaf());
        (self.0 & Self::TAG_MASK) as usize
    }

    /// The index of an inner node's child above the plane.
    #[inline]
    pub fn above(self) -> usize {
        debug_assert!(!self.is_leaf());
        (self.0 >> Self::TAG_BITS) as usize
    }

    /// The offset of a leaf's run.
    #[inline]
    pub fn leaf_offset(self) -> usize {
        debug_assert!(self.is_leaf());
        (self.0 >> Self::TAG_BITS) as usize
    }

    pub fn bits(self) -> u32 {
        self.0
    }
}

impl TaggedNode for SahNode {
    #[inline(always)]
    fn is_leaf(self) -> bool {
        SahNode::is_leaf(self)
    }

    #[inline(always)]
    fn axis(self) -> usize {
        SahNode::axis(self)
    }
}

impl std::fmt::Debug for SahNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_leaf() {
            write!(f, "Leaf(@{})", self.leaf_offset())
        } else {
            write!(
                f,
                "Split({}, above {})",
                ["x", "y", "z"][self.axis()],
                self.above()
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for axis in 0..3 {
            for above in [0, 1, 4, 1000, SahNode::MAX_PAYLOAD] {
                let n = SahNode::inner(axis, above);
                assert!(!n.is_leaf());
                assert_eq!((n.axis(), n.above()), (axis, above as usize));
                assert_eq!(bytemuck::cast::<SahNode, u32>(n), n.bits());
            }
        }
        for off in [0, 7, 123_456, SahNode::MAX_PAYLOAD] {
            let n = SahNode::leaf(off);
            assert!(n.is_leaf());
            assert_eq!(n.leaf_offset(), off as usize);
        }
    }

    #[test]
    #[should_panic]
    fn payload_overflow_is_refused() {
        let _ = SahNode::inner(0, SahNode::MAX_PAYLOAD + 1);
    }
}
