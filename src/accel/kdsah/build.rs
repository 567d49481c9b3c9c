//! Building the tree: the surface area heuristic over cell boundaries on all three axes, swept
//! exactly (module doc of [`kdsah`](super) for the cost).
//!
//! The node's cells are kept in three orders, one sorted along each axis (by coordinate, then
//! index), all over the same range of the three lists; a split partitions each list stably, so
//! the children's ranges are sorted too and no node sorts again: `O(n)` per level after the
//! first sort. The sweep along an axis takes the box of every suffix from one backward pass and
//! that of every prefix on the way forward.
//!
//! The sides of the top nodes (down to `PAR_DEPTH`, of at least `PAR_CELLS` cells) are built
//! on two cores (rayon's `join`), each over its own part of the orders and into arrays of its
//! own, then copied after their parent with their node and run indices moved: the tree is the
//! one a single core builds, node for node.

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
        Ok(Self::build_split(cells, leaf_cells, PAR_CELLS))
    }

    /// The build, with the subtrees of nodes of at least `par_cells` cells (above
    /// [`PAR_DEPTH`]) built on other cores: the tree is the same whatever `par_cells` is.
    pub(super) fn build_split(cells: &CellGrid, leaf_cells: u32, par_cells: usize) -> KdSahTree {
        let mut order: [Vec<u32>; 3] = std::array::from_fn(|axis| by_coordinate(cells, axis));
        let [x, y, z] = &mut order;
        let top = Builder::new(cells, leaf_cells, par_cells, [x, y, z]);
        let mut tree = top.subtree(0);
        tree.nodes.shrink_to_fit();
        tree.aux.shrink_to_fit();
        tree.bounds.shrink_to_fit();
        tree
    }

    /// The most bytes its build over `cells` holds at once: the node arrays at the capacity of
    /// `2n` nodes and the runs, twice (the subtrees built on other cores are held in arrays of
    /// their own until copied into their parent's), the three orders, and the suffix boxes and
    /// spill list of the builders at work (together over at most the `n` cells).
    pub fn peak_bytes(cells: &CellGrid) -> u64 {
        let n = cells.len() as u64;
        let nodes = 2 * n.max(1) * (4 + 4 + 24) + n * 4;
        2 * nodes + n * 3 * 4 + n * (24 + 4)
    }
}

/// Nodes of at least this many cells, above [`PAR_DEPTH`], have their two subtrees built on
/// two cores (their own arrays, joined after), so that only builds that take a while are
/// split and each join's copy is small beside its build (a choice, not a measured optimum).
const PAR_CELLS: usize = 4096;

/// Subtrees are built on other cores down to this depth (up to 2^`PAR_DEPTH` at once).
const PAR_DEPTH: u32 = 3;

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
    par_cells: usize,
    /// The subtree's cells sorted along x, y and z; a node owns the same range of all three.
    order: [&'a mut [u32]; 3],
    /// Per position of a node's range, the box of the cells from there to its end.
    suffix: Vec<[Vec3; 2]>,
    /// Where a stable partition puts the cells above the plane for a moment.
    spill: Vec<u32>,
    tree: KdSahTree,
}

