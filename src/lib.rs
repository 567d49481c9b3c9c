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

/// The seeded generator of the integration tests and the benches, for the unit tests too.
#[cfg(test)]
#[allow(dead_code)]
#[path = "../tests/support/rng.rs"]
mod test_rng;

use std::time::Instant;

pub use error::{Error, Result};

use accel::{AccelInfo, AccelOptions, Isosurface};
use cells::{CellGrid, Refused};
use scene::Scene;

/// Most cells a grid may be cut into: the builder looks at every one, so this bounds the time
/// a scene can take to build (about 512³ cells, e.g. 2049³ nodes at `cell = 4`).
pub const MAX_GRID_CELLS: u64 = 1 << 27;

/// Builds what rays are cast against, the stored cells and the structure `accel` over them;
/// returns it with the build time in milliseconds. Memory is not bounded: [`build_within`].
pub fn build(scene: &Scene, accel: &AccelInfo, opts: &AccelOptions) -> Result<(Isosurface, f64)> {
    build_within(scene, accel, opts, u64::MAX)
}

/// [`build`] holding at most `max_bytes` at any moment (`--max-memory`, SPEC 7): the fields as
/// loaded, the cells and their build's own peak, then the structure and its build's peak (its
/// bound is known before it allocates). A scene that needs more is refused with what it needs.
pub fn build_within(
    scene: &Scene,
    accel: &AccelInfo,
    opts: &AccelOptions,
    max_bytes: u64,
) -> Result<(Isosurface, f64)> {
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
    let mib = |b: u64| format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64);
    let refuse = |need: u64, what: String| {
        Error::Limit(format!(
            "{}: the model needs {} at its peak ({what}), more than --max-memory {}",
            scene.name,
            mib(need),
            mib(max_bytes)
        ))
    };
    let fields: u64 = scene.fields.iter().map(|f| f.source.memory_bytes()).sum();
    let cells = CellGrid::build_within(scene, max_bytes.saturating_sub(fields)).map_err(|r| {
        match r {
            Refused::Memory(c) => {
                let what = format!("fields {}, building the cells {}", mib(fields), mib(c));
                refuse(fields + c, what)
            }
            Refused::Slab { field, samples } => Error::Limit(format!(
                "{}: field {}'s stored cells hold {samples} samples or more, more than the {} one field's slab can address; use a larger cell or a coarser grid",
                scene.name,
                scene.fields[field].name,
                u32::MAX
            )),
        }
    })?;
    let kept = fields + cells.memory_bytes() as u64;
    let structure = (accel.peak_bytes)(&cells, opts);
    if kept.saturating_add(structure) > max_bytes {
        let what = format!(
            "fields {}, cells {}, building the {} structure {}",
            mib(fields),
            mib(cells.memory_bytes() as u64),
            accel.name,
            mib(structure)
        );
        return Err(refuse(kept + structure, what));
    }
    let accel = (accel.build)(&cells, opts)?;
    Ok((
        Isosurface { cells, accel },
        start.elapsed().as_secs_f64() * 1e3,
    ))
}
