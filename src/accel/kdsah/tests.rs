//! The builder on hand-made cell sets (where SAH puts its planes, what it cuts off, when it
//! stops) and `validate` on trees broken one invariant at a time.

use glam::{DVec3, UVec3, Vec3};

use super::KdSahTree;
use super::build::{COST_CELL, COST_STEP, EMPTY_BONUS, by_coordinate, split_cost, surface_area};
use crate::accel::Accel;
use crate::accel::kd::KdNode;
use crate::cells::CellGrid;
use crate::field::{Frame, Grid};

const CELL: u32 = 4;

/// A cell grid of `per_axis` cells of `CELL`³ voxels holding only the cells at `coords`: the
/// records the builder and `validate` read (no fields, programs or samples).
fn cell_set(per_axis: UVec3, coords: &[UVec3]) -> CellGrid {
    let dims = per_axis * CELL + UVec3::ONE;
    let lo: Vec<Vec3> = coords.iter().map(|&c| (c * CELL).as_vec3()).collect();
    let hi = lo.iter().map(|&l| l + Vec3::splat(CELL as f32)).collect();
    CellGrid {
        grid: Grid {
            dims,
            frame: Frame::new(DVec3::ZERO, DVec3::ONE),
            cell: CELL,
        },
        cells_per_axis: per_axis,
        side: CELL as usize + 1,
        block_len: (CELL as usize + 1).pow(3),
        coord: coords.to_vec(),
        lo,
        hi,
        slot_start: vec![0; coords.len() + 1],
        slots: Vec::new(),
        prog_start: vec![0; coords.len() + 1],
        ops: Vec::new(),
        slabs: Vec::new(),
        gradient_bound: vec![Vec3::ZERO; coords.len()],
        open_words: 0,
        open: Vec::new(),
        interior: Vec::new(),
        map: Default::default(),
        fetch_ahead: false,
    }
}

/// The cells of the box `[lo, hi)` of cell coordinates.
fn block(lo: UVec3, hi: UVec3) -> Vec<UVec3> {
    let mut out = Vec::new();
    for z in lo.z..hi.z {
        for y in lo.y..hi.y {
            for x in lo.x..hi.x {
                out.push(UVec3::new(x, y, z));
            }
        }
    }
    out
}

fn built(cells: &CellGrid, leaf_cells: u32) -> KdSahTree {
    let tree = KdSahTree::build(cells, leaf_cells).expect("hand-made sets build");
    tree.validate(cells).expect("a fresh tree is valid");
    tree
}

/// The root's axis, plane (grid coordinates) and the index of its child above.
fn root_split(t: &KdSahTree) -> (usize, u32, usize) {
    let root = t.nodes[0];
    assert!(!root.is_leaf(), "the root splits");
    (root.axis(), t.aux[0], root.payload() as usize)
}

#[test]
fn two_clusters_split_in_the_gap_on_the_axis_that_separates_them() {
    for axis in 0..3 {
        let mut per_axis = UVec3::splat(4);
        per_axis[axis] = 16;
        let mut far = UVec3::ZERO;
        far[axis] = 12;
        let mut coords = block(UVec3::ZERO, UVec3::splat(2));
        coords.extend(block(far, far + UVec3::splat(2)));
        let cells = cell_set(per_axis, &coords);
        let t = built(&cells, 8);
        let (a, plane, above) = root_split(&t);
        // The cells below end at cell 2, those above start at 12: midway is cell 7.
        assert_eq!((a, plane), (axis, 7 * CELL), "axis {axis}");
        assert_eq!(t.bounds[1][1][axis], 2.0 * CELL as f32);
        assert_eq!(t.bounds[above][0][axis], 12.0 * CELL as f32);
    }
}

