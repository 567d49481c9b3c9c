//! isocast: a CPU ray caster for isosurfaces of sparse scalar grids and their CSG combinations.
//!
//! The pipeline, one module a stage: a [`scene`] (TOML or built-in) names [`field`]s and a
//! [`csg`] expression on a grid placed in the world by its [`field::Frame`]; [`cells`] samples
//! the fields and keeps only the cells the surface can pass, each with its own simplified CSG
//! program; an [`accel`] structure (the kd-tree of `u32` nodes by default) is built over them;
//! the [`ray::Camera`] makes rays, a [`traverse`] mode walks them through the structure to the
//! cells, [`sample`] finds the surface inside a cell, [`shade`] computes normals and Phong
//! colour, [`render`] runs tiles on all cores and [`image`] writes the files.

pub mod accel;
pub mod accuracy;
pub mod bench;
pub mod cells;
pub mod chart;
pub mod csg;
pub mod error;
pub mod field;
pub mod image;
pub mod ray;
pub mod reference;
pub mod render;
pub mod sample;
pub mod scene;
pub mod shade;
pub mod simd;
pub mod stats;
pub mod traverse;
pub mod trilinear;

use std::time::Instant;

pub use error::{Error, Result};

use accel::{AccelInfo, AccelOptions, Isosurface};
use cells::CellGrid;
use scene::Scene;

/// Most cells a grid may be cut into: the builder looks at every one, so this bounds the time
/// a scene can take to build (about 512³ cells, e.g. 2049³ nodes at `cell = 4`).
pub const MAX_GRID_CELLS: u64 = 1 << 27;

/// Builds what rays are cast against, the stored cells and the structure `accel` over them;
/// returns it with the build time in milliseconds.
pub fn build(scene: &Scene, accel: &AccelInfo, opts: &AccelOptions) -> Result<(Isosurface, f64)> {
    let start = Instant::now();
    let n = scene.grid.cells_per_axis().as_u64vec3();
    let total = n.x * n.y * n.z;
    if total > MAX_GRID_CELLS {
        return Err(Error::Limit(format!(
            "{}: the grid of {:?} nodes makes {total} cells of {}³ voxels, more than the {MAX_GRID_CELLS} this build walks; use a larger cell or a coarser grid",
            scene.name,
            scene.grid.dims.to_array(),
            scene.grid.cell
        )));
    }
    let cells = CellGrid::build(scene);
    let accel = (accel.build)(&cells, opts)?;
    Ok((
        Isosurface { cells, accel },
        start.elapsed().as_secs_f64() * 1e3,
    ))
}
