//! `isocast voxelize`: a mesh's signed distance field written as an NRRD volume.
//!
//! A minimal NRRD (format 4) writer: one header, then the float32 little-endian samples,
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

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    Raw,
    Gzip,
}

impl Encoding {
    pub fn parse(s: &str) -> Option<Encoding> {
        match s {
            "raw" => Some(Encoding::Raw),
            "gzip" => Some(Encoding::Gzip),
            _ => None,
        }
    }
}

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
    if out.is_dir() {
        return Err(Error::Usage(format!(
            "{}: is a directory, expected an .nrrd file to write",
            out.display()
        )));
    }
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
    write_nrrd(out, &grid, &sdf, encoding, &comment)?;
    Ok(Voxelized {
        triangles: sdf.triangles,
        band_bricks: sdf.band_bricks,
        grid,
        sdf_ms,
        write_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// The NRRD header for a float volume on `grid`.
pub fn nrrd_header(grid: &Grid, encoding: Encoding, comment: &str) -> String {
    let d = grid.dims;
    let s = grid.spacing;
    let o = grid.origin;
    format!(
        "NRRD0004\n# {comment}\ntype: float\ndimension: 3\nspace dimension: 3\nsizes: {} {} {}\n\
         space directions: ({},0,0) (0,{},0) (0,0,{})\nspace origin: ({},{},{})\n\
         kinds: domain domain domain\nendian: little\nencoding: {}\n\n",
        d.x,
        d.y,
        d.z,
        s.x,
        s.y,
        s.z,
        o.x,
        o.y,
        o.z,
        match encoding {
            Encoding::Raw => "raw",
            Encoding::Gzip => "gzip",
        }
    )
}

/// Writes the field's node values as an NRRD file, one z slice at a time.
pub fn write_nrrd(
    path: &Path,
    grid: &Grid,
    sdf: &MeshSdf,
    encoding: Encoding,
    comment: &str,
) -> Result<()> {
    let io = |e: std::io::Error| Error::io(path, e);
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    w.write_all(nrrd_header(grid, encoding, comment).as_bytes())
        .map_err(io)?;
    match encoding {
        Encoding::Raw => {
            write_slices(&mut w, grid, sdf).map_err(io)?;
            w.flush().map_err(io)?;
        }
        Encoding::Gzip => {
            let mut z = flate2::write::GzEncoder::new(w, flate2::Compression::fast());
            write_slices(&mut z, grid, sdf).map_err(io)?;
            z.finish().and_then(|mut w| w.flush()).map_err(io)?;
        }
    }
    Ok(())
}

fn write_slices(w: &mut impl Write, grid: &Grid, sdf: &MeshSdf) -> std::io::Result<()> {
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