#[test]
fn an_empty_slab_is_cut_off_first() {
    // A 4 × 4 slab of cells at z = 0 and one lone cell at the top: the first split separates
    // them, and neither child's box holds the empty space between.
    let mut coords = block(UVec3::ZERO, UVec3::new(4, 4, 1));
    coords.push(UVec3::new(0, 0, 15));
    let cells = cell_set(UVec3::new(4, 4, 16), &coords);
    let t = built(&cells, 16);
    let (axis, plane, above) = root_split(&t);
    assert_eq!(axis, 2);
    assert!((CELL..=15 * CELL).contains(&plane));
    let (below_box, above_box) = (t.bounds[1], t.bounds[above]);
    assert_eq!(below_box[1].z, CELL as f32);
    assert_eq!(above_box, [cells.lo[16], cells.hi[16]]);
}

#[test]
fn the_empty_bonus_scales_the_cell_term() {
    let (area, areas, counts) = (100.0, [40.0, 30.0], [3, 5]);
    let plain = split_cost(area, areas, counts, false);
    let gap = split_cost(area, areas, counts, true);
    assert_eq!(
        plain - COST_STEP,
        COST_CELL * (40.0 * 3.0 + 30.0 * 5.0) / 100.0
    );
    assert_eq!(gap - COST_STEP, (1.0 - EMPTY_BONUS) * (plain - COST_STEP));
}

#[test]
fn a_leaf_where_no_split_is_cheaper() {
    // Two neighbouring cells under a large maximum: split only if the model says so.
    let coords = [UVec3::ZERO, UVec3::X];
    let cells = cell_set(UVec3::splat(4), &coords);
    let t = built(&cells, 64);
    let one = surface_area([cells.lo[0], cells.hi[0]]);
    let both = surface_area([cells.lo[0], cells.hi[1]]);
    let split = split_cost(both, [one, one], [1, 1], false);
    assert_eq!(t.nodes[0].is_leaf(), split >= 2.0 * COST_CELL);
    // A dense block under a large maximum stops above single cells somewhere, and every
    // leaf is within the maximum when it is small.
    let cells = cell_set(UVec3::splat(8), &block(UVec3::ZERO, UVec3::splat(8)));
    for leaf in [1, 2, 3, 8, 1000] {
        let t = built(&cells, leaf);
        assert!(t.leaves().1 == 0, "leaf {leaf}");
    }
}

#[test]
fn no_cells_make_one_empty_leaf() {
    let cells = cell_set(UVec3::splat(4), &[]);
    let t = built(&cells, 4);
    assert_eq!((t.nodes.len(), t.runs.len(), t.depth), (1, 0, 0));
    assert!(t.nodes[0].is_leaf());
    assert_eq!(t.bounds[0], crate::accel::EMPTY_BOX);
}

#[test]
fn zero_leaf_cells_is_refused() {
    let cells = cell_set(UVec3::splat(4), &[UVec3::ZERO]);
    assert!(KdSahTree::build(&cells, 0).is_err());
}

#[test]
fn memory_follows_the_nodes() {
    let cells = cell_set(UVec3::splat(8), &block(UVec3::ZERO, UVec3::splat(8)));
    let t = built(&cells, 4);
    let n = t.nodes.len();
    assert_eq!(t.memory_bytes(), n * (4 + 4 + 24) + cells.len() * 4);
}

