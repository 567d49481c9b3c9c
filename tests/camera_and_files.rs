//! Camera rays against the SPEC 3 formula, written out independently here, and PFM files
//! round-tripping through the writer and reader.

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
