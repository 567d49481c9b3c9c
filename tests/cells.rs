//! The sparse cell grid and the tree over it: per-cell CSG simplification keeps the sign of the
//! full expression, cells left out contain no surface, and the tree's invariants hold (and
//! `validate` does catch a broken tree).

mod support;

use std::path::Path;

use glam::{UVec3, Vec3};
use isocast::cells::CellGrid;
use isocast::csg::{Class, Op, Simplified};
use isocast::scene::{LoadLimits, Scene};
use isocast::trilinear;
use support::*;

/// The full CSG expression at grid point `p`, from every field's own nodes.
fn full_value(scene: &Scene, p: Vec3) -> f32 {
    let g = &scene.grid;
    let v = p.floor().as_uvec3().min(g.dims - UVec3::splat(2));
    let f = p - v.as_vec3();
    let vals: Vec<f32> = scene
        .fields
        .iter()
        .map(|field| {
            let mut c = [0.0f32; 8];
            for (n, c) in c.iter_mut().enumerate() {
                let o = UVec3::new(n as u32 & 1, (n as u32 >> 1) & 1, (n as u32 >> 2) & 1);
                let q = v + o;
                *c = field.node_value(g, q.x, q.y, q.z);
            }
            trilinear::interpolate(&c, f)
        })
        .collect();
    scene.csg.eval(&vals)
}

fn scenes() -> Vec<Scene> {
    let mut rng = Rng::new(5);
    let mut out: Vec<Scene> = isocast::scene::BUILTIN
        .iter()
        .map(|b| builtin(b.name))
        .collect();
    for _ in 0..8 {
        out.push(parse(&random_scene_toml(&mut rng)));
    }
    // A thin last cell on every axis (63 voxels is not a multiple of 4... 62 is not either).
    out.push(parse(
        "csg = \"a - b\"\n[grid]\ndims = [40, 35, 30]\nspacing = [1.0, 0.8, 1.2]\ncell = 4\n[fields]\n\
         a = { sphere = { center = [20, 14, 18], radius = 14 } }\nb = { box = { min = [10, 0, 0], max = [30, 12, 20] } }\n",
    ));
    out
}

#[test]
fn simplified_programs_keep_the_sign_of_the_full_expression() {
    let mut rng = Rng::new(17);
    for scene in scenes() {
        let cells = CellGrid::build(&scene);
        assert!(!cells.is_empty(), "{}: some cells are stored", scene.name);
        let mut simplified = 0;
        for c in 0..cells.len() as u32 {
            let i = c as usize;
            if cells.program(c).is_empty() {
                continue;
            }
            if cells.cell_slots(c).len() < scene.fields.len() {
                simplified += 1;
            }
            for _ in 0..24 {
                let p = cells.lo[i]
                    + (cells.hi[i] - cells.lo[i])
                        * Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32);
                let ours = cells.eval(c, p).0;
                let full = full_value(&scene, p);
                assert_eq!(
                    ours <= 0.0,
                    full <= 0.0,
                    "{}: cell {c} at {p}: {ours} vs full {full}",
                    scene.name
                );
                assert_eq!(ours > 0.0, full > 0.0);
            }
        }
        if scene.fields.len() > 1 {
            assert!(
                simplified > 0,
                "{}: multi-field scenes simplify some cells",
                scene.name
            );
        }
    }
}

