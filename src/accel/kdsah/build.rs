//! Building the tree: the surface area heuristic over cell boundaries on all three axes, swept
//! exactly (module doc of [`kdsah`](super) for the cost).
//!
//! The node's cells are kept in three orders, one sorted along each axis (by coordinate, then
//! index), all over the same range of the three lists; a split partitions each list stably, so
//! the children's ranges are sorted too and no node sorts again: `O(n)` per level after the
//! first sort. The sweep along an axis takes the box of every suffix from one backward pass and
//! that of every prefix on the way forward.

use glam::Vec3;

use super::KdSahTree;
use crate::accel::kd::KdNode;
use crate::accel::kd::single;
use crate::accel::{EMPTY_BOX, cells_box};
use crate::cells::CellGrid;
use crate::error::{Error, Result};

/// Deepest node the builder makes; a leaf at this depth may hold more than `leaf_cells`. Below
/// the walks' stack of 64 (a ray stacks at most one node per level).
pub const MAX_DEPTH: u32 = 48;

const _: () = assert!((MAX_DEPTH as usize) < single::STACK);

/// Cost of a node step in the cost model, against [`COST_CELL`]: 1 : 1. Measured on `kd`
/// trees of 1 to 32 cells per leaf over `bunny` and `dragon` (single rays, 512², one thread),
/// counting nodes visited and cells tested in leaves per ray: the frame times fit about 14 ns
/// per node step and 16 ns per cell tested, the same within the machine's noise; both are a
/// slab test of one box and a little bookkeeping. Sampling a cell is not in the model: the
/// cells sampled per ray are the same under every tree (1.36 on `bunny` at every leaf size),
/// since the tie rule samples the cells a ray passes in one order until the first hit.
pub const COST_STEP: f64 = 1.0;

/// Cost of testing one cell of a leaf whose box a ray meets, against [`COST_STEP`].
pub const COST_CELL: f64 = 1.0;

/// pbrt's `emptyBonus`: the cell term of a split that leaves an empty slab between its sides
/// is scaled by `1 - EMPTY_BONUS`.
pub const EMPTY_BONUS: f64 = 0.5;

impl KdSahTree {
    pub fn build(cells: &CellGrid, leaf_cells: u32) -> Result<KdSahTree> {
        if leaf_cells == 0 {
            return Err(Error::Usage("--leaf-cells must be at least 1".into()));
        }
        // At most 2n - 1 nodes (every split has cells on both sides), each named by a payload.
        if 2 * cells.len() as u64 >= KdNode::MAX_PAYLOAD as u64 {
            return Err(Error::Limit(format!(
                "{} cells are more than the tree can index",
                cells.len()
            )));
        }
        let n = cells.len();
        let order = std::array::from_fn(|axis| by_coordinate(cells, axis));
        let mut b = Builder {
            cells,
            leaf_cells,
            order,
            suffix: vec![EMPTY_BOX; n],
            spill: Vec::with_capacity(n),
            tree: KdSahTree {
                nodes: Vec::with_capacity(2 * n.max(1)),
                aux: Vec::with_capacity(2 * n.max(1)),
                bounds: Vec::with_capacity(2 * n.max(1)),
                runs: Vec::with_capacity(n),
                leaf_cells,
                depth: 0,
            },
        };
        b.node(0, 0, n);
        let mut tree = b.tree;
        tree.nodes.shrink_to_fit();
        tree.aux.shrink_to_fit();
        tree.bounds.shrink_to_fit();
        Ok(tree)
    }

    /// The most bytes its build over `cells` holds at once: the node arrays at the capacity of
    /// `2n` nodes they start with, the runs, and the three orders with the suffix boxes and the
    /// spill list.
    pub fn peak_bytes(cells: &CellGrid) -> u64 {
        let n = cells.len() as u64;
        2 * n.max(1) * (4 + 4 + 24) + n * 4 + n * (3 * 4 + 24 + 4)
    }
}

/// The best split of a node found so far.
#[derive(Clone, Copy)]
struct Split {
    cost: f64,
    axis: usize,
    /// The plane in cell coordinates: cells below it have a smaller coordinate on `axis`.
    plane: u32,
}

struct Builder<'a> {
    cells: &'a CellGrid,
    leaf_cells: u32,
    /// The cells sorted along x, y and z; a node owns the same range of all three.
    order: [Vec<u32>; 3],
    /// Per position of a node's range, the box of the cells from there to its end.
    suffix: Vec<[Vec3; 2]>,
    /// Where a stable partition puts the cells above the plane for a moment.
    spill: Vec<u32>,
    tree: KdSahTree,
}

