//! Sources of scalar fields and the grid they are sampled on (SPEC 1).
//!
//! A field is anything that gives a value at each grid node: an exact signed distance of a
//! primitive, a dense volume read from a file, a sparse OpenVDB tree, or the narrow-band signed
//! distance of a triangle mesh (`mesh`), computed on the scene grid when the scene is loaded.
//! Every field is normalised so that its surface is 0 and inside is negative;
//! [`Field::node_value`] returns the normalised value. Nothing here is dense unless the source
//! itself is (a raw, INR, NRRD, NIfTI, MetaImage or DICOM volume): primitives are evaluated at the nodes on demand,
//! OpenVDB trees stay sparse, a mesh keeps only the bricks near its surface, and only the cells
//! that the surface passes keep their samples (see `cells`).

pub mod decode;
pub mod dicom;
pub mod frame;
pub mod mesh;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod orient;
pub mod primitive;
pub mod vdb;
pub mod volume;

use glam::{DVec3, UVec3};

pub use frame::Frame;
pub use mesh::MeshField;
pub use primitive::Primitive;
pub use vdb::Vdb;
pub use volume::Volume;

/// Largest grid dimension, from scenes and files alike; keeps node indices and split planes
/// far inside their bit fields.
pub const MAX_DIM: u32 = 1 << 16;

/// The most voxels per cell edge (`grid.cell`, `--cell`).
pub const MAX_CELL: u32 = 64;

/// The scene grid: `dims` nodes along each axis, placed in the world by `frame`. Grid space is
/// the node index space: node (i, j, k) sits at grid point (i, j, k).
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub dims: UVec3,
    pub frame: Frame,
    /// Voxels per cell edge.
    pub cell: u32,
}

impl Grid {
    pub fn node_world(&self, i: u32, j: u32, k: u32) -> DVec3 {
        self.frame
            .point_to_world(DVec3::new(i as f64, j as f64, k as f64))
    }

    /// Grid-space extent of the box: from 0 to `dims - 1` on each axis.
    pub fn grid_max(&self) -> DVec3 {
        (self.dims - UVec3::ONE).as_dvec3()
    }

    /// The world box of the grid: the smallest and largest coordinates of its corners (for
    /// an axis-aligned frame, its first and last node).
    pub fn world_min(&self) -> DVec3 {
        if self.frame.is_axis_aligned() {
            return self.frame.point_to_world(DVec3::ZERO);
        }
        self.corners().fold(DVec3::INFINITY, DVec3::min)
    }

    pub fn world_max(&self) -> DVec3 {
        if self.frame.is_axis_aligned() {
            return self.frame.point_to_world(self.grid_max());
        }
        self.corners().fold(DVec3::NEG_INFINITY, DVec3::max)
    }

    /// The world positions of the grid box's eight corners.
    fn corners(&self) -> impl Iterator<Item = DVec3> + '_ {
        box_corners(DVec3::ZERO, self.grid_max()).map(|g| self.frame.point_to_world(g))
    }

    /// The world box around the grid-space box `[lo, hi]`: the smallest and largest
    /// coordinates of its eight corners (two of them are not enough once the frame turns the
    /// grid). A box that is not finite (an empty one) stays infinite, from +∞ to −∞.
    pub fn world_box(&self, lo: DVec3, hi: DVec3) -> [DVec3; 2] {
        if !(lo.is_finite() && hi.is_finite()) {
            return [DVec3::INFINITY, DVec3::NEG_INFINITY];
        }
        bounds(box_corners(lo, hi).map(|g| self.frame.point_to_world(g)))
    }

    /// The grid-space box around the world box `[lo, hi]`, by its eight corners as
    /// [`Grid::world_box`] goes the other way.
    pub fn grid_box(&self, lo: DVec3, hi: DVec3) -> [DVec3; 2] {
        bounds(box_corners(lo, hi).map(|w| self.frame.point_to_grid(w)))
    }

    /// Cells per axis: the last cell along an axis may be thinner than `cell` voxels.
    pub fn cells_per_axis(&self) -> UVec3 {
        let voxels = self.dims - UVec3::ONE;
        (voxels + UVec3::splat(self.cell - 1)) / self.cell
    }
}

/// The eight corners of the box `[lo, hi]`.
fn box_corners(lo: DVec3, hi: DVec3) -> impl Iterator<Item = DVec3> {
    (0..8).map(move |c| {
        let pick = |bit: u32, a: usize| if c & bit != 0 { hi[a] } else { lo[a] };
        DVec3::new(pick(1, 0), pick(2, 1), pick(4, 2))
    })
}

/// The smallest and largest coordinates of `points`.
fn bounds(points: impl Iterator<Item = DVec3>) -> [DVec3; 2] {
    points.fold([DVec3::INFINITY, DVec3::NEG_INFINITY], |[a, b], p| {
        [a.min(p), b.max(p)]
    })
}