#[test]
fn cells_left_out_contain_no_surface() {
    let mut rng = Rng::new(23);
    for scene in scenes() {
        let cells = CellGrid::build(&scene);
        let g = &scene.grid;
        let n = g.cells_per_axis();
        let mut left_out = 0;
        for z in 0..n.z {
            for y in 0..n.y {
                for x in 0..n.x {
                    let coord = UVec3::new(x, y, z);
                    if cells.map.contains_key(&cells.key(coord)) {
                        continue;
                    }
                    left_out += 1;
                    let lo = (coord * g.cell).as_vec3();
                    let hi = (coord * g.cell + UVec3::splat(g.cell))
                        .min(g.dims - UVec3::ONE)
                        .as_vec3();
                    let mut points: Vec<Vec3> = (0..8)
                        .map(|k| {
                            Vec3::new(
                                if k & 1 == 0 { lo.x } else { hi.x },
                                if k & 2 == 0 { lo.y } else { hi.y },
                                if k & 4 == 0 { lo.z } else { hi.z },
                            )
                        })
                        .collect();
                    for _ in 0..16 {
                        points.push(
                            lo + (hi - lo)
                                * Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32),
                        );
                    }
                    let inside: Vec<bool> = points
                        .iter()
                        .map(|&p| full_value(&scene, p) <= 0.0)
                        .collect();
                    assert!(
                        inside.iter().all(|&s| s == inside[0]),
                        "{}: left-out cell {coord} has a sign change",
                        scene.name
                    );
                    let on_box =
                        coord.cmpeq(UVec3::ZERO).any() || (coord + UVec3::ONE).cmpeq(n).any();
                    assert!(
                        !(on_box && inside[0]),
                        "{}: left-out cell {coord} is inside at the grid box",
                        scene.name
                    );
                }
            }
        }
        assert!(left_out > 0, "{}: the grid is sparse", scene.name);
    }
}

/// The cells stored, and those marked wholly inside, are exactly what a look at each cell's
/// own node values finds: a cell is stored where the CSG expression over its fields' node
/// ranges can change sign, or where it is inside and touches the grid box; it is interior
/// where it is inside elsewhere. This holds the build's shortcuts (cheap bounds, runs of cells
/// passed over whole) to the plain rule, on the built-in and random scenes, the OpenVDB test
/// sphere and, when the data is there, the OpenVDB dragon and the bunny's distance field.
#[test]
fn the_cells_stored_are_those_a_cell_by_cell_look_finds() {
    let mut all = scenes();
    all.push(parse(&format!(
        "[fields]\ns = {{ file = \"{}\" }}\n",
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/sphere.vdb")
            .display()
    )));
    for name in ["dragon-vdb", "bunny"] {
        let d = isocast::scene::data::find(name).unwrap();
        if has_data(d.file) {
            all.push(Scene::load_data(d, &data_dir(), &LoadLimits::default()).unwrap());
        }
    }
    let mut interior = 0;
    for scene in all {
        let cells = CellGrid::build(&scene);
        let g = &scene.grid;
        let n = g.cells_per_axis();
        let mut stored = 0;
        for z in 0..n.z {
            for y in 0..n.y {
                for x in 0..n.x {
                    let coord = UVec3::new(x, y, z);
                    let lo = coord * g.cell;
                    let hi = (lo + UVec3::splat(g.cell)).min(g.dims - UVec3::ONE);
                    let class: Vec<Class> = scene
                        .fields
                        .iter()
                        .map(|f| {
                            let (a, b) = node_range(f, g, lo, hi);
                            Class::of(a, b)
                        })
                        .collect();
                    let on_box = lo.cmpeq(UVec3::ZERO).any() || hi.cmpeq(g.dims - 1).any();
                    let (want_stored, want_interior) = match scene.csg.simplify(&class) {
                        Simplified::Outside => (false, false),
                        Simplified::Inside => (on_box, !on_box),
                        Simplified::Expr(_) => (true, false),
                    };
                    let is_stored = cells.map.contains_key(&cells.key(coord));
                    let centre = (lo + hi).as_vec3() * 0.5;
                    assert_eq!(
                        (is_stored, cells.in_interior(centre)),
                        (want_stored, want_interior),
                        "{}: cell {coord} (stored, interior)",
                        scene.name
                    );
                    stored += want_stored as usize;
                    interior += want_interior as usize;
                }
            }
        }
        assert_eq!(stored, cells.len(), "{}", scene.name);
        assert!(stored > 0, "{}: some cells are stored", scene.name);
    }
    assert!(interior > 0, "some scenes have cells wholly inside");
}

/// Every registered structure passes its own check (which includes its leaf maximum) at every
/// leaf size, on the built-in, random and thin-edged scenes.
#[test]
fn every_structure_validates_at_every_leaf_size() {
    for scene in scenes() {
        let cells = CellGrid::build(&scene);
        for a in isocast::accel::ACCELS {
            for leaf in [1, 2, 3, 4, 8, 64, 1 << 20] {
                let opts = isocast::accel::AccelOptions { leaf_cells: leaf };
                let s = (a.build)(&cells, &opts).unwrap();
                s.validate(&cells)
                    .unwrap_or_else(|e| panic!("{} {} leaf {leaf}: {e}", scene.name, a.name));
            }
        }
    }
}

