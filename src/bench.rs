//! Throughput sweeps (`isocast bench`): every combination of scenes, structures and traversal
//! modes, thread counts, leaf sizes, sample counts and refine methods, each rendered once to warm up
//! and then `repeat` times, the combinations of a scene taking turns; the median time is
//! reported. Rendering is the full frame with Phong shading, as users run it; loading and
//! building are not timed.
//!
//! Timings on a shared machine are noisy: compare rows of one sweep (ratios), not sweeps run
//! at different times. On Linux each row also says how much of the machine's CPU time the host
//! took from it (`steal`, from `/proc/stat`) while its frames ran: a row with much stolen time
//! is slower for reasons not its own, and thread scaling suffers first.

use serde::Serialize;

use crate::accel::{AccelInfo, AccelOptions};
use crate::error::{Error, Result};
use crate::ray::Camera;
use crate::render::{RenderOptions, Renderer};
use crate::sample::{Refine, SampleSettings};
use crate::scene::{LoadLimits, Scene};
use crate::traverse::TraversalInfo;

/// What to sweep.
pub struct Sweep {
    pub scenes: Vec<String>,
    /// Structure and traversal pairs, in the order their rows come.
    pub methods: Vec<(&'static AccelInfo, &'static TraversalInfo)>,
    pub threads: Vec<usize>,
    pub leaf_cells: Vec<u32>,
    pub samples: Vec<u32>,
    pub refines: Vec<Refine>,
    pub width: u32,
    pub height: u32,
    pub repeat: usize,
}

/// One measured combination. Work counts per ray are present only with the `stats` feature.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub scene: String,
    pub accel: String,
    pub traversal: String,
    pub threads: usize,
    pub leaf_cells: u32,
    pub samples: u32,
    pub refine: String,
    pub width: u32,
    pub height: u32,
    pub repeat: usize,
    pub cells: usize,
    /// The structure's reachable nodes.
    pub tree_nodes: u64,
    pub hits: u64,
    pub render_ms: f64,
    pub render_ms_min: f64,
    pub render_ms_max: f64,
    /// The timed frames' times in the order they ran: frame `k` of every row of a scene and
    /// leaf size ran in the same round of turns. In the JSON file only (a CSV row holds no
    /// list).
    #[serde(skip)]
    pub times_ms: Vec<f64>,
    pub mrays_per_s: f64,
    /// Percent of all cores' time stolen by the host while the timed frames ran (Linux guests;
    /// absent where `/proc/stat` is not there).
    pub steal_pct: Option<f64>,
    /// Speed over the row of the sweep's first structure and traversal with all else the same
    /// (its time over this row's): e.g. the packet walk's gain over single rays, measured in one
    /// sweep. Absent when the sweep has one pair.
    pub vs_first_traversal: Option<f64>,
    /// Speed over the row with the sweep's first thread count, all else the same: the thread
    /// scaling. Absent when the sweep has one thread count.
    pub vs_first_threads: Option<f64>,
    pub nodes_per_ray: Option<f64>,
    pub cells_per_ray: Option<f64>,
    pub samples_per_ray: Option<f64>,
    pub lanes_per_packet_step: Option<f64>,
}

/// The machine the numbers come from.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    pub cpu: String,
    pub cores: usize,
    pub simd: &'static str,
}

impl Machine {
    pub fn here() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        Machine {
            cpu,
            cores: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            simd: crate::simd::LEVEL,
        }
    }
}

impl Sweep {
    pub fn combinations(&self) -> usize {
        self.scenes.len()
            * self.methods.len()
            * self.threads.len()
            * self.leaf_cells.len()
            * self.samples.len()
            * self.refines.len()
    }

    /// Frames the sweep renders: every combination once to warm up and `repeat` times timed.
    pub fn frames(&self) -> usize {
        self.combinations() * (self.repeat + 1)
    }

