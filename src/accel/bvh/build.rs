//! Building the hierarchy by binned SAH (Wald, "On fast construction of SAH-based bounding
//! volume hierarchies", 2007; Embree's `heuristic_binning`): a node's cells are binned by
//! centroid into [`BINS`] equal slabs of the centroid box along each axis, and the cut between
//! bins with the lowest cost `NODE_COST + CELL_COST · (A_l n_l + A_r n_r) / A` wins, `A` the
//! half area of a box and `n` its cells. The node becomes a leaf instead where it has at most
//! `leaf_cells` cells and their cost as a leaf, `CELL_COST · n`, is no more than the best cut.
//!
//! Costs: `CELL_COST` is the price of a cell in a visited leaf (its clip and its place in the
//! entry order; sampling is left out, since a ray samples the cells it passes whatever the
//! tree) and `NODE_COST` that of an inner node (both child boxes, the order, the stack). The
//! ratio was measured: builds with `NODE_COST / CELL_COST` from 1/4 to 8 rendered dragon,
//! bunny, skull and the OpenVDB dragon at 512² on one thread, single rays and packets, with 4
//! and 8 cells per leaf, within a few percent of each other (the host's noise); below 1 every
//! pair of cells is cut apart (twice the nodes), and the higher it is the fuller the leaves:
//! 2 keeps the speed with 40% fewer nodes than 1 at 4 cells per leaf.
//!
//! From [`SAH_DEPTH`] down splits are at the median cell along the widest centroid axis, which
//! bounds the depth by [`MAX_DEPTH`] whatever the cells. The build is sequential: subtrees built
//! on rayon threads and joined (tried, for 40,555 and 163,158 cells of the OpenVDB dragon) were
//! no faster on two cores.

use glam::Vec3;

use super::{Bvh, BvhNode};
use crate::accel::cells_box;
use crate::cells::CellGrid;
use crate::error::{Error, Result};

/// Centroid bins per axis.
pub const BINS: usize = 32;
/// The cost of an inner node, in units of a cell in a leaf (see the module doc).
pub const NODE_COST: f32 = 2.0;
pub const CELL_COST: f32 = 1.0;
/// Depth from which splits are at the median rather than by SAH.
pub const SAH_DEPTH: u32 = 40;
/// Deepest node the builder can make: median splits halve the cells, and there are fewer than
/// 2^[`MAX_CELLS_LOG2`] of them.
pub const MAX_DEPTH: u32 = SAH_DEPTH + MAX_CELLS_LOG2;
const MAX_CELLS_LOG2: u32 = 29;

impl Bvh {
    pub fn build(cells: &CellGrid, leaf_cells: u32) -> Result<Bvh> {
        if leaf_cells == 0 {
            return Err(Error::Usage("--leaf-cells must be at least 1".into()));
        }
        if cells.len() >= 1 << MAX_CELLS_LOG2 {
            return Err(Error::Limit(format!(
                "{} cells are more than the hierarchy can index",
                cells.len()
            )));
        }
        let mut items: Vec<u32> = (0..cells.len() as u32).collect();
        // At most 2n - 1 nodes (no leaf is empty), and a count and n cells in the runs of at
        // most n leaves: arrays of those capacities never grow by doubling.
        let n = cells.len();
        let mut nodes = Vec::with_capacity((2 * n).max(1));
        nodes.push(BvhNode::leaf(0));
        let mut bounds = Vec::with_capacity((2 * n).max(1));
        bounds.push(cells_box(cells, items.iter().copied()));
        let mut b = Builder {
            cells,
            centroid: (0..n).map(|c| (cells.lo[c] + cells.hi[c]) * 0.5).collect(),
            leaf_cells: leaf_cells as usize,
            bvh: Bvh {
                nodes,
                bounds,
                leaves: Vec::with_capacity(2 * n),
                leaf_cells,
                depth: 0,
            },
        };
        b.node(0, &mut items, 0);
        Ok(b.bvh)
    }

    /// The most bytes its build over `cells` holds at once: the arrays at the capacities they
    /// start with, the list of cells it partitions and their centroids.
    pub fn peak_bytes(cells: &CellGrid) -> u64 {
        let n = cells.len() as u64;
        2 * n.max(1) * (4 + 24) + 2 * n * 4 + n * (4 + 12)
    }
}

struct Builder<'a> {
    cells: &'a CellGrid,
    /// Per cell, the centre of its box.
    centroid: Vec<Vec3>,
    leaf_cells: usize,
    /// The hierarchy so far.
    bvh: Bvh,
}

/// A cut of a node's cells: the first `left` of them (as partitioned) go to the first child.
struct Cut {
    left: usize,
    boxes: [[Vec3; 2]; 2],
}

#[derive(Clone, Copy)]
struct Bin {
    count: u32,
    lo: Vec3,
    hi: Vec3,
}

const NO_BIN: Bin = Bin {
    count: 0,
    lo: Vec3::INFINITY,
    hi: Vec3::NEG_INFINITY,
};

impl Bin {
    fn add(&mut self, lo: Vec3, hi: Vec3, count: u32) {
        self.count += count;
        self.lo = self.lo.min(lo);
        self.hi = self.hi.max(hi);
    }

    fn join(&mut self, o: &Bin) {
        self.add(o.lo, o.hi, o.count);
    }

