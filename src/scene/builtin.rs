//! The six built-in scenes of SPEC 6, as scene files. All share a 64³ grid, spacing 1, cell 4.

pub struct Builtin {
    pub name: &'static str,
    pub about: &'static str,
    pub toml: &'static str,
}

pub fn find(name: &str) -> Option<&'static Builtin> {
    BUILTIN.iter().find(|b| b.name == name)
}

pub static BUILTIN: &[Builtin] = &[
    Builtin {
        name: "sphere",
        about: "a sphere of radius 20: smooth curvature everywhere",
        toml: r#"
[grid]
dims = [64, 64, 64]
[fields]
ball = { sphere = { center = [32, 32, 32], radius = 20 } }
"#,
    },
    Builtin {
        name: "box-minus-sphere",
        about: "a cube with a sphere taken out: sharp CSG edges where the sphere cuts the faces",
        toml: r#"
csg = "block - ball"
[grid]
dims = [64, 64, 64]
[fields]
block = { box = { min = [14, 14, 14], max = [50, 50, 50] } }
ball = { sphere = { center = [32, 32, 32], radius = 22 } }
"#,
    },
    Builtin {
        name: "drilled-blocks",
        about: "two overlapping blocks drilled through by a cylinder",
        toml: r#"
csg = "(a | b) - drill"
[grid]
dims = [64, 64, 64]
[fields]
a = { box = { min = [10, 20, 16], max = [54, 44, 32] } }
b = { box = { min = [20, 10, 30], max = [44, 54, 48] } }
drill = { cylinder = { center = [32, 32, 32], axis = [0, 0, 1], radius = 7, height = 60 } }
"#,
    },
    Builtin {
        name: "sphere-minus-cylinders",
        about: "a sphere with three infinite cylinders along x, y and z taken out (the default)",
        toml: r#"
csg = "ball - (cx | cy | cz)"
[grid]
dims = [64, 64, 64]
[fields]
ball = { sphere = { center = [32, 32, 32], radius = 22 } }
cx = { cylinder = { center = [32, 32, 32], axis = [1, 0, 0], radius = 8 } }
cy = { cylinder = { center = [32, 32, 32], axis = [0, 1, 0], radius = 8 } }
cz = { cylinder = { center = [32, 32, 32], axis = [0, 0, 1], radius = 8 } }
"#,
    },
    Builtin {
        name: "diagonal",
        about: "the half space below a plane through the centre with normal (1,1,1), cut by the grid box",
        toml: r#"
[grid]
dims = [64, 64, 64]
[fields]
cut = { plane = { point = [32, 32, 32], normal = [1, 1, 1] } }
"#,
    },
    Builtin {
        name: "thin-sheet",
        about: "a slab 0.3 voxels thick between two planes with normal (1,2,3): thinner than a voxel",
        // p: plane through (32,32,32) + 0.3·(1,2,3)/√14; q: through (32,32,32), normal −(1,2,3).
        toml: r#"
csg = "p & q"
[grid]
dims = [64, 64, 64]
[fields]
p = { plane = { point = [32.08017837257615, 32.16035674515230, 32.24053511772845], normal = [1, 2, 3] } }
q = { plane = { point = [32, 32, 32], normal = [-1, -2, -3] } }
"#,
    },
];

/// The scene `isocast render` draws when none is named.
pub const DEFAULT_SCENE: &str = "sphere-minus-cylinders";
