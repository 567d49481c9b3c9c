//! The hot kernels, each scalar twin against its 8-lane version on the same seeded input:
//! trilinear interpolation of 8 points, a 4-field CSG program on 8 lanes, sampling one cell for
//! 8 rays (bisection and the exact search); and the build stages, the cells and each registered
//! structure over them, per built-in scene.

mod support;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use isocast::accel::{ACCELS, AccelOptions};
use isocast::cells::CellGrid;
use isocast::csg::lanes::run8;
use isocast::csg::{Op, run_value};
use isocast::ray::RayPacket;
use isocast::sample::corners::Corners8;
use isocast::sample::lanes::interpolate8;
use isocast::sample::packet::first_hit_x8;
use isocast::sample::{CellSampler, Refine, SampleSettings};
use isocast::scene::BUILTIN;
use isocast::simd::{F8, LANES};
use isocast::trilinear::interpolate;
use support::Rng;

/// Interpolation at eight seeded points: eight scalar calls against one 8-lane call.
fn trilinear(c: &mut Criterion) {
    let mut rng = Rng::new(1);
    let corners: [[f32; 8]; LANES] =
        std::array::from_fn(|_| std::array::from_fn(|_| rng.range_f32(-20.0, 20.0)));
    let fracs: [Vec3; LANES] = std::array::from_fn(|_| Vec3::new(rng.f32(), rng.f32(), rng.f32()));
    let c8: [F8; 8] = std::array::from_fn(|k| F8::from(corners.map(|c| c[k])));
    let f8: [F8; 3] = std::array::from_fn(|a| F8::from(fracs.map(|f| f[a])));
    let mut group = c.benchmark_group("trilinear");
    group.bench_function("scalar", |b| {
        b.iter(|| {
            let (c, f) = black_box((&corners, &fracs));
            std::array::from_fn::<f32, LANES, _>(|l| interpolate(&c[l], f[l]))
        })
    });
    group.bench_function("x8", |b| {
        b.iter(|| interpolate8(black_box(&c8), black_box(f8)))
    });
    group.finish();
}

/// The default scene's own program, `ball - (cx | cy | cz)`, over all four fields.
fn csg(c: &mut Criterion) {
    let scene = support::scene("sphere-minus-cylinders");
    let mut slots = vec![];
    scene.csg.fields(&mut slots);
    assert_eq!(slots.len(), 4, "the program reads four fields");
    let mut prog: Vec<Op> = vec![];
    scene.csg.compile(&slots, &mut prog);
    let mut rng = Rng::new(2);
    let vals: [[f32; 4]; LANES] =
        std::array::from_fn(|_| std::array::from_fn(|_| rng.range_f32(-10.0, 10.0)));
    let vals8: [F8; 4] = std::array::from_fn(|s| F8::from(vals.map(|v| v[s])));
    let mut group = c.benchmark_group("csg");
    group.bench_function("run_value", |b| {
        b.iter(|| {
            let (p, v) = black_box((&prog, &vals));
            std::array::from_fn::<f32, LANES, _>(|l| run_value(p, &v[l]))
        })
    });
    group.bench_function("run8", |b| {
        b.iter(|| run8(black_box(&prog), black_box(&vals8)))
    });
    group.finish();
}

/// Eight rays through the default scene's busiest cell, scalar and on lanes, with bisection
/// after 10 fixed samples and with the exact search.
fn cell_sample(c: &mut Criterion) {
    let scene = support::scene("sphere-minus-cylinders");
    let iso = support::isosurface(&scene, &isocast::accel::kd::INFO);
    let fx = support::busiest_cell_rays(&iso, 3);
    let rays8 = RayPacket::new(&fx.rays);
    let (a, b) = (F8::from(fx.a), F8::from(fx.b));
    let mut group = c.benchmark_group("cell-sample");
    for refine in [Refine::Bisect, Refine::Exact] {
        let settings = SampleSettings::new(10, refine);
        group.bench_function(format!("scalar/{}", refine.name()), |bench| {
            bench.iter(|| {
                let smp = CellSampler::new(&iso.cells, fx.cell);
                std::array::from_fn::<_, LANES, _>(|l| {
                    (fx.want & (1 << l) != 0)
                        .then(|| smp.first_hit(black_box(&fx.rays[l]), fx.a[l], fx.b[l], &settings))
                        .flatten()
                })
            })
        });
        let mut room = Corners8::default();
        group.bench_function(format!("x8/{}", refine.name()), |bench| {
            bench.iter(|| {
                first_hit_x8(
                    &iso.cells,
                    fx.cell,
                    black_box(&rays8),
                    a,
                    b,
                    fx.want,
                    &settings,
                    &mut room,
                )
            })
        });
    }
    group.finish();
}

/// Cells (sampling every field, on rayon's pool) and each structure over them, per built-in scene.
fn build(c: &mut Criterion) {
    let mut group = c.benchmark_group("build");
    group.sample_size(20);
    for s in BUILTIN {
        let scene = support::scene(s.name);
        let cells = CellGrid::build(&scene);
        group.bench_function(format!("cells/{}", s.name), |b| {
            b.iter(|| CellGrid::build(black_box(&scene)))
        });
        // Every registered structure, by its registry entry.
        for a in ACCELS {
            group.bench_function(format!("{}/{}", a.name, s.name), |b| {
                b.iter(|| {
                    (a.build)(black_box(&cells), &AccelOptions::default())
                        .expect("built-in structures build")
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, trilinear, csg, cell_sample, build);
criterion_main!(benches);