#[test]
fn trees_validate_at_every_leaf_size() {
    for scene in scenes() {
        let cells = CellGrid::build(&scene);
        for leaf in [1, 2, 3, 4, 8, 64, 1 << 20] {
            let tree = isocast::accel::kd::KdTree::build(&cells, leaf).unwrap();
            tree.validate(&cells)
                .unwrap_or_else(|e| panic!("{} leaf {leaf}: {e}", scene.name));
            let in_leaves: usize = tree
                .nodes
                .iter()
                .filter(|n| n.is_leaf())
                .map(|&n| tree.leaf_run(n).len())
                .sum();
            assert_eq!(in_leaves, cells.len());
        }
    }
}

#[test]
fn validate_catches_broken_trees() {
    use isocast::accel::kd::{KdNode, KdTree};
    let scene = builtin("sphere");
    let cells = CellGrid::build(&scene);
    let fresh = || KdTree::build(&cells, 4).unwrap();

    let mut t = fresh();
    let root = t.nodes[0];
    t.nodes[0] = KdNode::inner(root.axis(), root.split() + 1);
    assert!(
        t.validate(&cells).is_err(),
        "a plane off the cell boundaries"
    );

    let mut t = fresh();
    let last = t.leaves.len() - 1;
    t.leaves[last] = t.leaves[last - 1];
    assert!(
        t.validate(&cells).is_err(),
        "a cell in two leaves and one in none"
    );

    let mut t = fresh();
    t.nodes[0] = KdNode::inner((t.nodes[0].axis() + 1) % 3, 32);
    assert!(t.validate(&cells).is_err(), "axes out of turn");

    let mut t = fresh();
    t.leaf_cells = 1;
    assert!(t.validate(&cells).is_err(), "a leaf over the maximum");

    // A node box that leaves out some of its cells would let a walk skip them.
    let mut t = fresh();
    t.bounds[0][1].x -= 1.0;
    assert!(t.validate(&cells).is_err(), "a root box short of its cells");
    let mut t = fresh();
    let leaf = t
        .nodes
        .iter()
        .rposition(|n| n.is_leaf() && !t.leaf_run(*n).is_empty());
    t.bounds[leaf.unwrap()][0].y += 0.5;
    assert!(t.validate(&cells).is_err(), "a leaf box short of its cells");
}

#[test]
fn validate_catches_broken_macrocell_grids() {
    use isocast::accel::grid::{Lattice, MacroGrid};
    let scene = builtin("sphere");
    let cells = CellGrid::build(&scene);
    let fresh = || MacroGrid::build(&cells, 4);
    assert!(fresh().validate(&cells).is_ok());
    // A surface crosses about `s²` cells of a macrocell of `s³`.
    assert_eq!(Lattice::of(&cells, 4).side, 2);
    assert_eq!(Lattice::of(&cells, 5).side, 3);
    assert_eq!(Lattice::of(&cells, 1).side, 1);

    let mut g = fresh();
    let m = g.start.windows(2).position(|w| w[1] > w[0]).unwrap();
    g.start[m + 1] -= 1;
    assert!(
        g.validate(&cells).is_err(),
        "a cell moved into the next macrocell"
    );

    let mut g = fresh();
    let last = g.runs.len() - 1;
    g.runs.swap(0, last);
    assert!(
        g.validate(&cells).is_err(),
        "two cells swapped between macrocells"
    );

    let mut g = fresh();
    g.runs[1] = g.runs[0];
    assert!(g.validate(&cells).is_err(), "a cell twice, one in none");

    let mut g = fresh();
    g.bounds[1].z -= 1.0;
    assert!(g.validate(&cells).is_err(), "a box short of the cells");

    // The distances the walks leap by, against every pair of macrocells.
    let g = fresh();
    let dims = g.lattice.dims.as_ivec3();
    let coords: Vec<_> = (0..g.lattice.len() as i32)
        .map(|m| glam::IVec3::new(m % dims.x, m / dims.x % dims.y, m / (dims.x * dims.y)))
        .collect();
    let occupied: Vec<_> = (0..coords.len())
        .filter(|&m| !g.run(m).is_empty())
        .collect();
    for (m, c) in coords.iter().enumerate() {
        let d = occupied
            .iter()
            .map(|&o| (coords[o] - *c).abs().max_element())
            .min()
            .unwrap();
        assert_eq!(g.empty[m] as i32, d.min(255), "macrocell {c}");
    }
    let mut g = fresh();
    let far = g.empty.iter().position(|&d| d > 0).unwrap();
    g.empty[far] += 1;
    assert!(
        g.validate(&cells).is_err(),
        "a leap past an occupied macrocell"
    );
}

