//! Speed against accuracy (`isocast accuracy`): every combination of refine method, sample
//! count and normal method, timed with the bench machinery and compared pixel by pixel with
//! the float64 reference (`reference`), which is rendered once per scene.
//!
//! Errors are measured along the ray in voxels (grid units), so that anisotropic spacing is
//! counted fairly: a depth difference `dt` is `|dt| * |dir / spacing|` voxels. Depth and normal
//! errors are taken over pixels where both hit; misses and false hits are fractions of the
//! reference's hits and misses.

use glam::DVec3;
use serde::Serialize;

use crate::accel::{AccelInfo, AccelOptions};
use crate::bench::{time_render, view};
use crate::error::{Error, Result};
use crate::field::Frame as GridFrame;
use crate::ray::Camera;
use crate::reference::{self, RefFrame};
use crate::render::{Frame, RenderOptions, Renderer};
use crate::sample::{Refine, SampleSettings};
use crate::scene::LoadLimits;
use crate::shade::NormalMethod;
use crate::traverse::TraversalInfo;

/// How a frame differs from the reference.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Errors {
    pub reference_hits: usize,
    pub reference_misses: usize,
    /// Reference hits the frame misses.
    pub missed: usize,
    /// Frame hits where the reference misses.
    pub false_hits: usize,
    pub depth_mean: f64,
    pub depth_p99: f64,
    pub depth_p999: f64,
    pub depth_max: f64,
    pub normal_mean_deg: f64,
    pub normal_p99_deg: f64,
}

impl Errors {
    pub fn missed_fraction(&self) -> f64 {
        self.missed as f64 / self.reference_hits.max(1) as f64
    }

    pub fn false_fraction(&self) -> f64 {
        self.false_hits as f64 / self.reference_misses.max(1) as f64
    }
}

