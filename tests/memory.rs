//! `--max-memory` bounds the whole model (SPEC 7): the fields as loaded, the cells and the
//! structure with their builds' own peaks. What a refusal says a scene needs is enough to build
//! it, and less than that is refused; a structure's bound holds what it keeps.

mod support;

use isocast::accel::{ACCELS, AccelOptions};
use isocast::cells::{CellGrid, Refused};
use isocast::scene::BUILTIN;
use support::{builtin, isocast, parse, stderr, tmp};

/// The stored cells of two builds are the same: records, programs, samples and bits.
fn same_cells(a: &CellGrid, b: &CellGrid) -> Result<(), &'static str> {
    let checks = [
        (a.coord == b.coord, "coordinates"),
        (a.slots == b.slots, "slots"),
        (a.ops == b.ops, "programs"),
        (a.slabs == b.slabs, "samples"),
        (a.open == b.open, "open voxels"),
        (a.interior == b.interior, "interior bits"),
        (a.gradient_bound == b.gradient_bound, "gradient bounds"),
    ];
    match checks.iter().find(|c| !c.0) {
        Some(c) => Err(c.1),
        None => Ok(()),
    }
}

#[test]
fn the_cells_build_within_exactly_the_bytes_a_refusal_names() {
    for b in BUILTIN {
        let scene = builtin(b.name);
        let Refused::Memory(need) =
            CellGrid::build_within(&scene, 0).expect_err("nothing fits in no bytes")
        else {
            panic!("{}: refused for another reason than memory", b.name)
        };
        let free = CellGrid::build(&scene);
        let within = CellGrid::build_within(&scene, need)
            .unwrap_or_else(|n| panic!("{}: refused at the {need} bytes named ({n:?})", b.name));
        if let Err(what) = same_cells(&free, &within) {
            panic!("{}: a bounded build has other {what}", b.name);
        }
        assert_eq!(
            CellGrid::build_within(&scene, need - 1).expect_err("one byte short"),
            Refused::Memory(need),
            "{}: the need named depends on the budget",
            b.name
        );
        // The need covers the cells kept and their layout copy.
        assert!(
            need >= 2 * within.memory_bytes() as u64 - (within.interior.len() * 8) as u64,
            "{}: {need} bytes named for cells of {} bytes",
            b.name,
            within.memory_bytes()
        );
    }
}

#[test]
fn every_structure_keeps_no_more_than_its_bound() {
    let fine = parse(
        "csg = \"a - b\"\n[grid]\ndims = [97, 89, 81]\n[fields]\na = { torus = { center = [48, 44, 40], axis = [0.3, 1, 0.2], major = 28, minor = 9 } }\nb = { sphere = { center = [40, 40, 40], radius = 30 } }\n",
    );
    let mut scenes: Vec<_> = BUILTIN.iter().map(|b| builtin(b.name)).collect();
    scenes.push(fine);
    for scene in &scenes {
        let cells = CellGrid::build(scene);
        for a in ACCELS {
            for leaf_cells in [1, 4, 16] {
                let opts = AccelOptions { leaf_cells };
                let bound = (a.peak_bytes)(&cells, &opts);
                let built = (a.build)(&cells, &opts).expect("builds");
                assert!(
                    built.memory_bytes() as u64 <= bound,
                    "{} on {} at {leaf_cells} per leaf: keeps {} bytes, bound {bound}",
                    a.name,
                    scene.name,
                    built.memory_bytes()
                );
            }
        }
    }
}

/// The MiB a refusal says the model needs at its peak.
fn named_need(err: &str) -> f64 {
    let at = err
        .find("needs ")
        .unwrap_or_else(|| panic!("no need named: {err}"))
        + 6;
    let n = err[at..].split(' ').next().unwrap();
    n.parse()
        .unwrap_or_else(|_| panic!("not a number of MiB: {err}"))
}

#[test]
fn a_scene_is_refused_below_what_it_says_it_needs_and_built_at_it() {
    let d = tmp("memory-need");
    // A fine grid: several MiB of cells, so that whole MiB steps fall on both sides.
    std::fs::write(
        d.join("fine.toml"),
        "[grid]\ndims = [301, 301, 301]\n[fields]\na = { sphere = { center = [150, 150, 150], radius = 120 } }\n",
    )
    .unwrap();
    let o = isocast(&["info", "fine.toml", "--max-memory", "1"], &d);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("building the cells") && err.contains("--max-memory 1.0 MiB"));
    assert!(!err.contains("panicked"));
    let need = named_need(&err);
    assert!(need > 2.0, "{err}");
    let enough = need.ceil() as u64 + 1;
    let o = isocast(
        &["info", "fine.toml", "--max-memory", &enough.to_string()],
        &d,
    );
    assert!(o.status.success(), "at {enough} MiB: {}", stderr(&o));
    let short = (need.floor() as u64 - 1).to_string();
    let o = isocast(&["info", "fine.toml", "--max-memory", &short], &d);
    assert_eq!(o.status.code(), Some(2), "at {short} MiB: {}", stderr(&o));
}

#[test]
fn the_fields_share_one_budget_and_count_in_the_models_need() {
    let d = tmp("memory-fields");
    // Two volumes of 64³ f32 samples, 1 MiB each as loaded.
    let n = 64usize;
    let mut bytes = Vec::with_capacity(n * n * n * 4);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let p = [x, y, z].map(|c| c as f32 - 31.5);
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                bytes.extend_from_slice(&(r - 25.0).to_le_bytes());
            }
        }
    }
    std::fs::write(d.join("ball.raw"), &bytes).unwrap();
    let field = |name: &str| {
        format!("{name} = {{ file = \"ball.raw\", dims = [64, 64, 64], type = \"f32\" }}\n")
    };
    std::fs::write(d.join("one.toml"), format!("[fields]\n{}", field("a"))).unwrap();
    std::fs::write(
        d.join("two.toml"),
        format!("[fields]\n{}{}", field("a"), field("b")),
    )
    .unwrap();
    // One volume fits in 1 MiB, but nothing is left for its cells; the need names it.
    let o = isocast(&["info", "one.toml", "--max-memory", "1"], &d);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("fields 1.0 MiB"), "{}", stderr(&o));
    // Two do not fit in 1 MiB: the second file is refused as it is read.
    let o = isocast(&["info", "two.toml", "--max-memory", "1"], &d);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("fields.b"), "{}", stderr(&o));
    let o = isocast(&["info", "two.toml", "--max-memory", "64"], &d);
    assert!(o.status.success(), "{}", stderr(&o));
}