/// A cell program in float64 on float64 slot values.
fn run_f64(prog: &[Op], vals: &[f64]) -> f64 {
    let mut stack = vec![];
    for &op in prog {
        match op {
            Op::MIN | Op::MAX => {
                let (b, a) = (stack.pop().unwrap(), stack.pop().unwrap());
                stack.push(if op == Op::MIN {
                    f64::min(a, b)
                } else {
                    f64::max(a, b)
                });
            }
            Op::NEG => {
                let a: f64 = stack.pop().unwrap();
                stack.push(-a);
            }
            Op(s) => stack.push(vals[s as usize]),
        }
    }
    stack[0]
}

/// A voxel whose open bit is clear holds no surface: the cell's program over the trilinear
/// fields, in float64 on the stored nodes, is positive at every point of it (its corners and
/// random points inside). And the bits are not all set: on every scene some voxels of stored
/// cells are closed.
#[test]
fn closed_voxels_hold_no_surface() {
    let mut rng = Rng::new(0x0be7);
    for scene in scenes() {
        let cells = CellGrid::build(&scene);
        let (cell, side) = (cells.grid.cell, cells.side);
        let (mut open, mut closed) = (0usize, 0usize);
        for c in 0..cells.len() as u32 {
            let prog = cells.program(c);
            if prog.is_empty() {
                continue;
            }
            let i = c as usize;
            let ext = (cells.hi[i] - cells.lo[i]).as_uvec3();
            let bits = cells.open_bits(c);
            for z in 0..ext.z {
                for y in 0..ext.y {
                    for x in 0..ext.x {
                        let v = (x + cell * (y + cell * z)) as usize;
                        if bits[v / 64] & (1 << (v % 64)) != 0 {
                            open += 1;
                            continue;
                        }
                        closed += 1;
                        let base = x as usize + side * (y as usize + side * z as usize);
                        let corners: Vec<[f32; 8]> = cells
                            .cell_slots(c)
                            .iter()
                            .map(|&s| trilinear::corners(cells.block(s), base, side))
                            .collect();
                        let at_corners = (0..8)
                            .map(|k| [(k & 1) as f64, ((k >> 1) & 1) as f64, (k >> 2) as f64]);
                        let inner = (0..4).map(|_| [rng.f64(), rng.f64(), rng.f64()]);
                        for f in at_corners.chain(inner) {
                            let vals: Vec<f64> = corners
                                .iter()
                                .map(|cs| {
                                    let c = cs.map(f64::from);
                                    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
                                    let y0 =
                                        lerp(lerp(c[0], c[1], f[0]), lerp(c[2], c[3], f[0]), f[1]);
                                    let y1 =
                                        lerp(lerp(c[4], c[5], f[0]), lerp(c[6], c[7], f[0]), f[1]);
                                    lerp(y0, y1, f[2])
                                })
                                .collect();
                            let value = run_f64(prog, &vals);
                            assert!(
                                value > 0.0,
                                "{}: cell {c} voxel ({x}, {y}, {z}) is closed but the program \
                                 is {value} at {f:?} in it",
                                scene.name
                            );
                        }
                    }
                }
            }
        }
        assert!(
            open > 0 && closed > 0,
            "{}: {open} open, {closed} closed",
            scene.name
        );
    }
}
