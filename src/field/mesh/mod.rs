//! Mesh fields (SPEC 2 `mesh`): a triangle mesh read from a file (`load`), turned into a
//! narrow-band signed distance field on the scene grid (`sdf`, with the winding number of
//! `winding` for the sign where the mesh is open), and written out as a volume (`voxelize`).
//!
//! The mesh keeps its own coordinates. Unless the scene grid comes from elsewhere, it is fitted
//! around the mesh ([`fit_grid`]): `resolution` nodes along the box's longest side, cubic
//! voxels, and a margin of `band + 2` voxels (rounded up) on every side so that the band never
//! reaches the grid's faces. Values are exact distances (negative inside) within `band` voxels
//! of the surface and ±`band` beyond it.

pub mod load;
pub mod sdf;
pub mod voxelize;
pub mod winding;

use std::sync::Arc;

use glam::{DVec3, UVec3};

pub use load::TriMesh;
pub use sdf::MeshSdf;

use crate::field::Grid;

/// Nodes along the longest side of a fitted grid when the scene does not say.
pub const DEFAULT_RESOLUTION: u32 = 128;
/// Voxels from the surface within which distances are exact, when the scene does not say.
pub const DEFAULT_BAND: f64 = 3.0;
pub use sdf::MIN_BAND;

/// A mesh field: the file it came from and its signed distance on the scene grid.
#[derive(Clone, Debug)]
pub struct MeshField {
    pub path: String,
    pub vertices: usize,
    pub band_voxels: f64,
    pub sdf: Arc<MeshSdf>,
}

/// Voxels of margin around the mesh's box for a band of `band` voxels.
pub fn margin(band: f64) -> u32 {
    band.ceil() as u32 + 2
}

/// The grid fitted around the box `[lo, hi]`: `resolution` nodes along its longest side, cubic
/// voxels, the box centred with [`margin`] voxels to spare on every side.
pub fn fit_grid(
    lo: DVec3,
    hi: DVec3,
    resolution: u32,
    band: f64,
) -> std::result::Result<Grid, String> {
    let m = margin(band);
    let inner = resolution as i64 - 1 - 2 * m as i64;
    if inner < 2 {
        return Err(format!(
            "resolution {resolution} leaves no room for the mesh inside a margin of {m} voxels on each side; it needs at least {}",
            2 * m + 3
        ));
    }
    let ext = hi - lo;
    let longest = ext.max_element();
    if !(longest > 0.0 && longest.is_finite()) {
        return Err("the mesh's bounding box is empty".into());
    }
    let h = longest / inner as f64;
    let mut dims = UVec3::ZERO;
    let mut origin = DVec3::ZERO;
    for a in 0..3 {
        // Rounding must not add a node on the longest side: it has `resolution` exactly.
        let voxels = ((ext[a] / h) * (1.0 - 1e-12)).ceil().min(inner as f64) as u32;
        dims[a] = voxels + 2 * m + 1;
        origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * (dims[a] - 1) as f64 * h;
    }
    Ok(Grid {
        dims,
        frame: super::Frame::new(origin, DVec3::splat(h)),
        cell: 4,
    })
}
