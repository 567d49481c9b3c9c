//! The data scenes (`dragon`, `dragon-vdb`, `bunny`, `skull`, `engine`): each loads from the data directory,
//! builds and renders from its own camera with a plausible picture (skipped with a printed
//! reason when the data is absent: `ISOCAST_DATA`, default `../shared/data`); a missing file
//! is exit status 2 with a message that names it, where it was looked for and the fetch script.

mod support;

use std::process::Command;

use isocast::scene::{BUILTIN, DATA_SCENES, LoadLimits, Scene, data};
use support::{build, camera_for, data_dir, has_data, options, render, tmp};

#[test]
fn data_scenes_do_not_shadow_the_built_ins() {
    assert_eq!(BUILTIN.len(), 6);
    let names: Vec<_> = DATA_SCENES.iter().map(|d| d.name).collect();
    assert_eq!(names, ["dragon", "dragon-vdb", "bunny", "skull", "engine"]);
    for d in DATA_SCENES {
        assert!(BUILTIN.iter().all(|b| b.name != d.name), "{}", d.name);
        assert!(d.toml.contains(d.file), "{} reads {}", d.name, d.file);
    }
}

#[test]
fn every_data_scene_renders_a_plausible_picture() {
    // (scene, smallest and largest fraction of the frame the object covers)
    let expect = [
        ("dragon", 0.15, 0.6),
        // Close up, as the peers' comparison sees it.
        ("dragon-vdb", 0.3, 0.8),
        ("bunny", 0.2, 0.65),
        ("skull", 0.15, 0.6),
        ("engine", 0.1, 0.6),
    ];
    for (name, lo, hi) in expect {
        let d = data::find(name).unwrap();
        if !has_data(d.file) {
            continue;
        }
        let scene = Scene::load_data(d, &data_dir(), &LoadLimits::default()).unwrap();
        assert!(scene.camera.is_some() && !scene.lights.is_empty(), "{name}");
        let iso = build(&scene);
        let (w, h) = (96, 96);
        let camera = camera_for(&scene, None, w, h);
        let frame = render(&iso, &scene, &camera, &options(w, h, "packet"));
        let n = (w * h) as usize;
        let covered = frame.hits as f64 / n as f64;
        assert!(
            (lo..=hi).contains(&covered),
            "{name}: the object covers {covered:.3} of the frame, expected {lo} to {hi}"
        );
        // The camera looks at the object: the hits' centroid is near the middle of the frame.
        let (mut cx, mut cy, mut facing) = (0.0, 0.0, 0usize);
        for row in 0..h {
            for col in 0..w {
                let i = (row * w + col) as usize;
                if frame.depth[i].is_finite() {
                    cx += col as f64 + 0.5;
                    cy += row as f64 + 0.5;
                    let ray = camera.ray(col, row);
                    let nrm = glam::DVec3::from_array(frame.normals[i].map(|x| x as f64));
                    facing += (nrm.dot(ray.dir) < 0.0) as usize;
                }
            }
        }
        let hits = frame.hits as f64;
        let (cx, cy) = (cx / hits / w as f64, cy / hits / h as f64);
        assert!(
            (cx - 0.5).abs() < 0.15 && (cy - 0.5).abs() < 0.15,
            "{name}: the object's centroid is at ({cx:.2}, {cy:.2}) of the frame"
        );
        // Inside and outside the right way round: seen surfaces face the eye.
        assert!(
            facing as f64 > 0.97 * hits,
            "{name}: only {facing} of {hits} seen normals face the eye"
        );
    }
}

#[test]
fn a_data_scene_renders_from_the_command_line() {
    if !has_data("skull.inr") {
        return;
    }
    let d = tmp("data-cli");
    let data = data_dir().canonicalize().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_isocast"))
        .args(["render", "skull", "--width", "48", "--height", "48"])
        .args(["--out", "skull.png", "--stats"])
        .env("ISOCAST_DATA", &data)
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("\"scene\":\"skull\""));
    assert!(d.join("skull.png").is_file());

    let o = Command::new(env!("CARGO_BIN_EXE_isocast"))
        .arg("scenes")
        .env("ISOCAST_DATA", &data)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let skull = out.lines().find(|l| l.starts_with("skull ")).unwrap();
    assert!(
        skull.contains(&format!("[data: skull.inr, found in {}]", data.display())),
        "{skull}"
    );
}

#[test]
fn a_missing_data_file_is_status_2_naming_it_and_the_fetch_script() {
    let d = tmp("data-missing");
    let empty = d.join("no-data-here");
    std::fs::create_dir_all(&empty).unwrap();
    for d_scene in DATA_SCENES {
        let o = Command::new(env!("CARGO_BIN_EXE_isocast"))
            .args(["render", d_scene.name, "--out", "x.png"])
            .env("ISOCAST_DATA", &empty)
            .current_dir(&d)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", d_scene.name);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        for part in [
            d_scene.file,
            &empty.display().to_string(),
            "scripts/fetch-data.sh",
        ] {
            assert!(err.contains(part), "{}: '{err}' lacks {part}", d_scene.name);
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(!d.join("x.png").exists());
    }

    let o = Command::new(env!("CARGO_BIN_EXE_isocast"))
        .arg("scenes")
        .env("ISOCAST_DATA", &empty)
        .output()
        .unwrap();
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.lines().count(), BUILTIN.len() + DATA_SCENES.len());
    for d_scene in DATA_SCENES {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("{} ", d_scene.name)))
            .unwrap();
        assert!(
            line.contains("[data: ") && line.contains("not found"),
            "{line}"
        );
    }
}
