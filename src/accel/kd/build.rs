//! Building the tree: recursive median splits on cell boundaries, axes in turn.

use glam::{UVec3, Vec3};

use super::{KdNode, KdTree};
use crate::accel::{EMPTY_BOX, cells_box};
use crate::cells::CellGrid;
use crate::error::{Error, Result};

/// Deepest node the builder makes. The implicit layout needs `2^(depth+1)` slots, so this caps
/// the array at 32 Mi nodes (128 MiB); a leaf at this depth may hold more than `leaf_cells`.
pub const MAX_DEPTH: u32 = 24;

impl KdTree {
    pub fn build(cells: &CellGrid, leaf_cells: u32) -> Result<KdTree> {
        if leaf_cells == 0 {
            return Err(Error::Usage("--leaf-cells must be at least 1".into()));
        }
        if cells.len() as u64 + 1 >= KdNode::MAX_PAYLOAD as u64 / 2 {
            return Err(Error::Limit(format!(
                "{} cells are more than the tree can index",
                cells.len()
            )));
        }
        // The array is sized first, so that it never grows by doubling on the way.
        let (slots, leaf_len) = Self::size(cells, leaf_cells);
        let mut b = Builder::new(cells, leaf_cells, true);
        b.nodes = vec![KdNode::EMPTY; slots];
        b.bounds = vec![EMPTY_BOX; slots];
        b.leaves = Vec::with_capacity(leaf_len);
        b.leaves.push(0);
        let mut items: Vec<u32> = (0..cells.len() as u32).collect();
        b.node(0, 0, &mut items, UVec3::ZERO, cells.cells_per_axis);
        Ok(KdTree {
            nodes: b.nodes,
            bounds: b.bounds,
            leaves: b.leaves,
            leaf_cells,
            depth: b.depth,
            reachable: b.reachable,
        })
    }

    /// The array slots and leaf-run entries the tree over `cells` takes, found by running the
    /// build without storing anything: the implicit layout's size depends on how deep the
    /// splits go, which only the splits tell.
    pub fn size(cells: &CellGrid, leaf_cells: u32) -> (usize, usize) {
        let mut b = Builder::new(cells, leaf_cells.max(1), false);
        let mut items: Vec<u32> = (0..cells.len() as u32).collect();
        b.node(0, 0, &mut items, UVec3::ZERO, cells.cells_per_axis);
        (b.slots, b.leaf_len)
    }

    /// The most bytes its build holds at once: the arrays at their sizes, and the list of
    /// cells it partitions.
    pub fn peak_bytes(cells: &CellGrid, leaf_cells: u32) -> u64 {
        let (slots, leaf_len) = Self::size(cells, leaf_cells);
        (slots * (4 + 24) + (leaf_len + cells.len()) * 4) as u64
    }
}

struct Builder<'a> {
    cells: &'a CellGrid,
    leaf_cells: u32,
    /// Whether nodes are written, or only the sizes counted.
    store: bool,
    nodes: Vec<KdNode>,
    bounds: Vec<[Vec3; 2]>,
    leaves: Vec<u32>,
    depth: u32,
    reachable: u32,
    /// Slots the layout needs (one past the last node's index), and leaf-run entries.
    slots: usize,
    leaf_len: usize,
}

impl<'a> Builder<'a> {
    fn new(cells: &'a CellGrid, leaf_cells: u32, store: bool) -> Self {
        Builder {
            cells,
            leaf_cells,
            store,
            nodes: vec![],
            bounds: vec![],
            leaves: vec![],
            depth: 0,
            reachable: 0,
            slots: 1,
            leaf_len: 1,
        }
    }
}

impl Builder<'_> {
    /// Builds node `index` over `items`, whose cells lie in the cell region `[lo, hi)`.
    fn node(&mut self, index: usize, depth: u32, items: &mut [u32], lo: UVec3, hi: UVec3) {
        self.slots = self.slots.max(index + 1);
        if self.store {
            self.bounds[index] = cells_box(self.cells, items.iter().copied());
        }
        self.depth = self.depth.max(depth);
        self.reachable += 1;
        if items.len() <= self.leaf_cells as usize || depth == MAX_DEPTH {
            if !items.is_empty() {
                self.leaf_len += 1 + items.len();
                if self.store {
                    let offset = self.leaves.len() as u32;
                    self.leaves.push(items.len() as u32);
                    self.leaves.extend_from_slice(items);
                    self.nodes[index] = KdNode::leaf(offset);
                }
            }
            return;
        }
        let axis = (depth % 3) as usize;
        let coord = |c: u32| self.cells.coord[c as usize][axis];
        items.sort_unstable_by_key(|&c| (coord(c), c));
        // The cell boundary that puts the count on each side closest to half.
        let half = items.len() / 2;
        let m = coord(items[half]);
        let k_at = items.partition_point(|&c| coord(c) < m);
        let k_after = items.partition_point(|&c| coord(c) <= m);
        let (plane, k) = if half - k_at <= k_after - half {
            (m, k_at)
        } else {
            (m + 1, k_after)
        };
        let split = (plane * self.cells.grid.cell).min(self.cells.grid.dims[axis] - 1);
        if self.store {
            self.nodes[index] = KdNode::inner(axis, split);
        }
        let (below, above) = items.split_at_mut(k);
        let mut hi_below = hi;
        hi_below[axis] = plane;
        let mut lo_above = lo;
        lo_above[axis] = plane;
        let child = KdNode::below(index);
        self.node(child, depth + 1, below, lo, hi_below);
        self.node(child + 1, depth + 1, above, lo_above, hi);
    }
}
