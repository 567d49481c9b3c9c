//! The kd-tree over stored cells (thesis 2.2): split planes on cell boundaries, axes x, y, z
//! in turn, median splits, at most `leaf_cells` cells per leaf; nodes are single `u32`s in
//! one flat array (see [`node`] for the bit table and the implicit child layout).
//!
//! Invariants (checked by [`KdTree::validate`]): every reachable inner node's plane lies in
//! its region and on a cell boundary; every stored cell is in exactly one leaf, inside that
//! leaf's region; no leaf holds more than `leaf_cells` cells; every node's box (`bounds`) is
//! exactly the box of the cells below it.
//!
//! Walks: `single.rs` for one ray, `packet.rs` for eight with one shared stack, both generic
//! over [`KdLayout`] (`layout.rs`), so that a tree of another layout (`kdsah`) shares them;
//! [`KdAccel`] makes a tree of any layout an [`Accel`] over those walks.

pub mod build;
pub mod layout;
pub mod node;
pub(crate) mod packet;
pub(crate) mod single;
pub(crate) mod validate;

pub use layout::{KdLayout, TaggedNode};
pub use node::KdNode;

use glam::Vec3;

use super::leaf::counted_run;
use super::{Accel, AccelInfo, Query, Scratch, Shape};
use crate::cells::CellGrid;
use crate::ray::{Frustum, GridRay, Hit, PacketHits, RayPacket};

pub const INFO: AccelInfo = AccelInfo {
    name: "kd",
    about: "the thesis's kd-tree: median splits on cell boundaries, axes in turn, one-u32 nodes, implicit layout",
    leaves: true,
    build: |cells, opts| Ok(Box::new(KdTree::build(cells, opts.leaf_cells)?)),
    peak_bytes: |cells, opts| KdTree::peak_bytes(cells, opts.leaf_cells),
};

#[derive(Debug)]
pub struct KdTree {
    pub nodes: Vec<KdNode>,
    /// Leaf runs: a count, then that many cell indices.
    pub leaves: Vec<u32>,
    pub leaf_cells: u32,
    /// Per node, the box of the cells below it in grid coordinates (`lo`, `hi`; a node without
    /// cells has [`EMPTY_BOX`](crate::accel::EMPTY_BOX)). A ray's range in a node is clipped to it, so a walk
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
        counted_run(&self.leaves, node.leaf_offset() as usize)
    }
}

/// A kd-tree of any layout as the registry sees it: the [`Accel`] methods each layout answers
/// in its own way. Every one is an [`Accel`] through the one impl below, which adds its entry,
/// its root's box and the shared walks.
pub trait KdAccel: KdLayout + Send + Sync {
    const INFO: &'static AccelInfo;

    fn memory_bytes(&self) -> usize;

    fn shape(&self) -> Shape;

    fn describe(&self) -> String;

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String>;
}

impl KdAccel for KdTree {
    const INFO: &'static AccelInfo = &INFO;

    fn memory_bytes(&self) -> usize {
        (self.nodes.len() + self.leaves.len()) * 4 + self.bounds.len() * 24
    }

    fn shape(&self) -> Shape {
        Shape {
            nodes: self.reachable as u64,
            depth: self.depth,
            leaf_cells: self.leaf_cells,
        }
    }

    fn describe(&self) -> String {
        format!(
            "{} nodes in the array, {} reachable, depth {}, at most {} cells per leaf",
            self.nodes.len(),
            self.reachable,
            self.depth,
            self.leaf_cells
        )
    }

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        KdTree::validate(self, cells)
    }
}

impl<T: KdAccel> Accel for T {
    fn info(&self) -> &'static AccelInfo {
        T::INFO
    }

    fn bounds(&self) -> [Vec3; 2] {
        self.node_bounds(0)
    }

    fn memory_bytes(&self) -> usize {
        KdAccel::memory_bytes(self)
    }

    fn shape(&self) -> Shape {
        KdAccel::shape(self)
    }

    fn describe(&self) -> String {
        KdAccel::describe(self)
    }

    fn validate(&self, cells: &CellGrid) -> std::result::Result<(), String> {
        KdAccel::validate(self, cells)
    }

    fn trace(&self, q: Query, ray: &GridRay, t0: f32, t1: f32, s: &mut Scratch) -> Option<Hit> {
        crate::count!(s.counters.rays += 1);
        single::trace_range(self, q, ray, [t0, t1], [t0, t1], None, s).map(|r| r.hit)
    }

    fn entry(&self, frustum: &Frustum) -> u32 {
        packet::entry(self, frustum)
    }

    fn trace_packet(&self, q: Query, p: &RayPacket, single_at: u32, s: &mut Scratch) -> PacketHits {
        packet::trace_packet(self, q, p, single_at, s)
    }
}
