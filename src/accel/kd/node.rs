//! The kd-tree node: one `u32` (thesis 4.1.2, pbrt's 2-bit axis tag).
//!
//! | bits  | inner node (tag 0, 1, 2)                 | leaf (tag 3)                         |
//! |-------|------------------------------------------|--------------------------------------|
//! | 0–1   | split axis: 0 = x, 1 = y, 2 = z          | 3                                    |
//! | 2–31  | split plane, a grid node coordinate      | offset of the leaf's run in `leaves` |
//!
//! `kd-sah` uses the same node with another payload for inner nodes: the index of the child
//! above the plane (its child below being the next node), its plane kept beside it.
//!
//! Children are implicit, as in the thesis's array tree: node `i` has its children at
//! `2i + 1` (below the plane) and `2i + 2` (above). A leaf run is `leaves[offset]` = count,
//! followed by that many cell indices. Slots of the array under a leaf are unused and hold
//! the empty leaf (offset 0, whose run has count 0).

use bytemuck::{Pod, Zeroable};

#[derive(Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
#[repr(transparent)]
pub struct KdNode(u32);

const _: () = assert!(std::mem::size_of::<KdNode>() == 4);

impl KdNode {
    const TAG_BITS: u32 = 2;
    const TAG_MASK: u32 = 0b11;
    const LEAF_TAG: u32 = 3;
    /// Largest payload: split planes and leaf offsets must stay below this.
    pub const MAX_PAYLOAD: u32 = (1 << 30) - 1;
    /// The shared empty leaf; also fills unused slots.
    pub const EMPTY: KdNode = KdNode::leaf(0);

    #[inline]
    pub const fn inner(axis: usize, split: u32) -> KdNode {
        assert!(axis < 3 && split <= Self::MAX_PAYLOAD);
        KdNode((split << Self::TAG_BITS) | axis as u32)
    }

    #[inline]
    pub const fn leaf(offset: u32) -> KdNode {
        assert!(offset <= Self::MAX_PAYLOAD);
        KdNode((offset << Self::TAG_BITS) | Self::LEAF_TAG)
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

    /// The split plane of an inner node, in grid node coordinates along `axis()`.
    #[inline]
    pub fn split(self) -> u32 {
        debug_assert!(!self.is_leaf());
        self.0 >> Self::TAG_BITS
    }

    /// An inner node's payload, whatever its layout makes of it (the plane here, the child
    /// above in `kd-sah`).
    #[inline]
    pub fn payload(self) -> u32 {
        debug_assert!(!self.is_leaf());
        self.0 >> Self::TAG_BITS
    }

    /// The offset of a leaf's run.
    #[inline]
    pub fn leaf_offset(self) -> u32 {
        debug_assert!(self.is_leaf());
        self.0 >> Self::TAG_BITS
    }

    pub fn bits(self) -> u32 {
        self.0
    }

    /// Index of the child below the plane; the one above is the next.
    #[inline]
    pub fn below(index: usize) -> usize {
        2 * index + 1
    }
}

impl std::fmt::Debug for KdNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_leaf() {
            write!(f, "Leaf(@{})", self.leaf_offset())
        } else {
            write!(
                f,
                "Split({}={})",
                ["x", "y", "z"][self.axis()],
                self.split()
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
            for split in [0, 1, 4, 1000, KdNode::MAX_PAYLOAD] {
                let n = KdNode::inner(axis, split);
                assert!(!n.is_leaf());
                assert_eq!((n.axis(), n.split(), n.payload()), (axis, split, split));
                assert_eq!(bytemuck::cast::<KdNode, u32>(n), n.bits());
            }
        }
        for off in [0, 7, 123_456, KdNode::MAX_PAYLOAD] {
            let n = KdNode::leaf(off);
            assert!(n.is_leaf());
            assert_eq!(n.leaf_offset(), off);
        }
        assert!(KdNode::EMPTY.is_leaf());
    }

    #[test]
    #[should_panic]
    fn payload_overflow_is_refused() {
        let _ = KdNode::inner(0, KdNode::MAX_PAYLOAD + 1);
    }
}
