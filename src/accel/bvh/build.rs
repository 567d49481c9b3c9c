//! Building the hierarchy by binned SAH (Wald, "On fast construction of SAH-based bounding
//! volume hierarchies", 2007; Embree's `heuristic_binning`): a node's cells are binned by
//! centroid into [`BINS`] equal slabs of the centroid box along each axis, and the cut between
//! bins with the lowest cost `NODE_COST + CELL_COST · (A_l n_l + A_r n_r) / A` wins, `A` the
//! half area of a box and `n` its cells. The node becomes a leaf instead where it has at most
//! `leaf_cells` cells and their cost as a leaf, `CELL_COST · n`, is no more than the best cut.
//!
//! Costs: `CELL_COST` is the price of a cell in a visited leaf (its clip and its place in the
//! entry order; sampling is left out, since a ray samples the cells it passes whatever the
//! tree) and `NODE_COST` that of an inner node (both child boxes, the order, the stack). Their
//! ratio was chosen by rendering dragon, skull, bunny and the dragon level set at 512² on one
//! thread with `--leaf-cells 4` and 8 over ratios from 1/4 to 4 and keeping the fastest for
//! both traversal modes (docs/PERFORMANCE.md).
//!
//! Below [`SAH_DEPTH`] splits are at the median cell along the widest centroid axis, which
//! bounds the depth by [`MAX_DEPTH`] whatever the cells. Subtrees of more than
//! [`PARALLEL_CELLS`] cells are built on rayon threads and joined; the arrays come out the same
//! as a sequential build's, whatever the thread count.

use glam::Vec3;

use super::{Bvh, BvhNode};
use crate::accel::cells_box;
use crate::cells::CellGrid;
use crate::error::{Error, Result};

/// Centroid bins per axis.
pub const BINS: usize = 32;
/// The cost of an inner node, in units of a cell in a leaf (see the module doc).
pub const NODE_COST: f32 = 1.0;
pub const CELL_COST: f32 = 1.0;
/// Depth from which splits are at the median rather than by SAH.
pub const SAH_DEPTH: u32 = 40;
/// Deepest node the builder can make: median splits halve the cells, and there are fewer than
/// 2^[`MAX_CELLS_LOG2`] of them.
pub const MAX_DEPTH: u32 = SAH_DEPTH + MAX_CELLS_LOG2;
const MAX_CELLS_LOG2: u32 = 29;
/// Subtrees of more cells than this are built in parallel.
const PARALLEL_CELLS: usize = 8192;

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
        let ctx = Ctx {
            cells,
            centroid: (0..cells.len())
                .map(|c| (cells.lo[c] + cells.hi[c]) * 0.5)
                .collect(),
            leaf_cells: leaf_cells as usize,
        };
        let mut items: Vec<u32> = (0..cells.len() as u32).collect();
        let root = cells_box(cells, items.iter().copied());
        let part = ctx.part(&mut items, root, 0);
        Ok(Bvh {
            nodes: part.nodes,
            bounds: part.bounds,
            leaves: part.leaves,
            leaf_cells,
            depth: part.depth,
        })
    }
}

/// What every node's build reads.
struct Ctx<'a> {
    cells: &'a CellGrid,
    /// Per cell, the centre of its box.
    centroid: Vec<Vec3>,
    leaf_cells: usize,
}

/// A subtree, laid out as the whole tree is: its root at 0, then depth first, children side by
/// side; leaf offsets into its own `leaves`.
struct Part {
    nodes: Vec<BvhNode>,
    bounds: Vec<[Vec3; 2]>,
    leaves: Vec<u32>,
    depth: u32,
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

impl Ctx<'_> {
    /// The subtree over `items`, whose cells' box is `bbox`, at `depth`.
    fn part(&self, items: &mut [u32], bbox: [Vec3; 2], depth: u32) -> Part {
        let mut p = Part {
            nodes: vec![BvhNode::leaf(0)],
            bounds: vec![bbox],
            leaves: vec![],
            depth,
        };
        if items.len() <= PARALLEL_CELLS {
            self.node(&mut p, 0, items, depth);
            return p;
        }
        let Some(cut) = self.cut(items, bbox, depth) else {
            self.leaf(&mut p, 0, items);
            return p;
        };
        let (l, r) = items.split_at_mut(cut.left);
        let [bl, br] = cut.boxes;
        let (pl, pr) = rayon::join(
            || self.part(l, bl, depth + 1),
            || self.part(r, br, depth + 1),
        );
        // The children's roots go to 1 and 2, the rest of each after them in turn; a node at
        // `i > 0` of a part moves by the same shift as the inner nodes' child indices.
        p.nodes[0] = BvhNode::inner(1);
        let shift = [2, pl.nodes.len() + 1];
        let leaf_shift = [0, pl.leaves.len()];
        let moved = |k: usize, n: BvhNode| {
            if n.is_leaf() {
                BvhNode::leaf((n.leaf_offset() + leaf_shift[k]) as u32)
            } else {
                BvhNode::inner((n.first_child() + shift[k]) as u32)
            }
        };
        for (k, q) in [&pl, &pr].into_iter().enumerate() {
            p.nodes.push(moved(k, q.nodes[0]));
            p.bounds.push(q.bounds[0]);
        }
        for (k, q) in [&pl, &pr].into_iter().enumerate() {
            p.nodes.extend(q.nodes[1..].iter().map(|&n| moved(k, n)));
            p.bounds.extend_from_slice(&q.bounds[1..]);
        }
        p.leaves = pl.leaves;
        p.leaves.extend_from_slice(&pr.leaves);
        p.depth = pl.depth.max(pr.depth);
        p
    }

    /// Builds node `index` of `p` (its box already set) over `items`, sequentially.
    fn node(&self, p: &mut Part, index: usize, items: &mut [u32], depth: u32) {
        p.depth = p.depth.max(depth);
        let Some(cut) = self.cut(items, p.bounds[index], depth) else {
            self.leaf(p, index, items);
            return;
        };
        let c = p.nodes.len();
        p.nodes[index] = BvhNode::inner(c as u32);
        p.nodes.extend([BvhNode::leaf(0); 2]);
        p.bounds.extend(cut.boxes);
        let (l, r) = items.split_at_mut(cut.left);
        self.node(p, c, l, depth + 1);
        self.node(p, c + 1, r, depth + 1);
    }

    fn leaf(&self, p: &mut Part, index: usize, items: &[u32]) {
        p.nodes[index] = BvhNode::leaf(p.leaves.len() as u32);
        p.leaves.push(items.len() as u32);
        p.leaves.extend_from_slice(items);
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
