//! `isocast voxelize`: a mesh's signed distance field written as an NRRD volume.
//!
//! The NRRD writer of `field::nrrd` streams the header and the float32 little-endian samples,
//! x fastest, raw or gzip. `space directions` and `space origin` carry the grid's geometry, so
//! a reader that honours them puts the volume exactly where the mesh was. Nodes outside the
//! band hold the clamped ±band distance, as in the field. The samples are written slice by
//! slice from the sparse field: the dense volume never sits in memory, but its size is still
//! held to the memory budget so a typo in the resolution cannot fill a disk.

use std::io::Write;
use std::path::Path;

use super::{MeshSdf, TriMesh, fit_grid};
use crate::error::{Error, Result};
use crate::field::Grid;
pub use crate::field::nrrd::Encoding;
use crate::field::nrrd::write_samples_with;

/// What `voxelize` made.
#[derive(Clone, Debug)]
pub struct Voxelized {
    pub grid: Grid,
    pub triangles: usize,
    pub band_bricks: usize,
    /// Reading the mesh and building the field, in milliseconds.
    pub sdf_ms: f64,
    /// Writing the file, in milliseconds.
    pub write_ms: f64,
}

/// Reads `mesh`, builds its field on the fitted grid and writes it to `out`.
pub fn voxelize(
    mesh: &Path,
    resolution: u32,
    band: f64,
    out: &Path,
    encoding: Encoding,
    max_bytes: u64,
) -> Result<Voxelized> {
    let start = std::time::Instant::now();
    let bad = |msg: String| Error::Usage(format!("{}: {msg}", mesh.display()));
    // Refused before the work, not after it.
    crate::error::check_writable(out)?;
    let tri = TriMesh::read(mesh, max_bytes)?;
    let (lo, hi) = tri.bounds();
    let grid = fit_grid(lo, hi, resolution, band).map_err(bad)?;
    let dense = grid.dims.x as u64 * grid.dims.y as u64 * grid.dims.z as u64 * 4;
    if dense > max_bytes {
        return Err(Error::Usage(format!(
            "{}: {} x {} x {} float samples are {} MiB, more than the memory budget of {} MiB (--max-memory)",
            out.display(),
            grid.dims.x,
            grid.dims.y,
            grid.dims.z,
            dense >> 20,
            max_bytes >> 20
        )));
    }
    let sdf = MeshSdf::build(&tri, &grid, band, max_bytes).map_err(bad)?;
    let sdf_ms = start.elapsed().as_secs_f64() * 1e3;
    let start = std::time::Instant::now();
    let comment = format!(
        "signed distance to {} (negative inside), exact within {band} voxels, clamped beyond",
        mesh.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    );
    write_samples_with(
        out,
        (grid.dims, &grid.frame),
        encoding,
        &comment,
        &mut |w| write_slices(w, &grid, &sdf),
    )?;
    Ok(Voxelized {
        triangles: sdf.triangles,
        band_bricks: sdf.band_bricks,
        grid,
        sdf_ms,
        write_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

fn write_slices(w: &mut dyn Write, grid: &Grid, sdf: &MeshSdf) -> std::io::Result<()> {
    let d = grid.dims;
    let mut slice = Vec::with_capacity(d.x as usize * d.y as usize * 4);
    for k in 0..d.z {
        slice.clear();
        for j in 0..d.y {
            for i in 0..d.x {
                slice.extend_from_slice(&sdf.value(i, j, k).to_le_bytes());
            }
        }
        w.write_all(&slice)?;
    }
    Ok(())
}