/// The `p` quantile (0..=1) of `v`, by the nearest rank; 0 for no values.
pub fn quantile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Compares a frame with the reference of the same camera.
pub fn compare(frame: &Frame, reference: &RefFrame, camera: &Camera, grid: &GridFrame) -> Errors {
    let w = frame.width;
    let mut e = Errors::default();
    let mut depth = vec![];
    let mut normal = vec![];
    for (i, (&d, &rd)) in frame.depth.iter().zip(&reference.depth).enumerate() {
        let (ours, theirs) = (d.is_finite(), rd.is_finite());
        if theirs {
            e.reference_hits += 1;
        } else {
            e.reference_misses += 1;
        }
        match (ours, theirs) {
            (true, true) => {
                let ray = camera.ray(i as u32 % w, i as u32 / w);
                depth.push((d as f64 - rd).abs() * grid.voxels(ray.dir));
                let n = DVec3::from_array(frame.normals[i].map(f64::from));
                let rn = reference.normals[i];
                normal.push(n.dot(rn).clamp(-1.0, 1.0).acos().to_degrees());
            }
            (false, true) => e.missed += 1,
            (true, false) => e.false_hits += 1,
            (false, false) => {}
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    e.depth_mean = mean(&depth);
    e.depth_max = depth.iter().copied().fold(0.0, f64::max);
    e.depth_p99 = quantile(&mut depth, 0.99);
    e.depth_p999 = quantile(&mut depth, 0.999);
    e.normal_mean_deg = mean(&normal);
    e.normal_p99_deg = quantile(&mut normal, 0.99);
    e
}

/// What to sweep.
pub struct Sweep {
    pub scenes: Vec<String>,
    pub refines: Vec<Refine>,
    /// Sample counts for the fixed-step methods; `adaptive` and `exact` run once.
    pub samples: Vec<u32>,
    pub normals: Vec<NormalMethod>,
    pub accel: &'static AccelInfo,
    pub traversal: &'static TraversalInfo,
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub repeat: usize,
}

/// One measured combination.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub scene: String,
    pub refine: String,
    /// Absent for the searches that do not take fixed samples.
    pub samples: Option<u32>,
    pub normals: String,
    pub accel: String,
    pub traversal: String,
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub render_ms: f64,
    pub mrays_per_s: f64,
    pub reference_hits: usize,
    pub missed: usize,
    pub false_hits: usize,
    pub missed_fraction: f64,
    pub false_fraction: f64,
    pub depth_mean: f64,
    pub depth_p99: f64,
    pub depth_p999: f64,
    pub depth_max: f64,
    pub normal_mean_deg: f64,
    pub normal_p99_deg: f64,
}

impl Row {
    /// The method's label: refine, samples where they apply, normals.
    pub fn method(&self) -> String {
        match self.samples {
            Some(s) => format!("{} {s} {}", self.refine, self.normals),
            None => format!("{} {}", self.refine, self.normals),
        }
    }
}

impl Sweep {
    /// The (refine, samples) pairs: fixed-step methods with every sample count, the others
    /// once.
    fn methods(&self) -> Vec<(Refine, Option<u32>)> {
        let mut out = vec![];
        for &r in &self.refines {
            if matches!(r, Refine::Adaptive | Refine::Exact) {
                out.push((r, None));
            } else {
                out.extend(self.samples.iter().map(|&s| (r, Some(s))));
            }
        }
        out
    }

    pub fn combinations(&self) -> usize {
        self.scenes.len() * self.methods().len() * self.normals.len()
    }

    /// Runs the sweep; `progress` is called after each combination with the number done.
    pub fn run(
        &self,
        limits: &LoadLimits,
        mut progress: impl FnMut(usize, &Row),
    ) -> Result<Vec<Row>> {
        if self.repeat == 0 {
            return Err(Error::Usage("--repeat must be at least 1".into()));
        }
        let mut rows = vec![];
        for name in &self.scenes {
            let (scene, camera, lights) = view(name, limits, self.width, self.height)?;
            let opts = AccelOptions::default();
            let (iso, _) = crate::build_within(&scene, self.accel, &opts, limits.max_memory)?;
            let truth = reference::render(&scene, &camera);
            for (refine, samples) in self.methods() {
                for &normals in &self.normals {
                    let fixed = samples.unwrap_or(SampleSettings::default().samples);
                    let settings = SampleSettings::new(fixed, refine);
                    let opts = RenderOptions {
                        normals,
                        threads: self.threads,
                        // The errors are read off both maps.
                        keep_depth: true,
                        keep_normals: true,
                        ..RenderOptions::new(self.width, self.height, self.traversal, settings)
                    };
                    let r = Renderer::new(&iso, &camera, &lights, &scene.material, &opts);
                    let t = time_render(&r, self.repeat)?;
                    let e = compare(&t.frame, &truth, &camera, &scene.grid.frame);
                    let rays = (self.width as u64 * self.height as u64) as f64;
                    rows.push(Row {
                        scene: scene.name.clone(),
                        refine: refine.name().to_string(),
                        samples,
                        normals: normals.name().to_string(),
                        accel: self.accel.name.to_string(),
                        traversal: self.traversal.name.to_string(),
                        threads: self.threads,
                        width: self.width,
                        height: self.height,
                        render_ms: t.median_ms,
                        mrays_per_s: rays / (t.median_ms * 1e3),
                        reference_hits: e.reference_hits,
                        missed: e.missed,
                        false_hits: e.false_hits,
                        missed_fraction: e.missed_fraction(),
                        false_fraction: e.false_fraction(),
                        depth_mean: e.depth_mean,
                        depth_p99: e.depth_p99,
                        depth_p999: e.depth_p999,
                        depth_max: e.depth_max,
                        normal_mean_deg: e.normal_mean_deg,
                        normal_p99_deg: e.normal_p99_deg,
                    });
                    progress(rows.len(), rows.last().expect("just pushed"));
                }
            }
        }
        Ok(rows)
    }
}

/// One point per method over all scenes: rays per second summed over the scenes' times, the
/// worst scene's errors. This is what the chart and the Pareto front use.
#[derive(Clone, Debug)]
pub struct Summary {
    pub method: String,
    pub refine: String,
    pub mrays_per_s: f64,
    pub depth_p99: f64,
    pub missed_fraction: f64,
    pub false_fraction: f64,
    pub normal_p99_deg: f64,
    /// Not beaten in speed and every error by any other method.
    pub pareto: bool,
}

pub fn summarise(rows: &[Row]) -> Vec<Summary> {
    let mut out: Vec<Summary> = vec![];
    let mut rays_ms: Vec<(f64, f64)> = vec![];
    for r in rows {
        let m = r.method();
        let i = match out.iter().position(|s| s.method == m) {
            Some(i) => i,
            None => {
                out.push(Summary {
                    method: m,
                    refine: r.refine.clone(),
                    mrays_per_s: 0.0,
                    depth_p99: 0.0,
                    missed_fraction: 0.0,
                    false_fraction: 0.0,
                    normal_p99_deg: 0.0,
                    pareto: false,
                });
                rays_ms.push((0.0, 0.0));
                out.len() - 1
            }
        };
        let s = &mut out[i];
        rays_ms[i].0 += (r.width as u64 * r.height as u64) as f64;
        rays_ms[i].1 += r.render_ms;
        s.depth_p99 = s.depth_p99.max(r.depth_p99);
        s.missed_fraction = s.missed_fraction.max(r.missed_fraction);
        s.false_fraction = s.false_fraction.max(r.false_fraction);
        s.normal_p99_deg = s.normal_p99_deg.max(r.normal_p99_deg);
    }
    for (s, (rays, ms)) in out.iter_mut().zip(&rays_ms) {
        s.mrays_per_s = rays / (ms * 1e3);
    }
    let key = |s: &Summary| {
        [
            -s.mrays_per_s,
            s.depth_p99,
            s.missed_fraction + s.false_fraction,
            s.normal_p99_deg,
        ]
    };
    let keys: Vec<[f64; 4]> = out.iter().map(key).collect();
    for (i, s) in out.iter_mut().enumerate() {
        let a = keys[i];
        s.pareto = !keys.iter().enumerate().any(|(j, b)| {
            j != i && b.iter().zip(&a).all(|(x, y)| x <= y) && b.iter().zip(&a).any(|(x, y)| x < y)
        });
    }
    out
}

/// The rows as a markdown table.
pub fn markdown(machine: &crate::bench::Machine, rows: &[Row]) -> String {
    let mut s = format!(
        "machine: {}, {} cores, {}\n\n| scene | method | Mrays/s | missed | false | depth mean | depth p99 | depth max | normal mean | normal p99 |\n|---|---|---|---|---|---|---|---|---|---|\n",
        machine.cpu, machine.cores, machine.simd
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.2} | {:.2}% | {:.2}% | {:.2e} | {:.2e} | {:.2e} | {:.2}° | {:.2}° |\n",
            r.scene,
            r.method(),
            r.mrays_per_s,
            100.0 * r.missed_fraction,
            100.0 * r.false_fraction,
            r.depth_mean,
            r.depth_p99,
            r.depth_max,
            r.normal_mean_deg,
            r.normal_p99_deg
        );
    }
    s
}

/// The summary (one line per method, the Pareto front marked) as a markdown table.
pub fn summary_markdown(summary: &[Summary]) -> String {
    let mut s = String::from(
        "| method | Mrays/s | worst missed | worst false | worst depth p99 | worst normal p99 | front |\n|---|---|---|---|---|---|---|\n",
    );
    for m in summary {
        s += &format!(
            "| {} | {:.2} | {:.2}% | {:.2}% | {:.2e} | {:.2}° | {} |\n",
            m.method,
            m.mrays_per_s,
            100.0 * m.missed_fraction,
            100.0 * m.false_fraction,
            m.depth_p99,
            m.normal_p99_deg,
            if m.pareto { "yes" } else { "" }
        );
    }
    s
}

pub fn write_csv(path: &std::path::Path, rows: &[Row]) -> Result<()> {
    let err = |e: csv::Error| Error::Usage(format!("{}: {e}", path.display()));
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    for r in rows {
        w.serialize(r).map_err(err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}
