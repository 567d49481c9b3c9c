//! A volume file's own frame, made isocast's. Medical formats store an index-to-world frame per
//! file: NIfTI's RAS and DICOM's or NRRD's LPS put the first index axis along −x; a sagittal
//! series puts it along y; an oblique MRI series is rotated. Where every index axis runs along
//! one world axis (either way), the samples are reordered once on load so that the index axes
//! run along +x, +y, +z: the frame is axis-aligned, with its exact and fastest arithmetic. Any
//! other frame (rotated, sheared) keeps its matrix ([`Frame::affine`]): rays go into the file's
//! index space through its inverse. Either way every node keeps its world position and
//! sampling stays trilinear in the file's own grid. Only a degenerate frame (a zero or flat
//! voxel) is refused.
//!
//! Invariant: the output is a permutation of the input samples; no sample is interpolated.

use glam::{DVec3, UVec3};

use super::{Frame, Volume};

/// A file's frame: the world position of node (0, 0, 0) and the world step of each index axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FileFrame {
    pub origin: DVec3,
    pub axes: [DVec3; 3],
}

impl FileFrame {
    /// The frame of an axis-aligned grid.
    pub fn aligned(origin: DVec3, spacing: DVec3) -> FileFrame {
        FileFrame {
            origin,
            axes: [
                DVec3::X * spacing.x,
                DVec3::Y * spacing.y,
                DVec3::Z * spacing.z,
            ],
        }
    }
}

/// The world axis index axis `a` runs along and its signed step, if it runs along one.
fn along(step: DVec3) -> Option<(usize, f64)> {
    let w = step.abs().max_position();
    let len = step[w];
    // Writers print directions in decimal; a component this small next to the axis is noise.
    let noise = len.abs() * 1e-6;
    let off_axis = (0..3).filter(|&b| b != w).all(|b| step[b].abs() <= noise);
    (len.is_finite() && len != 0.0 && off_axis).then_some((w, len))
}

/// Whether `frame` can be read; if not, says why.
pub fn check(frame: &FileFrame) -> Result<(), String> {
    if plan(frame).is_some() {
        return Ok(());
    }
    affine(frame).map(|_| ())
}

/// The frame as an affine one, or why it cannot be: for a reader that keeps its samples where
/// they are (a sparse tree is not reordered).
pub fn affine(frame: &FileFrame) -> Result<Frame, String> {
    Frame::affine(frame.origin, frame.axes).ok_or_else(|| {
        let [a, b, c] = frame.axes.map(|v| format!("({}, {}, {})", v.x, v.y, v.z));
        format!(
            "its index axes step by {a}, {b} and {c} in the world, which span no volume (a \
             zero, flat or non-finite voxel)"
        )
    })
}

/// For each index axis: the world axis it runs along and its signed step, where each runs
/// along its own.
fn plan(frame: &FileFrame) -> Option<[(usize, f64); 3]> {
    let world = frame.axes.map(along);
    let [Some(x), Some(y), Some(z)] = world else {
        return None;
    };
    (x.0 != y.0 && x.0 != z.0 && y.0 != z.0).then_some([x, y, z])
}