impl<'a> Builder<'a> {
    fn new(
        cells: &'a CellGrid,
        leaf_cells: u32,
        par_cells: usize,
        order: [&'a mut [u32]; 3],
    ) -> Self {
        let n = order[0].len();
        Builder {
            cells,
            leaf_cells,
            par_cells,
            order,
            suffix: vec![EMPTY_BOX; n],
            spill: Vec::with_capacity(n),
            // Sized by the first node (see `node`).
            tree: KdSahTree {
                nodes: vec![],
                aux: vec![],
                bounds: vec![],
                runs: vec![],
                leaf_cells,
                depth: 0,
            },
        }
    }

    /// The subtree over all of the builder's cells, rooted at `depth`, with node and run
    /// indices counted from its own start.
    fn subtree(mut self, depth: u32) -> KdSahTree {
        let n = self.order[0].len();
        self.node(depth, 0, n);
        self.tree
    }

    /// Room for `nodes` more nodes (in every per-node array) and `runs` more run entries, at
    /// exactly that, so that the arrays never double (the peak count relies on it).
    fn reserve(&mut self, nodes: usize, runs: usize) {
        let t = &mut self.tree;
        t.nodes.reserve_exact(nodes);
        t.aux.reserve_exact(nodes);
        t.bounds.reserve_exact(nodes);
        t.runs.reserve_exact(runs);
    }

    /// Appends a subtree built on its own, its node and run indices moved past what is here.
    fn append(&mut self, sub: KdSahTree) {
        let t = &mut self.tree;
        let (node_base, run_base) = (t.nodes.len() as u32, t.runs.len() as u32);
        t.nodes.extend(sub.nodes.iter().map(|&n| {
            if n.is_leaf() {
                KdNode::leaf(n.leaf_offset() + run_base)
            } else {
                KdNode::inner(n.axis(), n.payload() + node_base)
            }
        }));
        t.aux.extend_from_slice(&sub.aux);
        t.bounds.extend_from_slice(&sub.bounds);
        t.runs.extend_from_slice(&sub.runs);
        t.depth = t.depth.max(sub.depth);
    }

    /// Builds the node over the cells at `start..end` of the three orders, as the next node.
    fn node(&mut self, depth: u32, start: usize, end: usize) {
        let cells = self.cells;
        let bounds = cells_box(cells, self.order[0][start..end].iter().copied());
        let n = end - start;
        let split = if n > 1 && depth < MAX_DEPTH {
            self.best_split(start, end, bounds)
        } else {
            None
        };
        let leaf_cost = COST_CELL * n as f64;
        let split = split.filter(|s| n > self.leaf_cells as usize || s.cost < leaf_cost);
        // Only a builder's first node can be split on two cores: below it, nodes are deeper
        // and smaller. Such a builder holds its own node and then its sides' nodes; any other
        // holds the at most `2n - 1` nodes of its cells.
        let two_cores = split.is_some() && depth < PAR_DEPTH && n >= self.par_cells;
        if self.tree.nodes.capacity() == 0 && !two_cores {
            let all = self.order[0].len();
            self.reserve(2 * all.max(1), all);
        }
        let t = &mut self.tree;
        let index = t.nodes.len();
        t.bounds.push(bounds);
        t.depth = t.depth.max(depth);
        let Some(Split { axis, plane, .. }) = split else {
            t.nodes.push(KdNode::leaf(t.runs.len() as u32));
            t.aux.push(n as u32);
            t.runs.extend_from_slice(&self.order[0][start..end]);
            return;
        };
        // A placeholder until the child above has its index.
        t.nodes.push(KdNode::leaf(0));
        t.aux.push(plane * cells.grid.cell);
        let k = self.partition(start, end, axis, plane);
        if two_cores {
            // The two sides on two cores, each over its own part of the orders, with scratch
            // of its own: this builder's is not needed again.
            (self.suffix, self.spill) = (vec![], vec![]);
            let (leaf_cells, par_cells) = (self.leaf_cells, self.par_cells);
            let [x, y, z] = &mut self.order;
            let (x0, x1) = x[start..end].split_at_mut(k);
            let (y0, y1) = y[start..end].split_at_mut(k);
            let (z0, z1) = z[start..end].split_at_mut(k);
            let (below, above) = rayon::join(
                || Builder::new(cells, leaf_cells, par_cells, [x0, y0, z0]).subtree(depth + 1),
                || Builder::new(cells, leaf_cells, par_cells, [x1, y1, z1]).subtree(depth + 1),
            );
            self.reserve(
                below.nodes.len() + above.nodes.len(),
                below.runs.len() + above.runs.len(),
            );
            self.append(below);
            self.tree.nodes[index] = KdNode::inner(axis, self.tree.nodes.len() as u32);
            self.append(above);
            return;
        }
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