    /// Runs the sweep; `progress` is called after each frame with what it rendered.
    ///
    /// The combinations of one scene and leaf size take their timed runs in turns (one frame
    /// of each, then the next round), so that a machine whose speed drifts over the sweep
    /// slows every combination alike and the ratios between rows hold.
    pub fn run(&self, limits: &LoadLimits, mut progress: impl FnMut(&str)) -> Result<Vec<Row>> {
        if self.repeat == 0 {
            return Err(Error::Usage("--repeat must be at least 1".into()));
        }
        let mut rows = vec![];
        for name in &self.scenes {
            let (scene, camera, lights) = view(name, limits, self.width, self.height)?;
            for &leaf in &self.leaf_cells {
                // Each structure once, then every pair's renderer over its own.
                let opts = AccelOptions { leaf_cells: leaf };
                let mut isos: Vec<(&str, crate::accel::Isosurface)> = vec![];
                for &(accel, _) in &self.methods {
                    if !isos.iter().any(|(n, _)| *n == accel.name) {
                        let built = crate::build_within(&scene, accel, &opts, limits.max_memory)?;
                        isos.push((accel.name, built.0));
                    }
                }
                let iso_of = |accel: &AccelInfo| {
                    &isos
                        .iter()
                        .find(|(n, _)| *n == accel.name)
                        .expect("built")
                        .1
                };
                let mut combos = vec![];
                for &(accel, traversal) in &self.methods {
                    for &threads in &self.threads {
                        for &samples in &self.samples {
                            for &refine in &self.refines {
                                combos.push((
                                    accel,
                                    // The image alone, as `render` makes it without map
                                    // files.
                                    RenderOptions {
                                        threads,
                                        ..RenderOptions::new(
                                            self.width,
                                            self.height,
                                            traversal,
                                            SampleSettings::new(samples, refine),
                                        )
                                    },
                                ));
                            }
                        }
                    }
                }
                let renderers: Vec<Renderer> = combos
                    .iter()
                    .map(|(a, o)| Renderer::new(iso_of(a), &camera, &lights, &scene.material, o))
                    .collect();
                let label = |r: &Renderer| {
                    let (o, a) = (r.opts, r.iso.accel.info().name);
                    format!("{} {a} {} x{}", scene.name, o.traversal.name, o.threads)
                };
                // Per combination: its times, and the hits and work counts of its last frame
                // (the same every frame).
                let mut times = vec![vec![]; renderers.len()];
                let mut steal = vec![Some(CpuTime::default()); renderers.len()];
                let mut last = vec![];
                for r in &renderers {
                    let f = r.render()?; // warm-up
                    last.push((f.hits, f.counters));
                    progress(&label(r));
                }
                for _ in 0..self.repeat {
                    for (k, r) in renderers.iter().enumerate() {
                        let before = CpuTime::now();
                        let f = r.render()?;
                        steal[k] = steal[k]
                            .zip(before.zip(CpuTime::now()))
                            .map(|(sum, (a, b))| CpuTime {
                                steal: sum.steal + b.steal.saturating_sub(a.steal),
                                total: sum.total + b.total.saturating_sub(a.total),
                            });
                        times[k].push(f.render_ms);
                        last[k] = (f.hits, f.counters);
                        progress(&label(r));
                    }
                }
                for ((((a, o), &(hits, c)), t), st) in
                    combos.iter().zip(&last).zip(times).zip(steal)
                {
                    let (median, min_ms, max_ms) = spread(t.clone());
                    let rays = (self.width as u64 * self.height as u64) as f64;
                    let per_ray = |x: u64| {
                        crate::stats::Counters::ENABLED.then(|| x as f64 / c.rays.max(1) as f64)
                    };
                    rows.push(Row {
                        scene: scene.name.clone(),
                        accel: a.name.to_string(),
                        traversal: o.traversal.name.to_string(),
                        threads: o.threads,
                        leaf_cells: leaf,
                        samples: o.settings.samples,
                        refine: o.settings.refine.name().to_string(),
                        width: self.width,
                        height: self.height,
                        repeat: self.repeat,
                        cells: iso_of(a).cells.len(),
                        tree_nodes: iso_of(a).accel.shape().nodes,
                        hits,
                        render_ms: median,
                        render_ms_min: min_ms,
                        render_ms_max: max_ms,
                        times_ms: t,
                        mrays_per_s: rays / (median * 1e3),
                        steal_pct: st.map(|st| 100.0 * st.steal as f64 / st.total.max(1) as f64),
                        vs_first_traversal: None,
                        vs_first_threads: None,
                        nodes_per_ray: per_ray(c.nodes),
                        cells_per_ray: per_ray(c.cells),
                        samples_per_ray: per_ray(c.samples),
                        lanes_per_packet_step: crate::stats::Counters::ENABLED
                            .then(|| c.active_lanes as f64 / c.packet_steps.max(1) as f64),
                    });
                }
            }
        }
        add_ratios(&mut rows, self.methods.len() > 1, self.threads.len() > 1);
        Ok(rows)
    }
}