/// `data` (x fastest, `dims`) in isocast's frame, given the file's `frame`. Fails as [`check`]
/// does, and on a sample that is not finite (its index in the file's order is named).
pub fn reorient(dims: UVec3, data: Vec<f32>, frame: &FileFrame) -> Result<Volume, String> {
    debug_assert_eq!(data.len(), (dims.x * dims.y * dims.z) as usize);
    if let Some(at) = data.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "sample {at} is not a finite number as f32 (NaN and infinite samples are refused)"
        ));
    }
    let Some(world) = plan(frame) else {
        return Ok(Volume {
            dims,
            frame: affine(frame)?,
            data,
        });
    };
    // The output's axis w is the file's axis `src[w]`.
    let mut src = [0usize; 3];
    for (a, &(w, _)) in world.iter().enumerate() {
        src[w] = a;
    }
    let in_dims = dims.to_array().map(|n| n as usize);
    let out_dims = src.map(|a| in_dims[a]);
    let mut spacing = DVec3::ZERO;
    let mut origin = frame.origin;
    let mut flip = [false; 3];
    for w in 0..3 {
        let step = world[src[w]].1;
        spacing[w] = step.abs();
        if step < 0.0 {
            // The last node along this axis has the lowest coordinate: it becomes node 0.
            origin[w] += step * (out_dims[w] - 1) as f64;
            flip[w] = true;
        }
    }
    let out_dims_u = UVec3::from_array(out_dims.map(|n| n as u32));
    if src == [0, 1, 2] && flip == [false; 3] {
        return Ok(Volume {
            dims: out_dims_u,
            frame: Frame::new(origin, spacing),
            data,
        });
    }
    // The input index step of one output step along each output axis (negative if flipped),
    // and the input index of output node (0, 0, 0).
    let in_stride = [1, in_dims[0], in_dims[0] * in_dims[1]];
    let mut stride = [0isize; 3];
    let mut start = 0isize;
    for w in 0..3 {
        let s = in_stride[src[w]] as isize;
        if flip[w] {
            start += s * (out_dims[w] as isize - 1);
            stride[w] = -s;
        } else {
            stride[w] = s;
        }
    }
    let mut out = Vec::with_capacity(data.len());
    for k in 0..out_dims[2] as isize {
        for j in 0..out_dims[1] as isize {
            let row = start + j * stride[1] + k * stride[2];
            out.extend((0..out_dims[0] as isize).map(|i| data[(row + i * stride[0]) as usize]));
        }
    }
    Ok(Volume {
        dims: out_dims_u,
        frame: Frame::new(origin, spacing),
        data: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A volume whose sample at each node is a function of the node's world position: a
    /// reoriented copy must give every node the value of its world position.
    fn world_values(dims: UVec3, frame: &FileFrame) -> Vec<f32> {
        let mut v = vec![];
        for k in 0..dims.z {
            for j in 0..dims.y {
                for i in 0..dims.x {
                    let p = frame.origin
                        + frame.axes[0] * i as f64
                        + frame.axes[1] * j as f64
                        + frame.axes[2] * k as f64;
                    v.push((p.x * 1.0 + p.y * 100.0 + p.z * 10000.0) as f32);
                }
            }
        }
        v
    }

    #[test]
    fn every_signed_permutation_keeps_each_node_at_its_world_position() {
        let dims = UVec3::new(3, 4, 5);
        let perms = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        for perm in perms {
            for signs in 0..8u32 {
                let axes: [DVec3; 3] = std::array::from_fn(|a| {
                    let sign = if signs & (1 << a) != 0 { -1.0 } else { 1.0 };
                    let step = [0.5, 1.25, 2.0][a];
                    let mut v = DVec3::ZERO;
                    v[perm[a]] = sign * step;
                    v
                });
                let frame = FileFrame {
                    origin: DVec3::new(3.0, -2.0, 7.0),
                    axes,
                };
                let data = world_values(dims, &frame);
                let vol = reorient(dims, data.clone(), &frame).unwrap();
                assert!(vol.frame.is_axis_aligned());
                let aligned = FileFrame::aligned(vol.frame.origin, vol.frame.spacing);
                assert_eq!(
                    vol.data,
                    world_values(vol.dims, &aligned),
                    "perm {perm:?} signs {signs:#b}"
                );
                assert!(vol.frame.spacing.min_element() > 0.0);
                let mut sorted = vol.data.clone();
                let mut input = data;
                sorted.sort_by(f32::total_cmp);
                input.sort_by(f32::total_cmp);
                assert_eq!(sorted, input, "a permutation of the samples");
            }
        }
    }

    #[test]
    fn writers_decimal_noise_is_ignored_and_nothing_more() {
        assert_eq!(along(DVec3::new(2.0, 1e-12, 0.0)), Some((0, 2.0)));
        assert_eq!(along(DVec3::new(0.0, -1.0, 1e-9)), Some((1, -1.0)));
        assert_eq!(along(DVec3::new(2.0, 1e-3, 0.0)), None);
        assert_eq!(along(DVec3::ZERO), None);
        assert_eq!(along(DVec3::new(0.0, 0.0, f64::NAN)), None);
    }

    #[test]
    fn rotated_and_sheared_frames_keep_their_matrix_and_samples() {
        let dims = UVec3::new(2, 3, 4);
        let d = |x, y, z| DVec3::new(x, y, z);
        for axes in [
            [d(0.6, 0.8, 0.0), d(-0.8, 0.6, 0.0), d(0.0, 0.0, 1.5)],
            [d(1.0, 0.0, 0.0), d(0.3, 1.0, 0.0), d(0.0, 0.0, 1.0)],
        ] {
            let frame = FileFrame {
                origin: d(1.0, 2.0, 3.0),
                axes,
            };
            let data: Vec<f32> = (0..24).map(|v| v as f32).collect();
            let vol = reorient(dims, data.clone(), &frame).unwrap();
            assert_eq!((vol.dims, &vol.data), (dims, &data), "{axes:?}");
            assert!(!vol.frame.is_axis_aligned());
            let node = d(1.0, 2.0, 3.0);
            let world = frame.origin + axes[0] + axes[1] * 2.0 + axes[2] * 3.0;
            assert!((vol.frame.point_to_world(node) - world).length() < 1e-12);
            assert!((vol.frame.point_to_grid(world) - node).length() < 1e-12);
        }
    }

    #[test]
    fn degenerate_frames_are_refused() {
        let dims = UVec3::new(2, 2, 2);
        let d = |x, y, z| DVec3::new(x, y, z);
        for axes in [
            [d(1.0, 0.0, 0.0), d(0.0, 1.0, 0.0), d(0.0, 0.0, 0.0)],
            [d(1.0, 0.0, 0.0), d(2.0, 0.0, 0.0), d(0.0, 0.0, 1.0)],
            [d(1.0, 1.0, 0.0), d(1.0, -1.0, 0.0), d(2.0, 0.0, 0.0)],
            [d(f64::NAN, 0.0, 0.0), d(0.0, 1.0, 0.0), d(0.0, 0.0, 1.0)],
        ] {
            let frame = FileFrame {
                origin: DVec3::ZERO,
                axes,
            };
            let e = reorient(dims, vec![0.0; 8], &frame).unwrap_err();
            assert!(e.contains("span no volume"), "{axes:?}: {e}");
            assert!(check(&frame).is_err());
        }
    }
}