/// Where a field's values come from.
#[derive(Clone, Debug)]
pub enum Source {
    Primitive(Primitive),
    Volume(Box<Volume>),
    Vdb(Vdb),
    Mesh(MeshField),
}

/// One named field of a scene, with its normalisation: the stored value is
/// `sign * (raw - iso)`, `sign` = +1 for inside `below` and −1 for inside `above`.
#[derive(Clone, Debug)]
pub struct Field {
    pub name: String,
    pub source: Source,
    pub iso: f64,
    pub inside_above: bool,
}

impl Source {
    /// Bytes the field's own data holds once loaded: what `--max-memory` counts for it.
    pub fn memory_bytes(&self) -> u64 {
        (match self {
            Source::Primitive(_) => 0,
            Source::Volume(v) => v.data.len() * 4,
            Source::Vdb(v) => v.tree.memory_bytes(),
            Source::Mesh(m) => m.sdf.memory_bytes(),
        }) as u64
    }
}

impl Field {
    fn normalise(&self, raw: f64) -> f32 {
        let v = raw - self.iso;
        (if self.inside_above { -v } else { v }) as f32
    }

    /// The normalised value at node (i, j, k) of `grid`.
    pub fn node_value(&self, grid: &Grid, i: u32, j: u32, k: u32) -> f32 {
        match &self.source {
            Source::Primitive(p) => self.normalise(p.distance(grid.node_world(i, j, k))),
            Source::Volume(v) => self.normalise(v.value(i, j, k) as f64),
            Source::Vdb(v) => self.normalise(v.value(i, j, k) as f64),
            Source::Mesh(m) => self.normalise(m.sdf.value(i, j, k) as f64),
        }
    }

    /// The normalised values at nodes `lo + (x, y, z)`, each coordinate clamped to `hi`, for
    /// `x, y, z < side`, x fastest: [`node_value`](Self::node_value) at each. An OpenVDB tree
    /// fills the block at once, with a lookup per row run in a leaf instead of per node.
    pub fn block_values(&self, grid: &Grid, lo: UVec3, hi: UVec3, side: usize, out: &mut [f32]) {
        if let Source::Vdb(v) = &self.source {
            v.block(lo, hi, side, out);
            for x in out.iter_mut() {
                *x = self.normalise(*x as f64);
            }
            return;
        }
        let mut n = 0;
        for z in 0..side {
            let k = (lo.z + z as u32).min(hi.z);
            for y in 0..side {
                let j = (lo.y + y as u32).min(hi.y);
                for x in 0..side {
                    let i = (lo.x + x as u32).min(hi.x);
                    out[n] = self.node_value(grid, i, j, k);
                    n += 1;
                }
            }
        }
    }

    /// A bound on the normalised field over the nodes of the grid-space box `[lo, hi]` that
    /// costs less than sampling them, when the source has one. Exact distances are 1-Lipschitz
    /// in world units, so the value at the box centre ± the half diagonal bounds every node in
    /// the box. An OpenVDB tree bounds the box by the value ranges of the leaves and tiles it
    /// meets, so a box away from the active voxels is settled without reading a node. A mesh
    /// field answers for boxes that lie wholly in bricks holding only a sign: every node there
    /// has the clamped value ±band, exactly. Dense volumes have no such bound.
    pub fn bound(&self, grid: &Grid, lo: UVec3, hi: UVec3) -> Option<(f32, f32)> {
        match &self.source {
            Source::Primitive(p) => {
                let wlo = grid.frame.point_to_world(lo.as_dvec3());
                let whi = grid.frame.point_to_world(hi.as_dvec3());
                let centre = (wlo + whi) * 0.5;
                let mut radius = (whi - wlo).length() * 0.5;
                if !grid.frame.is_axis_aligned() {
                    // A sheared cell's other diagonals may be the longer ones.
                    let (l, h) = (lo.as_dvec3(), hi.as_dvec3());
                    for corner in [
                        DVec3::new(h.x, l.y, l.z),
                        DVec3::new(l.x, h.y, l.z),
                        DVec3::new(l.x, l.y, h.z),
                    ] {
                        let far = grid.frame.point_to_world(corner);
                        radius = radius.max((far - centre).length());
                    }
                }
                let d = p.distance(centre) - self.iso;
                let d = if self.inside_above { -d } else { d };
                // A margin so that rounding of the f32 node values can never flip a sign the
                // bound declared constant.
                let slack = radius * (1.0 + 1e-6) + 1e-6 * (1.0 + d.abs());
                Some(((d - slack) as f32, (d + slack) as f32))
            }
            Source::Vdb(v) => {
                // The node values are normalised by the same monotone map, so the normalised
                // range is exactly the range of the normalised values: no slack is needed.
                let (a, b) = v.range(lo, hi);
                let (a, b) = (self.normalise(a as f64), self.normalise(b as f64));
                Some((a.min(b), a.max(b)))
            }
            Source::Mesh(m) => {
                let v = self.normalise(m.sdf.constant(lo, hi)? as f64);
                Some((v, v))
            }
            Source::Volume(_) => None,
        }
    }
}