/// Fills in each row's speed over its reference rows: the same scene, leaf size, sample count
/// and refine method with the sweep's first structure and traversal (same thread count), and
/// with its first thread count (same structure and traversal). The first of each is the first row in sweep order.
fn add_ratios(rows: &mut [Row], traversals: bool, threads: bool) {
    let same = |a: &Row, b: &Row| {
        (a.scene.as_str(), a.leaf_cells, a.samples, a.refine.as_str())
            == (b.scene.as_str(), b.leaf_cells, b.samples, b.refine.as_str())
    };
    let ratios: Vec<(Option<f64>, Option<f64>)> = rows
        .iter()
        .map(|r| {
            let over = |pick: &dyn Fn(&Row) -> bool| {
                rows.iter()
                    .find(|x| same(x, r) && pick(x))
                    .map(|x| x.render_ms / r.render_ms)
            };
            (
                over(&|x| x.threads == r.threads).filter(|_| traversals),
                over(&|x| (&x.accel, &x.traversal) == (&r.accel, &r.traversal)).filter(|_| threads),
            )
        })
        .collect();
    for (r, (t, n)) in rows.iter_mut().zip(ratios) {
        (r.vs_first_traversal, r.vs_first_threads) = (t, n);
    }
}

/// The machine's CPU time so far, in clock ticks over all cores: all of it, and what the host
/// ran elsewhere while this guest was ready (the "steal" column of `/proc/stat`).
#[derive(Clone, Copy, Default)]
struct CpuTime {
    steal: u64,
    total: u64,
}

impl CpuTime {
    fn now() -> Option<CpuTime> {
        let stat = std::fs::read_to_string("/proc/stat").ok()?;
        parse_cpu_line(stat.lines().next()?)
    }
}

/// The first line of `/proc/stat`: `cpu user nice system idle iowait irq softirq steal ...`.
fn parse_cpu_line(line: &str) -> Option<CpuTime> {
    let mut f = line.split_whitespace();
    if f.next()? != "cpu" {
        return None;
    }
    let ticks: Vec<u64> = f.take(8).map(|x| x.parse().ok()).collect::<Option<_>>()?;
    (ticks.len() == 8).then(|| CpuTime {
        steal: ticks[7],
        total: ticks.iter().sum(),
    })
}

/// A scene loaded for a sweep, with the camera it states (or the framing default) and its
/// lights (or the default light).
pub fn view(
    name: &str,
    limits: &LoadLimits,
    width: u32,
    height: u32,
) -> Result<(Scene, Camera, Vec<crate::scene::Light>)> {
    let scene = Scene::load(name, limits)?;
    let spec = scene
        .camera
        .clone()
        .unwrap_or_else(|| Camera::framing(&scene.grid, 40.0));
    let camera = Camera::new(&spec, width, height);
    let lights = if scene.lights.is_empty() {
        vec![camera.default_light(spec.target)]
    } else {
        scene.lights.clone()
    };
    Ok((scene, camera, lights))
}

/// A frame rendered once to warm up and then `repeat` times: the last frame and the times.
pub struct Timed {
    pub frame: crate::render::Frame,
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
}

pub fn time_render(r: &Renderer, repeat: usize) -> Result<Timed> {
    if repeat == 0 {
        return Err(Error::Usage("--repeat must be at least 1".into()));
    }
    r.render()?; // warm-up
    let mut times = vec![];
    let mut last = None;
    for _ in 0..repeat {
        let f = r.render()?;
        times.push(f.render_ms);
        last = Some(f);
    }
    let (median_ms, min_ms, max_ms) = spread(times);
    Ok(Timed {
        frame: last.expect("repeat >= 1"),
        median_ms,
        min_ms,
        max_ms,
    })
}

/// Median, smallest and largest of some times (at least one).
fn spread(mut times: Vec<f64>) -> (f64, f64, f64) {
    times.sort_by(|a, b| a.total_cmp(b));
    (times[times.len() / 2], times[0], times[times.len() - 1])
}

/// The rows as a markdown table, with the machine on top.
pub fn markdown(machine: &Machine, rows: &[Row]) -> String {
    let mut s = format!(
        "machine: {}, {} cores, {}\n\n| scene | accel | traversal | threads | leaf | samples | refine | size | render_ms | Mrays/s | steal % |",
        machine.cpu, machine.cores, machine.simd
    );
    // The ratio columns name their reference rows: the first traversal and thread count.
    let first = rows.first();
    let by_traversal = rows.iter().any(|r| r.vs_first_traversal.is_some());
    let by_threads = rows.iter().any(|r| r.vs_first_threads.is_some());
    if let (true, Some(f)) = (by_traversal, first) {
        s += &format!(" × {} {} |", f.accel, f.traversal);
    }
    if let (true, Some(f)) = (by_threads, first) {
        let n = f.threads;
        s += &format!(" × {n} thread{} |", if n == 1 { "" } else { "s" });
    }
    let stats = rows.iter().any(|r| r.nodes_per_ray.is_some());
    if stats {
        s += " nodes/ray | cells/ray | samples/ray | lanes/step |";
    }
    s += "\n|---|---|---|---|---|---|---|---|---|---|---|";
    s += &"---|".repeat(by_traversal as usize + by_threads as usize + 4 * stats as usize);
    s += "\n";
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {}x{} | {:.2} | {:.2} | {} |",
            r.scene,
            r.accel,
            r.traversal,
            r.threads,
            r.leaf_cells,
            r.samples,
            r.refine,
            r.width,
            r.height,
            r.render_ms,
            r.mrays_per_s,
            r.steal_pct.map(|p| format!("{p:.1}")).unwrap_or_default()
        );
        let f = |x: Option<f64>| x.map(|v| format!("{v:.2}")).unwrap_or_default();
        if by_traversal {
            s += &format!(" {} |", f(r.vs_first_traversal));
        }
        if by_threads {
            s += &format!(" {} |", f(r.vs_first_threads));
        }
        if stats {
            s += &format!(
                " {} | {} | {} | {} |",
                f(r.nodes_per_ray),
                f(r.cells_per_ray),
                f(r.samples_per_ray),
                f(r.lanes_per_packet_step)
            );
        }
        s += "\n";
    }
    s
}

