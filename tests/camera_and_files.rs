//! Camera rays against the SPEC 3 formula, written out independently here, the pixels a box
//! can be seen in, and PFM files round-tripping through the writer and reader.

use glam::DVec3;
use isocast::ray::Camera;
use isocast::scene::CameraSpec;

#[test]
fn camera_rays_follow_the_spec_formula() {
    let spec = CameraSpec {
        eye: DVec3::new(100.0, 80.0, 120.0),
        target: DVec3::new(32.0, 30.0, 28.0),
        up: DVec3::new(0.1, 1.0, 0.0),
        fov_y: 37.0,
    };
    let (w, h) = (64u32, 40u32);
    let cam = Camera::new(&spec, w, h);
    let forward = (spec.target - spec.eye).normalize();
    let right = forward.cross(spec.up).normalize();
    let true_up = right.cross(forward);
    let t = (spec.fov_y.to_radians() / 2.0).tan();
    for row in [0, 1, 19, 39] {
        for col in [0, 7, 32, 63] {
            let x = (2.0 * (col as f64 + 0.5) / w as f64 - 1.0) * t * (w as f64 / h as f64);
            let y = (1.0 - 2.0 * (row as f64 + 0.5) / h as f64) * t;
            let want = (forward + x * right + y * true_up).normalize();
            let ray = cam.ray(col, row);
            assert_eq!(ray.origin, spec.eye);
            assert!((ray.dir - want).length() < 1e-12, "pixel {col},{row}");
        }
    }
    // Row 0 is the top: its rays point more along true_up than the bottom row's.
    assert!(cam.ray(10, 0).dir.dot(true_up) > cam.ray(10, 39).dir.dot(true_up));
}

/// Whether the line `origin + t·dir`, `t >= 0`, meets the box `[lo, hi]` (f64 slabs).
fn meets_box(origin: DVec3, dir: DVec3, lo: DVec3, hi: DVec3) -> bool {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if dir[a] == 0.0 {
            if origin[a] < lo[a] || origin[a] > hi[a] {
                return false;
            }
            continue;
        }
        let (ta, tb) = ((lo[a] - origin[a]) / dir[a], (hi[a] - origin[a]) / dir[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    t0 <= t1
}

#[test]
fn box_pixels_hold_every_pixel_that_sees_the_box() {
    // Seeded boxes and cameras: every pixel outside the rectangle misses the box, the
    // rectangle is not much more than the pixels that see it, and a box reaching behind the
    // eye takes the whole image.
    let mut seed = 0x2545_f491_u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (w, h) = (48u32, 32u32);
    let (mut culled, mut whole) = (0, 0);
    for case in 0..200 {
        let lo = DVec3::new(rnd(), rnd(), rnd()) * 40.0;
        let hi = lo + DVec3::new(rnd(), rnd(), rnd()) * 20.0 + 0.1;
        let spec = CameraSpec {
            eye: DVec3::new(rnd(), rnd(), rnd()) * 120.0 - 30.0,
            target: DVec3::new(rnd(), rnd(), rnd()) * 60.0,
            up: DVec3::Y,
            fov_y: 10.0 + rnd() * 80.0,
        };
        let cam = Camera::new(&spec, w, h);
        let r = cam.box_pixels(lo, hi);
        assert!(r.x1 <= w && r.y1 <= h, "case {case}: {r:?}");
        for row in 0..h {
            for col in 0..w {
                let ray = cam.ray(col, row);
                let hit = meets_box(ray.origin, ray.dir, lo, hi);
                let kept = r.meets(col, col + 1, row, row + 1);
                assert!(
                    kept || !hit,
                    "case {case}: pixel {col},{row} sees the box, {r:?}"
                );
            }
        }
        if (r.x0, r.x1, r.y0, r.y1) == (0, w, 0, h) {
            whole += 1;
        } else {
            culled += 1;
        }
    }
    assert!(culled > 50 && whole > 5, "culled {culled}, whole {whole}");
    // Head on, the box's outline is the rectangle of its near face, so the pixels kept are
    // those that see it, two pixels out (three where the outline falls between centres).
    let cam = Camera::new(
        &CameraSpec {
            eye: DVec3::new(20.0, 20.0, 100.0),
            target: DVec3::new(20.0, 20.0, 0.0),
            up: DVec3::Y,
            fov_y: 30.0,
        },
        w,
        h,
    );
    let (lo, hi) = (DVec3::new(14.0, 16.0, 0.0), DVec3::new(27.0, 23.0, 10.0));
    let r = cam.box_pixels(lo, hi);
    let mut sees = (u32::MAX, 0, u32::MAX, 0);
    for row in 0..h {
        for col in 0..w {
            let ray = cam.ray(col, row);
            if meets_box(ray.origin, ray.dir, lo, hi) {
                sees = (
                    sees.0.min(col),
                    sees.1.max(col + 1),
                    sees.2.min(row),
                    sees.3.max(row + 1),
                );
            }
        }
    }
    let near = |a: u32, b: u32| (2..=3).contains(&a.abs_diff(b));
    assert!(
        sees.0 > 3 && sees.1 + 3 < w && sees.2 > 3 && sees.3 + 3 < h,
        "{sees:?}"
    );
    assert!(
        near(r.x0, sees.0) && near(r.x1, sees.1) && near(r.y0, sees.2) && near(r.y1, sees.3),
        "{r:?} around the pixels {sees:?}"
    );
    // The eye inside the box, and a box that is not finite (no cells: nothing to see).
    let cam = Camera::new(
        &CameraSpec {
            eye: DVec3::splat(5.0),
            target: DVec3::ZERO,
            up: DVec3::Y,
            fov_y: 40.0,
        },
        w,
        h,
    );
    let r = cam.box_pixels(DVec3::ZERO, DVec3::splat(10.0));
    assert_eq!((r.x0, r.x1, r.y0, r.y1), (0, w, 0, h));
    let r = cam.box_pixels(DVec3::INFINITY, DVec3::INFINITY);
    assert!(!r.meets(0, w, 0, h));
}

#[test]
fn pfm_round_trips() {
    let dir = std::env::temp_dir().join(format!("isocast-pfm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h) = (5u32, 3u32);
    let one: Vec<f32> = (0..w * h)
        .map(|i| {
            if i % 4 == 0 {
                f32::INFINITY
            } else {
                i as f32 * 0.5 - 2.0
            }
        })
        .collect();
    let three: Vec<f32> = (0..w * h * 3).map(|i| (i as f32).sin()).collect();
    let p1 = dir.join("d.pfm");
    let p3 = dir.join("n.pfm");
    isocast::image::write_pfm(&p1, w, h, 1, &one).unwrap();
    isocast::image::write_pfm(&p3, w, h, 3, &three).unwrap();
    assert_eq!(
        isocast::image::read_pfm(&p1).unwrap(),
        (w, h, 1, one.clone())
    );
    assert_eq!(isocast::image::read_pfm(&p3).unwrap(), (w, h, 3, three));
    // The header is the SPEC's, and rows are stored bottom to top.
    let bytes = std::fs::read(&p1).unwrap();
    assert!(bytes.starts_with(b"Pf\n5 3\n-1.0\n"));
    let first = f32::from_le_bytes(bytes[12..16].try_into().unwrap());
    assert_eq!(first, one[(h as usize - 1) * w as usize]);
    std::fs::remove_dir_all(&dir).unwrap();
}