    /// Half the surface area of the box.
    fn area(&self) -> f32 {
        half_area([self.lo, self.hi])
    }
}

fn half_area([lo, hi]: [Vec3; 2]) -> f32 {
    let d = (hi - lo).max(Vec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

impl Builder<'_> {
    /// Builds node `index` (its box already set) over `items`, depth first: a cut puts both
    /// children at the end of the array, then builds the first one's subtree, then the other's.
    fn node(&mut self, index: usize, items: &mut [u32], depth: u32) {
        let bvh = &mut self.bvh;
        bvh.depth = bvh.depth.max(depth);
        let Some(cut) = self.cut(items, self.bvh.bounds[index], depth) else {
            let bvh = &mut self.bvh;
            bvh.nodes[index] = BvhNode::leaf(bvh.leaves.len() as u32);
            bvh.leaves.push(items.len() as u32);
            bvh.leaves.extend_from_slice(items);
            return;
        };
        let bvh = &mut self.bvh;
        let c = bvh.nodes.len();
        bvh.nodes[index] = BvhNode::inner(c as u32);
        bvh.nodes.extend([BvhNode::leaf(0); 2]);
        bvh.bounds.extend(cut.boxes);
        let (l, r) = items.split_at_mut(cut.left);
        self.node(c, l, depth + 1);
        self.node(c + 1, r, depth + 1);
    }

    /// How to cut `items` (partitioning them), or `None` where the node is a leaf.
    fn cut(&self, items: &mut [u32], bbox: [Vec3; 2], depth: u32) -> Option<Cut> {
        let n = items.len();
        if n <= 1 {
            return None;
        }
        let (clo, chi) = items
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &c| {
                let m = self.centroid[c as usize];
                (lo.min(m), hi.max(m))
            });
        let extent = chi - clo;
        if depth >= SAH_DEPTH || extent.max_element() <= 0.0 {
            return (n > self.leaf_cells).then(|| self.median(items, extent));
        }
        // Bin every cell on all three axes at once.
        let scale = Vec3::select(extent.cmpgt(Vec3::ZERO), BINS as f32 / extent, Vec3::ZERO);
        let bin_of = |c: u32, a: usize| {
            (((self.centroid[c as usize][a] - clo[a]) * scale[a]) as usize).min(BINS - 1)
        };
        let mut bins = [[NO_BIN; BINS]; 3];
        for &c in items.iter() {
            let (lo, hi) = (self.cells.lo[c as usize], self.cells.hi[c as usize]);
            for (a, axis) in bins.iter_mut().enumerate() {
                axis[bin_of(c, a)].add(lo, hi, 1);
            }
        }
        // Sweep each axis: the right side's area-weighted counts from the top, then the left
        // side's from the bottom, costing each cut between bins.
        let mut best: Option<(f32, usize, usize)> = None;
        for (a, axis) in bins.iter().enumerate() {
            if extent[a] <= 0.0 {
                continue;
            }
            let mut right = [0.0f32; BINS];
            let mut acc = NO_BIN;
            for i in (1..BINS).rev() {
                acc.join(&axis[i]);
                right[i] = if acc.count == 0 {
                    -1.0
                } else {
                    acc.area() * acc.count as f32
                };
            }
            let mut acc = NO_BIN;
            for i in 1..BINS {
                acc.join(&axis[i - 1]);
                if acc.count == 0 || right[i] < 0.0 {
                    continue;
                }
                let cost = acc.area() * acc.count as f32 + right[i];
                if best.is_none_or(|b| cost < b.0) {
                    best = Some((cost, a, i));
                }
            }
        }
        let area = half_area(bbox).max(f32::MIN_POSITIVE);
        let (cost, axis, i) = best?;
        let split_cost = NODE_COST + CELL_COST * cost / area;
        if n <= self.leaf_cells && CELL_COST * n as f32 <= split_cost {
            return None;
        }
        let left = partition(items, |c| bin_of(c, axis) < i);
        let (mut bl, mut br) = (NO_BIN, NO_BIN);
        for b in &bins[axis][..i] {
            bl.join(b);
        }
        for b in &bins[axis][i..] {
            br.join(b);
        }
        Some(Cut {
            left,
            boxes: [[bl.lo, bl.hi], [br.lo, br.hi]],
        })
    }

    /// The cut at the median cell along the widest centroid axis (then by cell index).
    fn median(&self, items: &mut [u32], extent: Vec3) -> Cut {
        let axis = extent.max_position();
        let key = |&c: &u32| (self.centroid[c as usize][axis], c);
        let half = items.len() / 2;
        items.select_nth_unstable_by(half, |x, y| {
            let (kx, ky) = (key(x), key(y));
            kx.0.total_cmp(&ky.0).then(kx.1.cmp(&ky.1))
        });
        let (l, r) = items.split_at(half);
        Cut {
            left: half,
            boxes: [
                cells_box(self.cells, l.iter().copied()),
                cells_box(self.cells, r.iter().copied()),
            ],
        }
    }
}

/// Moves the items for which `left` holds to the front; returns how many there are.
fn partition(items: &mut [u32], left: impl Fn(u32) -> bool) -> usize {
    let (mut i, mut j) = (0, items.len());
    while i < j {
        if left(items[i]) {
            i += 1;
        } else {
            j -= 1;
            items.swap(i, j);
        }
    }
    i
}