impl Builder<'_> {
    /// Builds the node over the cells at `start..end` of the three orders, as the next node.
    fn node(&mut self, depth: u32, start: usize, end: usize) {
        let index = self.tree.nodes.len();
        let cells = self.cells;
        let bounds = cells_box(cells, self.order[0][start..end].iter().copied());
        self.tree.bounds.push(bounds);
        self.tree.depth = self.tree.depth.max(depth);
        let n = end - start;
        let split = if n > 1 && depth < MAX_DEPTH {
            self.best_split(start, end, bounds)
        } else {
            None
        };
        let leaf_cost = COST_CELL * n as f64;
        let split = split.filter(|s| n > self.leaf_cells as usize || s.cost < leaf_cost);
        let Some(Split { axis, plane, .. }) = split else {
            self.tree
                .nodes
                .push(KdNode::leaf(self.tree.runs.len() as u32));
            self.tree.aux.push(n as u32);
            self.tree.runs.extend_from_slice(&self.order[0][start..end]);
            return;
        };
        // A placeholder until the child above has its index.
        self.tree.nodes.push(KdNode::leaf(0));
        self.tree.aux.push(plane * cells.grid.cell);
        let k = self.partition(start, end, axis, plane);
        self.node(depth + 1, start, start + k);
        self.tree.nodes[index] = KdNode::inner(axis, self.tree.nodes.len() as u32);
        self.node(depth + 1, start + k, end);
    }

    /// The cheapest split of the node over `start..end` (at least two cells, whose box is
    /// `bounds`) on any axis.
    fn best_split(&mut self, start: usize, end: usize, bounds: [Vec3; 2]) -> Option<Split> {
        let cells = self.cells;
        let area = surface_area(bounds).max(f64::MIN_POSITIVE);
        let mut best: Option<Split> = None;
        for axis in 0..3 {
            let items = &self.order[axis][start..end];
            let suffix = &mut self.suffix[..items.len()];
            let mut b = [Vec3::INFINITY, Vec3::NEG_INFINITY];
            for (s, &c) in suffix.iter_mut().zip(items).rev() {
                b = grow(b, cells, c);
                *s = b;
            }
            let coord = |c: u32| cells.coord[c as usize][axis];
            let mut below = [Vec3::INFINITY, Vec3::NEG_INFINITY];
            for i in 1..items.len() {
                below = grow(below, cells, items[i - 1]);
                let (last, first) = (coord(items[i - 1]), coord(items[i]));
                if last == first {
                    continue;
                }
                // The cells below end at `last + 1`; anything before `first` is empty.
                let cost = split_cost(
                    area,
                    [surface_area(below), surface_area(suffix[i])],
                    [i, items.len() - i],
                    first > last + 1,
                );
                if best.is_none_or(|b| cost < b.cost) {
                    // Midway across the empty slab, if there is one.
                    let plane = (last + 1 + first) / 2;
                    best = Some(Split { cost, axis, plane });
                }
            }
        }
        best
    }

    /// Partitions `start..end` of every order stably into the cells below `plane` on `axis`
    /// and those above; returns how many are below.
    fn partition(&mut self, start: usize, end: usize, axis: usize, plane: u32) -> usize {
        let cells = self.cells;
        let mut k = 0;
        for list in &mut self.order {
            let items = &mut list[start..end];
            self.spill.clear();
            let mut w = 0;
            for i in 0..items.len() {
                let c = items[i];
                if cells.coord[c as usize][axis] < plane {
                    items[w] = c;
                    w += 1;
                } else {
                    self.spill.push(c);
                }
            }
            items[w..].copy_from_slice(&self.spill);
            k = w;
        }
        k
    }
}

/// The cells sorted along `axis` by coordinate, then index: a counting sort over the cell
/// coordinates (a few hundred at most) that takes the cells in index order, so ties keep it.
pub(super) fn by_coordinate(cells: &CellGrid, axis: usize) -> Vec<u32> {
    let span = cells
        .coord
        .iter()
        .map(|c| c[axis] as usize + 1)
        .max()
        .unwrap_or(0);
    // `start[k]`: where the next cell of coordinate k goes.
    let mut start = vec![0u32; span + 1];
    for c in &cells.coord {
        start[c[axis] as usize + 1] += 1;
    }
    for k in 1..=span {
        start[k] += start[k - 1];
    }
    let mut list = vec![0u32; cells.len()];
    for (i, c) in cells.coord.iter().enumerate() {
        let at = &mut start[c[axis] as usize];
        list[*at as usize] = i as u32;
        *at += 1;
    }
    list
}

/// The cost of a split of a node whose box has surface area `area` into sides whose boxes have
/// `areas` and which hold `counts` cells; `gap`: an empty slab lies between the sides.
pub fn split_cost(area: f64, areas: [f64; 2], counts: [usize; 2], gap: bool) -> f64 {
    let cells = (areas[0] * counts[0] as f64 + areas[1] * counts[1] as f64) / area;
    let bonus = if gap { 1.0 - EMPTY_BONUS } else { 1.0 };
    COST_STEP + COST_CELL * bonus * cells
}

/// `b` grown by cell `c`'s box.
#[inline]
fn grow(b: [Vec3; 2], cells: &CellGrid, c: u32) -> [Vec3; 2] {
    [
        b[0].min(cells.lo[c as usize]),
        b[1].max(cells.hi[c as usize]),
    ]
}

pub fn surface_area([lo, hi]: [Vec3; 2]) -> f64 {
    let d = (hi - lo).as_dvec3();
    2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
}
