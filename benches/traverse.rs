//! Whole-frame primary tracing per structure, traversal mode and built-in scene, one thread, no
//! shading: every 4×2 packet of a 256×256 image through the mode's `trace_packet`, the call
//! the renderer makes per block. Named `traverse/<accel>-<mode>/<scene>/<size>`; throughput is
//! in rays. `linear` tests every stored cell per ray, so it runs only at 64×64.

mod support;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use isocast::accel::{ACCELS, Scratch};
use isocast::sample::SampleSettings;
use isocast::scene::BUILTIN;
use isocast::traverse::TRAVERSALS;

const SIZE: u32 = 256;
const LINEAR_SIZE: u32 = 64;

fn traverse(c: &mut Criterion) {
    let settings = SampleSettings::default();
    let mut group = c.benchmark_group("traverse");
    // A frame takes milliseconds: ten samples in two seconds are enough to rank variants and
    // keep all 24 runs within a few minutes on two cores. Flat sampling (the same iteration
    // count per sample) suits runs this long.
    group
        .sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for b in BUILTIN {
        let scene = support::scene(b.name);
        for (a, v) in ACCELS
            .iter()
            .flat_map(|a| TRAVERSALS.iter().map(move |t| (a, t)))
        {
            let iso = support::isosurface(&scene, a);
            let size = if a.name == "linear" {
                LINEAR_SIZE
            } else {
                SIZE
            };
            let packets = support::primary_packets(&iso, &support::camera(&scene, size));
            group.throughput(Throughput::Elements((size * size) as u64));
            let mut scratch = Scratch::default();
            let name = format!("{}-{}/{}/{size}", a.name, v.name, b.name);
            group.bench_function(name, |bench| {
                bench.iter(|| {
                    let mut hits = 0u32;
                    for p in &packets {
                        let q = iso.query(&settings);
                        let h = (v.trace)(&*iso.accel, q, black_box(p), &mut scratch);
                        hits += h.hit.count_ones();
                    }
                    hits
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, traverse);
criterion_main!(benches);