pub fn write_json(path: &std::path::Path, machine: &Machine, rows: &[Row]) -> Result<()> {
    let rows: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            let mut v = serde_json::json!(r);
            v["times_ms"] = serde_json::json!(r.times_ms);
            v
        })
        .collect();
    let v = serde_json::json!({ "machine": machine, "rows": rows });
    let text = serde_json::to_string_pretty(&v).map_err(|e| Error::Usage(e.to_string()))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

pub fn write_csv(path: &std::path::Path, rows: &[Row]) -> Result<()> {
    let err = |e: csv::Error| Error::Usage(format!("{}: {e}", path.display()));
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    for r in rows {
        w.serialize(r).map_err(err)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scene: &str, traversal: &str, threads: usize, render_ms: f64) -> Row {
        Row {
            scene: scene.into(),
            accel: "kd".into(),
            traversal: traversal.into(),
            threads,
            leaf_cells: 4,
            samples: 10,
            refine: "bisect".into(),
            width: 8,
            height: 8,
            repeat: 1,
            cells: 0,
            tree_nodes: 0,
            hits: 0,
            render_ms,
            render_ms_min: render_ms,
            render_ms_max: render_ms,
            times_ms: vec![render_ms],
            mrays_per_s: 0.0,
            steal_pct: None,
            vs_first_traversal: None,
            vs_first_threads: None,
            nodes_per_ray: None,
            cells_per_ray: None,
            samples_per_ray: None,
            lanes_per_packet_step: None,
        }
    }

    #[test]
    fn ratios_are_over_the_first_traversal_and_thread_count_of_the_same_scene() {
        let mut rows = vec![
            row("a", "single", 1, 100.0),
            row("a", "single", 2, 50.0),
            row("a", "packet", 1, 25.0),
            row("a", "packet", 2, 20.0),
            row("b", "single", 1, 10.0),
            row("b", "packet", 1, 5.0),
        ];
        add_ratios(&mut rows, true, true);
        let got: Vec<_> = rows
            .iter()
            .map(|r| (r.vs_first_traversal, r.vs_first_threads))
            .collect();
        assert_eq!(
            got,
            [
                (Some(1.0), Some(1.0)),
                (Some(1.0), Some(2.0)),
                (Some(4.0), Some(1.0)),
                (Some(2.5), Some(1.25)),
                (Some(1.0), Some(1.0)),
                (Some(2.0), Some(1.0)),
            ]
        );
        let md = markdown(
            &Machine {
                cpu: "cpu".into(),
                cores: 2,
                simd: "simd",
            },
            &rows,
        );
        assert!(md.contains("| × kd single | × 1 thread |"), "{md}");
        assert!(md.contains("| 2.50 | 1.25 |"), "{md}");
        // One traversal: no column for it, and none in the rows.
        add_ratios(&mut rows, false, true);
        assert!(rows.iter().all(|r| r.vs_first_traversal.is_none()));
        assert!(!markdown(&Machine::here(), &rows).contains("× kd single"));
    }

    #[test]
    fn cpu_line_totals_and_steal() {
        let t =
            parse_cpu_line("cpu  5615870 88842 257071 2407153 26879 0 13146 1876462 0 0").unwrap();
        assert_eq!(t.steal, 1876462);
        assert_eq!(
            t.total,
            5615870 + 88842 + 257071 + 2407153 + 26879 + 13146 + 1876462
        );
        // Per-core lines, short lines and words are not the total line.
        assert!(parse_cpu_line("cpu0 1 2 3 4 5 6 7 8").is_none());
        assert!(parse_cpu_line("cpu 1 2 3").is_none());
        assert!(parse_cpu_line("cpu 1 2 3 4 5 6 x 8").is_none());
    }
}