#[test]
fn validate_catches_broken_trees() {
    let mut coords = block(UVec3::ZERO, UVec3::new(4, 4, 2));
    coords.extend(block(UVec3::new(0, 0, 10), UVec3::new(2, 2, 12)));
    let cells = cell_set(UVec3::new(4, 4, 16), &coords);
    let fresh = || built(&cells, 4);
    let broken = |t: KdSahTree, what: &str| {
        assert!(t.validate(&cells).is_err(), "{what}");
    };

    let mut t = fresh();
    t.aux[0] += 1;
    broken(t, "a plane off the cell boundaries");

    let mut t = fresh();
    t.aux[0] = 20 * CELL;
    broken(t, "a plane outside its region");

    let mut t = fresh();
    let last = t.runs.len() - 1;
    t.runs[last] = t.runs[0];
    broken(t, "a cell in two leaves and one in none");

    let mut t = fresh();
    let most = t.nodes.iter().zip(&t.aux).filter(|(n, _)| n.is_leaf());
    t.leaf_cells = most.map(|(_, &c)| c).max().expect("a leaf") - 1;
    broken(t, "a leaf over the maximum");

    let mut t = fresh();
    t.bounds[0][1].x -= 1.0;
    broken(t, "a root box short of its cells");

    let mut t = fresh();
    let leaf = t.nodes.iter().position(|n| n.is_leaf()).expect("a leaf");
    t.bounds[leaf][0].y += 1.0;
    broken(t, "a leaf box short of its cells");

    let mut t = fresh();
    t.nodes[0] = KdNode::inner(t.nodes[0].axis(), 1);
    broken(t, "the child above is the child below");

    let mut t = fresh();
    t.nodes[0] = KdNode::inner(t.nodes[0].axis(), t.nodes.len() as u32);
    broken(t, "a child past the array");

    let mut t = fresh();
    t.nodes.push(KdNode::leaf(0));
    t.aux.push(0);
    t.bounds.push(crate::accel::EMPTY_BOX);
    broken(t, "a node no walk reaches");

    let mut t = fresh();
    t.aux.pop();
    broken(t, "an aux word missing");

    let mut t = fresh();
    t.runs.push(0);
    broken(t, "a run entry in no leaf");

    let mut t = fresh();
    t.depth += 1;
    broken(t, "the depth misreported");
}

/// The counting sort the builder starts from orders cells along each axis as a sort by
/// coordinate, then index, does: on cells in no order, with repeated coordinates.
#[test]
fn cells_are_ordered_by_coordinate_then_index() {
    let mut rng = crate::test_rng::Rng::new(0x0d3);
    let mut below = move |n: u32| rng.below(n as usize) as u32;
    let coords: Vec<UVec3> = (0..500)
        .map(|_| UVec3::new(below(7), below(30), below(3)))
        .collect();
    let cells = cell_set(UVec3::new(7, 30, 3), &coords);
    for axis in 0..3 {
        let mut want: Vec<u32> = (0..coords.len() as u32).collect();
        want.sort_by_key(|&c| (coords[c as usize][axis], c));
        assert_eq!(by_coordinate(&cells, axis), want, "axis {axis}");
    }
    assert!(by_coordinate(&cell_set(UVec3::ONE, &[]), 0).is_empty());
}

/// Subtrees built on other cores and joined give the tree the one-core build gives, node for
/// node: on a solid block, a hollow shell and scattered cells, with sides split down to a
/// few cells so that every depth that may split on two cores does.
#[test]
fn subtrees_built_on_other_cores_join_into_the_same_tree() {
    let mut rng = crate::test_rng::Rng::new(0x7ee);
    let mut below = move |n: u32| rng.below(n as usize) as u32;
    let per_axis = UVec3::splat(20);
    let solid = block(UVec3::ZERO, per_axis);
    let shell: Vec<UVec3> = solid
        .iter()
        .copied()
        .filter(|c| c.min_element() == 0 || c.max_element() == 19)
        .collect();
    let scattered: Vec<UVec3> = solid.iter().copied().filter(|_| below(5) == 0).collect();
    for (what, coords) in [("solid", solid), ("shell", shell), ("scattered", scattered)] {
        let cells = cell_set(per_axis, &coords);
        for leaf_cells in [1, 4] {
            let one = KdSahTree::build_split(&cells, leaf_cells, usize::MAX);
            for par_cells in [2, 64] {
                let two = KdSahTree::build_split(&cells, leaf_cells, par_cells);
                two.validate(&cells).expect("a joined tree is valid");
                let what = format!("{what}, {leaf_cells} a leaf, two cores from {par_cells}");
                assert_eq!(two.nodes, one.nodes, "{what}: nodes");
                assert_eq!(two.aux, one.aux, "{what}: planes and counts");
                assert_eq!(two.bounds, one.bounds, "{what}: boxes");
                assert_eq!(two.runs, one.runs, "{what}: runs");
                assert_eq!(two.depth, one.depth, "{what}: depth");
            }
        }
    }
}
