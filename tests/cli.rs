//! The command line through the real binary: every SPEC command and option, the output files,
//! `--stats`, and bad input, which must exit with status 2 and one message, never a panic.

mod support;

use std::path::Path;
use std::process::Output;

use support::{isocast, stderr, tmp};

/// Runs the binary in `dir` with `args` split at white space; it must succeed.
fn run_ok(dir: &Path, args: &str) -> Output {
    let o = isocast(&args.split_whitespace().collect::<Vec<_>>(), dir);
    assert!(o.status.success(), "{args}: {}", stderr(&o));
    o
}

/// What a successful run prints.
fn stdout_of(dir: &Path, args: &str) -> String {
    String::from_utf8(run_ok(dir, args).stdout).unwrap()
}

/// Status 2, a message that mentions each of `words`, and no panic.
fn refused(o: &Output, words: &[&str]) {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected status 2, got {:?}: {err}",
        o.status
    );
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "a panic: {err}"
    );
    for w in words {
        assert!(err.contains(w), "the message should mention '{w}': {err}");
    }
}

#[test]
fn render_writes_the_three_files_and_stats() {
    let d = tmp("render");
    let line = stdout_of(
        &d,
        "render box-minus-sphere --width 48 --height 32 --out a.png --depth d.pfm \
         --normals n.pfm --stats --threads 1",
    );
    assert_eq!(line.lines().count(), 1, "one JSON line: {line}");
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    for key in [
        "width",
        "height",
        "rays",
        "hits",
        "fields",
        "cells",
        "accel",
        "cell_bytes",
        "accel_bytes",
        "memory_bytes",
        "tree_nodes",
        "tree_depth",
        "leaf_cells",
        "load_ms",
        "build_ms",
        "render_ms",
        "write_ms",
        "mrays_per_s",
        "threads",
        "traversal",
        "refine",
        "samples",
        "normals",
    ] {
        assert!(v.get(key).is_some(), "--stats lacks {key}: {line}");
    }
    assert_eq!(v["rays"], 48 * 32);
    assert_eq!(v["fields"], 2);
    assert_eq!(v["threads"], 1);
    // The defaults: the SAH kd-tree walked by packets.
    assert_eq!(
        (&v["accel"], &v["traversal"]),
        (&"kd-sah".into(), &"packet".into())
    );
    let bytes = |k: &str| v[k].as_u64().unwrap();
    assert_eq!(
        bytes("memory_bytes"),
        bytes("cell_bytes") + bytes("accel_bytes")
    );
    assert!(bytes("cell_bytes") > 0 && bytes("accel_bytes") > 0);
    assert!(v["tree_nodes"].as_u64().unwrap() > 1 && v["leaf_cells"] == 4);
    let hits = v["hits"].as_u64().unwrap();
    assert!(hits > 0 && hits < 48 * 32);
    let png = std::fs::read(d.join("a.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    let (w, h, c, depth) = isocast::image::read_pfm(&d.join("d.pfm")).unwrap();
    assert_eq!((w, h, c), (48, 32, 1));
    assert_eq!(depth.iter().filter(|x| x.is_finite()).count() as u64, hits);
    let (_, _, c, normals) = isocast::image::read_pfm(&d.join("n.pfm")).unwrap();
    assert_eq!(c, 3);
    for (px, n) in depth.iter().zip(normals.chunks(3)) {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if px.is_finite() {
            assert!((len - 1.0).abs() < 1e-4, "unit normals on hits");
        } else {
            assert_eq!(len, 0.0, "zero normals on misses");
        }
    }
}

#[test]
fn render_writes_each_packets_time_over_its_pixels() {
    let d = tmp("time-map");
    run_ok(
        &d,
        "render box-minus-sphere --width 48 --height 32 --fov 20 --depth d.pfm \
         --time-map t.pfm --threads 1",
    );
    let (_, _, _, depth) = isocast::image::read_pfm(&d.join("d.pfm")).unwrap();
    let (w, h, c, time) = isocast::image::read_pfm(&d.join("t.pfm")).unwrap();
    assert_eq!((w, h, c), (48, 32, 1));
    // One time per 4×2 packet, over all of its pixels.
    for by in (0..32).step_by(2) {
        for bx in (0..48).step_by(4) {
            let t = time[by * 48 + bx];
            for (x, y) in (0..8).map(|l| (bx + l % 4, by + l / 4)) {
                assert_eq!(
                    time[y * 48 + x],
                    t,
                    "pixel ({x}, {y}) of packet ({bx}, {by})"
                );
            }
        }
    }
    // Every hit took time; a pixel without a ray (0) is one that cannot see a cell.
    assert!(time.iter().all(|t| t.is_finite() && *t >= 0.0));
    for (t, z) in time.iter().zip(&depth) {
        if z.is_finite() {
            assert!(*t > 0.0, "a hit with no time");
        }
    }
    let unseen = time.iter().filter(|t| **t == 0.0).count();
    assert!(
        unseen > 0 && unseen < 48 * 32,
        "{unseen} pixels without a ray"
    );
    assert!(
        time.iter()
            .zip(&depth)
            .all(|(t, z)| *t > 0.0 || z.is_infinite())
    );
}

#[test]
fn render_without_a_scene_draws_the_default_to_isocast_png() {
    let d = tmp("default");
    run_ok(&d, "render --width 32 --height 24");
    assert!(d.join("isocast.png").exists());
}

#[test]
fn every_render_option_is_accepted() {
    let d = tmp("options");
    std::fs::write(
        d.join("one.toml"),
        "[grid]\ndims = [32, 32, 32]\n[fields]\nball = { sphere = { center = [16, 16, 16], radius = 9 } }\n",
    )
    .unwrap();
    let out = stdout_of(
        &d,
        "render one.toml --width 40 --height 30 --eye 60,50,70 --target 16,16,16 --up 0,1,0 \
         --fov 35 --iso -2 --cell 3 --traversal linear --leaf-cells 2 --samples 6 \
         --refine bisect --normal-method central --threads 2 --shadows --shade depth --stats",
    );
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    // The old name `linear` is the structure `linear` walked one ray at a time; leaves mean
    // nothing to it.
    assert_eq!(v["traversal"], "single");
    assert_eq!(v["accel"], "linear");
    assert_eq!(v["refine"], "bisect");
    assert_eq!(v["normals"], "central");
    assert_eq!(v["samples"], 6);
    assert_eq!(v["leaf_cells"], 0);
    assert_eq!(v["tree_nodes"], 0);
    for r in ["none", "secant"] {
        run_ok(
            &d,
            &format!("render one.toml --width 8 --height 8 --refine {r}"),
        );
    }
}

#[test]
fn listing_commands_work() {
    let d = tmp("lists");
    let s = stdout_of(&d, "scenes");
    for name in [
        "sphere",
        "box-minus-sphere",
        "drilled-blocks",
        "sphere-minus-cylinders",
        "diagonal",
        "thin-sheet",
    ] {
        assert!(
            s.lines().any(|l| l.split_whitespace().next() == Some(name)),
            "scenes lists {name}"
        );
    }
    let s = stdout_of(&d, "variants");
    // One line per choice: KIND NAME DESCRIPTION.
    let pairs: Vec<(&str, &str)> = s
        .lines()
        .map(|l| {
            let mut w = l.split_whitespace();
            let (kind, name) = (w.next().unwrap(), w.next().unwrap());
            assert!(w.next().is_some(), "a description on {l}");
            (kind, name)
        })
        .collect();
    for p in &pairs {
        assert!(
            ["accel", "traversal", "refine", "normal-method"].contains(&p.0),
            "{p:?}"
        );
    }
    for want in [
        ("accel", "kd"),
        ("accel", "linear"),
        ("traversal", "single"),
        ("traversal", "packet"),
        ("traversal", "hybrid"),
        ("refine", "exact"),
        ("normal-method", "gradient"),
        ("normal-method", "smooth"),
    ] {
        assert!(pairs.contains(&want), "variants lists {want:?}: {s}");
    }
    for want in [
        "refine",
        "bisect",
        "secant",
        "none",
        "normal-method",
        "gradient",
        "central",
        "neubauer",
        "adaptive",
        "exact",
        "central-cell",
    ] {
        assert!(s.contains(want), "variants lists {want}");
    }
    let s = stdout_of(&d, "info drilled-blocks");
    assert!(
        s.contains("cells") && s.contains("accel        kd-sah:") && s.contains("memory"),
        "{s}"
    );
    let s = stdout_of(&d, "info drilled-blocks --accel linear");
    assert!(s.contains("--leaf-cells means nothing"), "{s}");
}

/// The names of the first version are the pairs they name, image for image; every structure
/// runs with `single` and `packet`; a pair an old name rules out is refused.
#[test]
fn accel_and_traversal_names() {
    let d = tmp("accel");
    let png = |args: &[&str], out: &str| {
        let mut all = vec![
            "render",
            "box-minus-sphere",
            "--width",
            "40",
            "--height",
            "24",
        ];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", out]);
        let o = isocast(&all, &d);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        std::fs::read(d.join(out)).unwrap()
    };
    for (old, accel, mode) in [
        ("kd", "kd", "single"),
        ("kd-packet", "kd", "packet"),
        ("kd-hybrid", "kd", "hybrid"),
        ("linear", "linear", "single"),
    ] {
        let a = png(&["--traversal", old], "old.png");
        let b = png(&["--accel", accel, "--traversal", mode], "new.png");
        assert_eq!(a, b, "{old} is --accel {accel} --traversal {mode}");
        // Naming the structure the old name gives is allowed too.
        png(&["--accel", accel, "--traversal", old], "same.png");
    }
    png(&["--accel", "linear", "--traversal", "packet"], "lp.png");
    png(&["--accel", "linear", "--traversal", "hybrid"], "lh.png");
    for (args, want) in [
        (
            &["--accel", "linear", "--traversal", "kd-packet"][..],
            "kd-packet",
        ),
        (&["--accel", "octree"][..], "octree"),
    ] {
        let mut all = vec!["render", "sphere", "--width", "8", "--height", "8"];
        all.extend_from_slice(args);
        let o = isocast(&all, &d);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains(want) && e.lines().count() == 1, "{e}");
    }
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let d = tmp("bad");
    let w = |name: &str, text: &str| std::fs::write(d.join(name), text).unwrap();
    w("broken.toml", "[grid\ndims = [8, 8, 8]\n");
    w(
        "unknown_prim.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { blob = { r = 1 } }\n",
    );
    w(
        "unknown_key.toml",
        "[grid]\ndims = [8, 8, 8]\ncolour = 3\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n",
    );
    w(
        "bad_csg.toml",
        "csg = \"a | nope\"\n[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n",
    );
    w(
        "no_grid.toml",
        "[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n",
    );
    w(
        "neg_radius.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = -2 } }\n",
    );
    w(
        "two_sources.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 }, plane = { point = [0, 0, 0], normal = [1, 0, 0] } }\n",
    );
    w(
        "bad_camera.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n[camera]\neye = [4, 4, 4]\ntarget = [4, 4, 4]\n",
    );
    w(
        "missing_raw.toml",
        "[fields]\nv = { file = \"nothere.raw\", dims = [4, 4, 4], type = \"u8\" }\n",
    );
    w("short.raw", "abc");
    w(
        "short_raw.toml",
        "[fields]\nv = { file = \"short.raw\", dims = [4, 4, 4], type = \"u8\" }\n",
    );
    w(
        "huge_raw.toml",
        "[fields]\nv = { file = \"short.raw\", dims = [65536, 65536, 65536], type = \"f32\" }\n",
    );
    w(
        "bad_type.toml",
        "[fields]\nv = { file = \"short.raw\", dims = [4, 4, 4], type = \"f16\" }\n",
    );
    w(
        "zero_dims.toml",
        "[grid]\ndims = [0, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n",
    );
    w(
        "bad_spacing.toml",
        "[grid]\ndims = [8, 8, 8]\nspacing = [1, 0, 1]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n",
    );
    // Values of the wrong type or word: the message names the key, as the scene spells it.
    w(
        "wrong_type.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = \"two\" } }\n",
    );
    w(
        "bad_inside.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 }, inside = \"sideways\" }\n",
    );
    w(
        "bad_light.toml",
        "[grid]\ndims = [8, 8, 8]\n[fields]\na = { sphere = { center = [4, 4, 4], radius = 2 } }\n[[light]]\nposition = [1, 2, 3]\n[[light]]\nposition = \"up\"\n",
    );
    std::fs::create_dir_all(d.join("adir.toml")).unwrap();

    let cases: &[(&[&str], &[&str])] = &[
        (&["render", "broken.toml"], &["broken.toml", ":1"]),
        (
            &["render", "unknown_prim.toml"],
            &["unknown_prim.toml", "blob"],
        ),
        (
            &["render", "unknown_key.toml"],
            &["unknown_key.toml", "grid.colour"],
        ),
        (&["render", "bad_csg.toml"], &["bad_csg.toml", ":1", "nope"]),
        (&["render", "no_grid.toml"], &["no_grid.toml", "grid"]),
        (
            &["render", "neg_radius.toml"],
            &["neg_radius.toml", ":4", "radius"],
        ),
        (
            &["render", "two_sources.toml"],
            &["two_sources.toml", "exactly one"],
        ),
        (
            &["render", "bad_camera.toml"],
            &["bad_camera.toml", "camera"],
        ),
        (
            &["render", "missing_raw.toml"],
            &["missing_raw.toml", "nothere.raw"],
        ),
        (&["render", "short_raw.toml"], &["short_raw.toml", "bytes"]),
        (&["render", "huge_raw.toml"], &["huge_raw.toml", "memory"]),
        (
            &["render", "bad_type.toml"],
            &["bad_type.toml", "fields.v.type", "f16"],
        ),
        (
            &["render", "wrong_type.toml"],
            &["wrong_type.toml", ":4", "fields.a.sphere.radius", "\"two\""],
        ),
        (
            &["render", "bad_inside.toml"],
            &[
                "bad_inside.toml",
                ":4",
                "fields.a.inside",
                "sideways",
                "above",
            ],
        ),
        (
            &["render", "bad_light.toml"],
            &["bad_light.toml", ":8", "light.position"],
        ),
        (&["render", "zero_dims.toml"], &["zero_dims.toml", "dims"]),
        (
            &["render", "bad_spacing.toml"],
            &["bad_spacing.toml", "spacing"],
        ),
        (&["render", "nothere.toml"], &["nothere.toml"]),
        (&["render", "adir.toml"], &["adir.toml", "directory"]),
        (&["render", "no-such-scene"], &["no-such-scene"]),
        (&["info", "broken.toml"], &["broken.toml"]),
        (&["render", "sphere", "--traversal", "warp"], &["warp"]),
        (&["render", "sphere", "--refine", "magic"], &["magic"]),
        (
            &["render", "sphere", "--normal-method", "guess"],
            &["guess"],
        ),
        (&["render", "sphere", "--width", "0"], &["width"]),
        (&["render", "sphere", "--width", "-3"], &["-3"]),
        (&["render", "sphere", "--samples", "1"], &["samples"]),
        (&["render", "sphere", "--threads", "0"], &["threads"]),
        (&["render", "sphere", "--leaf-cells", "0"], &["leaf-cells"]),
        (&["render", "sphere", "--cell", "0"], &["cell"]),
        (&["render", "sphere", "--eye", "1,2"], &["X,Y,Z"]),
        (
            &[
                "render", "sphere", "--eye", "32,32,32", "--target", "32,32,32",
            ],
            &["camera"],
        ),
        (&["render", "sphere", "--fov", "200"], &["fov"]),
        (&["render", "box-minus-sphere", "--iso", "1"], &["--iso"]),
        (
            &["render", "sphere", "--out", "no/such/dir/x.png"],
            &["x.png"],
        ),
        (&["render", "sphere", "--bogus"], &["--bogus"]),
        (&["frobnicate"], &["frobnicate"]),
    ];
    for (args, words) in cases {
        refused(&isocast(args, &d), words);
    }
}

#[test]
fn accuracy_writes_the_table_the_chart_and_the_rows() {
    let d = tmp("accuracy");
    for chart in ["chart.png", "chart.svg"] {
        let table = stdout_of(
            &d,
            &format!(
                "accuracy thin-sheet --refine secant,exact --samples 4,10 --width 24 \
                 --height 16 --repeat 1 --out {chart} --csv rows.csv"
            ),
        );
        assert!(table.contains("exact gradient") && table.contains("secant 4 gradient"));
        let meta = std::fs::metadata(d.join(chart)).expect("the chart is written");
        assert!(meta.len() > 1000, "{chart} is {} bytes", meta.len());
        // secant at 4 and 10 samples, exact once: three rows and a header.
        let csv = std::fs::read_to_string(d.join("rows.csv")).unwrap();
        assert_eq!(csv.lines().count(), 4, "{csv}");
        assert!(csv.lines().next().unwrap().contains("depth_p99"));
    }
    let png = std::fs::read(d.join("chart.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let o = isocast(&["accuracy", "sphere", "--refine", "magic"], &d);
    refused(&o, &["--refine", "magic"]);
}

#[test]
fn bench_sweeps_every_combination_and_writes_the_rows() {
    let d = tmp("bench");
    let table = stdout_of(
        &d,
        "bench sphere box-minus-sphere --traversal kd,packet --threads 1,2 --width 32 \
         --height 24 --repeat 3 --csv rows.csv --json rows.json",
    );
    assert!(table.starts_with("machine: "), "{table}");
    // Two scenes × two variants × two thread counts: eight rows under the header.
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| scene"))
        .collect();
    assert_eq!(rows.len(), 8, "{table}");
    let mut csv = csv::Reader::from_path(d.join("rows.csv")).expect("the CSV is written");
    let header = csv.headers().unwrap().clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{name} in {header:?}"))
    };
    let (scene, traversal, threads, hits) =
        (col("scene"), col("traversal"), col("threads"), col("hits"));
    let (median, min, max, repeat) = (
        col("render_ms"),
        col("render_ms_min"),
        col("render_ms_max"),
        col("repeat"),
    );
    let records: Vec<csv::StringRecord> = csv.records().map(|r| r.unwrap()).collect();
    assert_eq!(records.len(), 8);
    for r in &records {
        let ms = |i: usize| r[i].parse::<f64>().unwrap();
        assert!(
            ms(min) <= ms(median) && ms(median) <= ms(max) && ms(min) > 0.0,
            "{r:?}"
        );
        assert_eq!(&r[repeat], "3");
        // Every variant and thread count sees the same surface.
        let same_scene = records.iter().filter(|o| o[scene] == r[scene]);
        assert!(same_scene.clone().all(|o| o[hits] == r[hits]), "{r:?}");
        // The old name `kd` is the kd-tree walked one ray at a time; `packet` alone walks the
        // default structure.
        let accel = if &r[traversal] == "single" {
            "kd"
        } else {
            "kd-sah"
        };
        assert_eq!(&r[col("accel")], accel, "{r:?}");
        assert!(["single", "packet"].contains(&&r[traversal]) && ["1", "2"].contains(&&r[threads]));
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("rows.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().map(|a| a.len()), Some(8));
    assert!(json["machine"]["cores"].as_u64().unwrap_or(0) >= 1);
    // Each JSON row keeps its timed frames, whose median is the row's time.
    for row in json["rows"].as_array().unwrap() {
        let mut t: Vec<f64> = row["times_ms"]
            .as_array()
            .unwrap_or_else(|| panic!("times_ms in {row}"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(t.len(), 3, "{row}");
        t.sort_by(f64::total_cmp);
        assert_eq!(Some(t[1]), row["render_ms"].as_f64(), "{row}");
        assert_eq!(Some(t[0]), row["render_ms_min"].as_f64(), "{row}");
    }
    for (args, words) in [
        (vec!["bench", "sphere", "--repeat", "0"], vec!["--repeat"]),
        (vec!["bench", "sphere", "--traversal", "nope"], vec!["nope"]),
        (vec!["bench", "sphere", "--threads", "0"], vec!["--threads"]),
    ] {
        refused(&isocast(&args, &d), &words);
    }
    // An output path that cannot be written is refused before the sweep: no table is printed.
    for flag in ["--json", "--csv"] {
        let o = isocast(&["bench", "sphere", flag, "no-such-dir/rows"], &d);
        refused(&o, &["no-such-dir/rows"]);
        assert!(
            o.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
    // So is a render's: no file is written when one of them cannot be.
    for flag in ["--depth", "--normals", "--time-map"] {
        let o = isocast(
            &[
                "render",
                "sphere",
                "--out",
                "img.png",
                flag,
                "no-such-dir/map.pfm",
            ],
            &d,
        );
        refused(&o, &["no-such-dir/map.pfm"]);
        assert!(!d.join("img.png").exists());
    }
}

/// `bench --accel a,b` sweeps structures: a row per structure and mode, the same hits in each.
#[test]
fn bench_sweeps_structures() {
    let d = tmp("bench-accel");
    run_ok(
        &d,
        "bench box-minus-sphere --accel kd,linear --traversal single,packet --threads 1 \
         --width 24 --height 16 --repeat 1 --csv rows.csv",
    );
    let mut csv = csv::Reader::from_path(d.join("rows.csv")).expect("the CSV is written");
    let header = csv.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let rows: Vec<csv::StringRecord> = csv.records().map(|r| r.unwrap()).collect();
    let pairs: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (&r[col("accel")], &r[col("traversal")]))
        .collect();
    assert_eq!(
        pairs,
        [
            ("kd", "single"),
            ("kd", "packet"),
            ("linear", "single"),
            ("linear", "packet")
        ]
    );
    assert!(rows.iter().all(|r| r[col("hits")] == rows[0][col("hits")]));
    // linear has no nodes; the kd-tree's are its reachable ones.
    assert_eq!(&rows[2][col("tree_nodes")], "0");
    assert!(rows[0][col("tree_nodes")].parse::<u64>().unwrap() > 1);
}

/// The AVX2 build on a CPU without it: the start-up check refuses with status 2 and says how
/// to build for that CPU, instead of dying of an illegal instruction. The CPUs are emulated by
/// qemu's user mode (Debian's `qemu-user`), where it is installed; a CPU with the whole
/// x86-64-v3 set runs the binary as usual.
#[test]
fn a_cpu_without_the_builds_instruction_set_is_refused_clearly() {
    let qemu = std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join("qemu-x86_64"))
            .find(|q| q.is_file())
    });
    let Some(qemu) = qemu else {
        eprintln!("skipped: qemu-x86_64 is not installed");
        return;
    };
    if !cfg!(all(target_arch = "x86_64", target_feature = "avx2")) {
        eprintln!("skipped: this build does not use AVX2");
        return;
    }
    let run = |cpu: &str| {
        std::process::Command::new(&qemu)
            .args(["-cpu", cpu, env!("CARGO_BIN_EXE_isocast"), "scenes"])
            .output()
            .expect("qemu runs")
    };
    for cpu in ["Nehalem", "SandyBridge"] {
        let o = run(cpu);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cpu}: {e}");
        assert!(
            e.contains("AVX2") && e.contains("target-cpu=native"),
            "{cpu}: {e}"
        );
        assert!(o.stdout.is_empty(), "{cpu}: nothing ran");
    }
    let o = run("Haswell");
    assert!(o.status.success(), "Haswell: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("sphere"));
}
