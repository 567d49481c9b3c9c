//! The command line (SPEC 5): parses arguments, runs the library, prints and writes results.
//! Every error a user can cause ends as one message on standard error and exit status 2.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use glam::DVec3;

use isocast::accel::{ACCELS, AccelInfo, AccelOptions, DEFAULT_ACCEL, DEFAULT_LEAF_CELLS};
use isocast::error::{Error, Result, known};
use isocast::field::MAX_CELL;
use isocast::field::nrrd::Encoding;
use isocast::ray::Camera;
use isocast::render::{RenderOptions, Renderer, ShadeMode};
use isocast::sample::{REFINE, Refine, SampleSettings};
use isocast::scene::{BUILTIN, DATA_SCENES, DEFAULT_SCENE, LoadLimits, Scene, data};
use isocast::shade::{NORMALS, NormalMethod};
use isocast::traverse::{self, DEFAULT_TRAVERSAL, TRAVERSALS, TraversalInfo};

#[derive(Parser)]
#[command(
    name = "isocast",
    version,
    about = "Ray casting of sparse isosurfaces and their CSG"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to a PNG (and optionally depth and normal PFMs).
    Render(Box<RenderArgs>),
    /// List the built-in scenes and the data scenes (with whether their data was found).
    Scenes,
    /// List the structures, traversal modes, refine and normal methods.
    Variants,
    /// Build a scene and describe its fields, cells, memory and structure, without rendering.
    Info(SceneArgs),
    /// Throughput sweeps: every combination, median render time and Mrays/s.
    Bench(BenchArgs),
    /// Speed against accuracy: every method timed and compared with the float64 reference,
    /// as a table and a chart.
    Accuracy(AccuracyArgs),
    /// Turn a triangle mesh (.ply, .off, .obj, .stl, optionally .gz) into a signed distance
    /// volume (NRRD, float32, negative inside).
    Voxelize(VoxelizeArgs),
}

#[derive(Args)]
struct AccuracyArgs {
    /// Scenes (.toml files or built-in names); default: every built-in scene.
    scenes: Vec<String>,
    /// Refine methods, comma separated; default: every method.
    #[arg(long, value_delimiter = ',', value_parser = refine_arg)]
    refine: Vec<Refine>,
    /// Sample counts for the fixed-step methods (adaptive and exact run once).
    #[arg(long, value_delimiter = ',', default_value = "4,10,20", value_parser = samples_arg())]
    samples: Vec<u32>,
    /// Normal methods, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "gradient", value_parser = normal_arg)]
    normal_method: Vec<NormalMethod>,
    /// Acceleration structure (see `isocast variants`); default kd-sah.
    #[arg(long)]
    accel: Option<String>,
    #[arg(long, default_value = DEFAULT_TRAVERSAL)]
    traversal: String,
    /// Threads for the timed renders; default: all cores.
    #[arg(long, value_parser = at_least_1::<usize>)]
    threads: Option<usize>,
    #[arg(long, default_value_t = 256)]
    width: u32,
    #[arg(long, default_value_t = 256)]
    height: u32,
    /// Timed runs per combination after one warm-up; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// The chart: PNG, or SVG by the extension.
    #[arg(long, default_value = "accuracy.png")]
    out: PathBuf,
    /// Write every row as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
}

#[derive(Args)]
struct VoxelizeArgs {
    /// The mesh file.
    mesh: PathBuf,
    /// Nodes along the longest side of the mesh's box (voxels are cubic).
    #[arg(long, default_value_t = isocast::field::mesh::DEFAULT_RESOLUTION)]
    resolution: u32,
    /// Voxels from the surface within which distances are exact; beyond, ±band.
    #[arg(long, default_value_t = isocast::field::mesh::DEFAULT_BAND)]
    band: f64,
    /// The NRRD file to write.
    #[arg(long)]
    out: PathBuf,
    /// How the samples are stored.
    #[arg(long, value_enum, default_value_t = Encoding::Raw)]
    encoding: Encoding,
    /// Memory budget for the mesh, the field and the written volume, in MiB.
    #[arg(long, default_value_t = 8192)]
    max_memory: u64,
}

#[derive(Args)]
struct BenchArgs {
    /// Scenes (.toml files or built-in names); default: every built-in scene.
    scenes: Vec<String>,
    /// Acceleration structures, comma separated; default: kd-sah (or what the traversal names).
    #[arg(long, value_delimiter = ',')]
    accel: Vec<String>,
    /// Traversal modes (or the older combined names), comma separated; default: every mode.
    #[arg(long, value_delimiter = ',')]
    traversal: Vec<String>,
    /// Thread counts, comma separated; default: 1 and all cores.
    #[arg(long, value_delimiter = ',', value_parser = at_least_1::<usize>)]
    threads: Vec<usize>,
    #[arg(long, value_delimiter = ',', default_value = "4", value_parser = at_least_1::<u32>)]
    leaf_cells: Vec<u32>,
    #[arg(long, value_delimiter = ',', default_value = "10", value_parser = samples_arg())]
    samples: Vec<u32>,
    #[arg(long, value_delimiter = ',', default_value = SampleSettings::default().refine.name(), value_parser = refine_arg)]
    refine: Vec<Refine>,
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    /// Timed runs per combination after one warm-up; the median is reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Write every row, with every parameter and each timed frame's time, as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write every row as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
}

#[derive(Args)]
struct SceneArgs {
    /// A .toml scene file or a built-in scene's name.
    scene: Option<String>,
    /// Move the isovalue of a one-field scene, in the field's own units.
    #[arg(long, allow_hyphen_values = true)]
    iso: Option<f64>,
    /// Voxels per cell edge (overrides the scene's grid.cell).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_CELL as i64))]
    cell: Option<u32>,
    /// Acceleration structure (see `isocast variants`); default kd-sah.
    #[arg(long)]
    accel: Option<String>,
    /// Maximum cells per leaf, for structures with leaves.
    #[arg(long, default_value_t = DEFAULT_LEAF_CELLS, value_parser = at_least_1::<u32>)]
    leaf_cells: u32,
    /// Memory budget for loaded fields, in MiB.
    #[arg(long, default_value_t = 8192)]
    max_memory: u64,
}

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    /// The shaded image (8-bit sRGB PNG).
    #[arg(long, default_value = "isocast.png")]
    out: PathBuf,
    /// Distance from the eye to the hit per pixel (one-channel PFM, +inf where nothing is hit).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Unit outward normal per pixel (three-channel PFM, 0 0 0 where nothing is hit).
    #[arg(long)]
    normals: Option<PathBuf>,
    /// Nanoseconds per pixel that its 4×2 packet took to trace, find normals and shade
    /// (one-channel PFM, 0 where no ray was made); the ratio of two variants' maps shows where
    /// one gains on the other.
    #[arg(long)]
    time_map: Option<PathBuf>,
    /// Print one JSON line of statistics on standard output.
    #[arg(long)]
    stats: bool,
    #[arg(long, value_parser = vec3, allow_hyphen_values = true)]
    eye: Option<DVec3>,
    #[arg(long, value_parser = vec3, allow_hyphen_values = true)]
    target: Option<DVec3>,
    #[arg(long, value_parser = vec3, allow_hyphen_values = true)]
    up: Option<DVec3>,
    /// Vertical field of view in degrees.
    #[arg(long, allow_hyphen_values = true)]
    fov: Option<f64>,
    /// Traversal mode (see `isocast variants`), or one of the older names that give a
    /// structure and a mode at once: kd, kd-packet, kd-hybrid, linear.
    #[arg(long, default_value = DEFAULT_TRAVERSAL)]
    traversal: String,
    /// Samples per cell segment.
    #[arg(long, default_value_t = SampleSettings::default().samples, value_parser = samples_arg())]
    samples: u32,
    /// Refinement of the first sign change (see `isocast variants`).
    #[arg(long, default_value = SampleSettings::default().refine.name(), value_parser = refine_arg)]
    refine: Refine,
    /// Normal method (see `isocast variants`).
    #[arg(long, default_value = "gradient", value_parser = normal_arg)]
    normal_method: NormalMethod,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = at_least_1::<usize>)]
    threads: Option<usize>,
    /// `phong`, or `depth` (grey by distance).
    #[arg(long, value_enum, default_value_t = ShadeMode::Phong)]
    shade: ShadeMode,
    /// Hard shadows: one shadow ray per light, through the structure's single-ray walk.
    #[arg(long)]
    shadows: bool,
    /// Background colour, linear RGB from 0 to 1.
    #[arg(long, value_parser = vec3, default_value = "0.02,0.02,0.03")]
    background: DVec3,
}

fn vec3(s: &str) -> std::result::Result<DVec3, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z, found '{s}'"));
    }
    let mut v = [0.0; 3];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = p
            .trim()
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !x.is_finite() {
            return Err(format!("'{p}' is not a finite number"));
        }
    }
    Ok(DVec3::from_array(v))
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    let result = match cli.command {
        Command::Render(a) => render(*a),
        Command::Scenes => {
            scenes();
            Ok(())
        }
        Command::Variants => {
            variants();
            Ok(())
        }
        Command::Info(a) => info(a),
        Command::Bench(a) => bench(a),
        Command::Accuracy(a) => accuracy(a),
        Command::Voxelize(a) => voxelize(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("isocast: {e}");
            ExitCode::from(2)
        }
    }
}

fn scenes() {
    for b in BUILTIN {
        println!("{:<24} {}", b.name, b.about);
    }
    let dirs = data::search_path();
    for d in DATA_SCENES {
        let found = match data::locate_in(d.file, &dirs) {
            Some(dir) => format!("found in {}", dir.display()),
            None => "not found: scripts/fetch-data.sh fetches it".to_string(),
        };
        println!("{:<24} {} [data: {}, {found}]", d.name, d.about, d.file);
    }
}

fn variants() {
    let mark = |default: bool| if default { " (default)" } else { "" };
    for v in ACCELS {
        let d = mark(v.name == DEFAULT_ACCEL);
        println!("accel          {:<10} {}{d}", v.name, v.about);
    }
    for v in TRAVERSALS {
        let d = mark(v.name == DEFAULT_TRAVERSAL);
        println!("traversal      {:<10} {}{d}", v.name, v.about);
    }
    let def = SampleSettings::default().refine;
    for r in REFINE {
        let d = mark(r.refine == def);
        println!("refine         {:<10} {}{d}", r.name, r.about);
    }
    for n in NORMALS {
        let d = mark(n.method == NormalMethod::Gradient);
        println!("normal-method  {:<10} {}{d}", n.name, n.about);
    }
}

/// Reads the scene and applies the command line's scene options; returns it with `load_ms`.
fn load(a: &SceneArgs) -> Result<(Scene, f64)> {
    let start = Instant::now();
    let limits = LoadLimits {
        max_memory: budget(a),
    };
    let mut scene = Scene::load(a.scene.as_deref().unwrap_or(DEFAULT_SCENE), &limits)?;
    if let Some(iso) = a.iso {
        if !iso.is_finite() {
            return Err(Error::Usage("--iso must be a finite number".into()));
        }
        scene.set_iso(iso)?;
    }
    if let Some(cell) = a.cell {
        scene.grid.cell = cell;
    }
    Ok((scene, start.elapsed().as_secs_f64() * 1e3))
}

/// `--max-memory` in bytes.
fn budget(a: &SceneArgs) -> u64 {
    a.max_memory.saturating_mul(1 << 20)
}

/// `--refine`: a name from the registry.
fn refine_arg(name: &str) -> std::result::Result<Refine, String> {
    Refine::from_name(name).ok_or_else(|| {
        format!(
            "unknown '{name}' (known: {})",
            known(REFINE.iter().map(|r| r.name))
        )
    })
}

/// `--normal-method`: a name from the registry.
fn normal_arg(name: &str) -> std::result::Result<NormalMethod, String> {
    NormalMethod::from_name(name).ok_or_else(|| {
        format!(
            "unknown '{name}' (known: {})",
            known(NORMALS.iter().map(|n| n.name))
        )
    })
}

/// `--samples`: samples per cell segment, ends included.
fn samples_arg() -> clap::builder::RangedU64ValueParser<u32> {
    clap::builder::RangedU64ValueParser::new().range(2..=1_000_000)
}

/// A count of at least one (`--leaf-cells`, `--threads`).
fn at_least_1<T: std::str::FromStr + PartialOrd + From<u8>>(
    s: &str,
) -> std::result::Result<T, String> {
    match s.parse::<T>() {
        Ok(n) if n >= T::from(1) => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("'{s}' is not a whole number")),
    }
}

fn bench(a: BenchArgs) -> Result<()> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let sweep = isocast::bench::Sweep {
        scenes: if a.scenes.is_empty() {
            BUILTIN.iter().map(|b| b.name.to_string()).collect()
        } else {
            a.scenes.clone()
        },
        methods: {
            let traversals: Vec<&str> = if a.traversal.is_empty() {
                TRAVERSALS.iter().map(|t| t.name).collect()
            } else {
                a.traversal.iter().map(String::as_str).collect()
            };
            let accels: Vec<Option<&str>> = if a.accel.is_empty() {
                vec![None]
            } else {
                a.accel.iter().map(|n| Some(n.as_str())).collect()
            };
            let mut methods = vec![];
            for &accel in &accels {
                for t in &traversals {
                    let m = traverse::resolve(accel, t)?;
                    if !methods
                        .iter()
                        .any(|&(x, y): &(&AccelInfo, &TraversalInfo)| {
                            (x.name, y.name) == (m.0.name, m.1.name)
                        })
                    {
                        methods.push(m);
                    }
                }
            }
            methods
        },
        threads: if a.threads.is_empty() {
            let mut t = vec![1, cores];
            t.dedup();
            t
        } else {
            a.threads.clone()
        },
        leaf_cells: a.leaf_cells.clone(),
        samples: a.samples.clone(),
        refines: a.refine.clone(),
        width: a.width,
        height: a.height,
        repeat: a.repeat,
    };
    check_size(a.width, a.height)?;
    check_writable(a.json.iter().chain(&a.csv))?;
    let bar = indicatif::ProgressBar::new(sweep.frames() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} frames {msg} (eta {eta})")
            .expect("a valid template"),
    );
    let rows = sweep.run(&LoadLimits::default(), |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    });
    bar.finish_and_clear();
    let rows = rows?;
    let machine = isocast::bench::Machine::here();
    print!("{}", isocast::bench::markdown(&machine, &rows));
    if let Some(p) = &a.json {
        isocast::bench::write_json(p, &machine, &rows)?;
    }
    if let Some(p) = &a.csv {
        isocast::bench::write_csv(p, &rows)?;
    }
    Ok(())
}

fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 || width as u64 * height as u64 > 1 << 28 {
        return Err(Error::Usage(format!(
            "--width and --height must be at least 1 and at most 2^28 pixels together, found {width}x{height}"
        )));
    }
    Ok(())
}

fn accuracy(a: AccuracyArgs) -> Result<()> {
    let (accel, traversal) = traverse::resolve(a.accel.as_deref(), &a.traversal)?;
    let sweep = isocast::accuracy::Sweep {
        scenes: if a.scenes.is_empty() {
            BUILTIN.iter().map(|b| b.name.to_string()).collect()
        } else {
            a.scenes.clone()
        },
        refines: if a.refine.is_empty() {
            REFINE.iter().map(|r| r.refine).collect()
        } else {
            a.refine.clone()
        },
        samples: a.samples.clone(),
        normals: a.normal_method.clone(),
        accel,
        traversal,
        threads: a.threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        }),
        width: a.width,
        height: a.height,
        repeat: a.repeat,
    };
    check_size(a.width, a.height)?;
    check_writable(std::iter::once(&a.out).chain(&a.csv))?;
    let bar = indicatif::ProgressBar::new(sweep.combinations() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} (eta {eta})")
            .expect("a valid template"),
    );
    let rows = sweep.run(&LoadLimits::default(), |_, row| {
        bar.set_message(format!("{} {}", row.scene, row.method()));
        bar.inc(1);
    });
    bar.finish_and_clear();
    let rows = rows?;
    let machine = isocast::bench::Machine::here();
    let summary = isocast::accuracy::summarise(&rows);
    print!("{}", isocast::accuracy::markdown(&machine, &rows));
    println!(
        "\nOver all scenes (rays per second over the summed times; the worst scene's errors):\n"
    );
    print!("{}", isocast::accuracy::summary_markdown(&summary));
    let title = format!(
        "isocast: speed against accuracy, {} scene(s), {}x{}, {} thread(s), {}",
        sweep.scenes.len(),
        a.width,
        a.height,
        sweep.threads,
        machine.cpu
    );
    isocast::chart::draw(&a.out, &summary, &title)?;
    if let Some(p) = &a.csv {
        isocast::accuracy::write_csv(p, &rows)?;
    }
    Ok(())
}

/// [`isocast::error::check_writable`] for each of `paths`.
fn check_writable<'a>(paths: impl IntoIterator<Item = &'a PathBuf>) -> Result<()> {
    paths
        .into_iter()
        .try_for_each(|p| isocast::error::check_writable(p))
}

fn voxelize(a: VoxelizeArgs) -> Result<()> {
    use isocast::field::mesh;
    if !(2..=isocast::scene::MAX_DIM).contains(&a.resolution) {
        return Err(Error::Usage(format!(
            "--resolution: expected 2 to {} nodes, found {}",
            isocast::scene::MAX_DIM,
            a.resolution
        )));
    }
    if !(a.band.is_finite() && (mesh::MIN_BAND..=64.0).contains(&a.band)) {
        return Err(Error::Usage(format!(
            "--band: expected {} to 64 voxels, found {}",
            mesh::MIN_BAND,
            a.band
        )));
    }
    let v = mesh::voxelize::voxelize(
        &a.mesh,
        a.resolution,
        a.band,
        &a.out,
        a.encoding,
        a.max_memory.saturating_mul(1 << 20),
    )?;
    let g = &v.grid;
    println!(
        "{}: {} x {} x {} nodes, origin {:?}, spacing {}, {} triangles, {} band bricks; field {:.1} ms, write {:.1} ms",
        a.out.display(),
        g.dims.x,
        g.dims.y,
        g.dims.z,
        g.frame.origin.to_array(),
        g.frame.spacing.x,
        v.triangles,
        v.band_bricks,
        v.sdf_ms,
        v.write_ms
    );
    Ok(())
}

fn info(a: SceneArgs) -> Result<()> {
    let (scene, load_ms) = load(&a)?;
    let (accel, _) = traverse::resolve(a.accel.as_deref(), DEFAULT_TRAVERSAL)?;
    let opts = AccelOptions {
        leaf_cells: a.leaf_cells,
    };
    let (iso, build_ms) = isocast::build_within(&scene, accel, &opts, budget(&a))?;
    let g = &scene.grid;
    let names = scene.field_names();
    println!("scene        {}", scene.name);
    println!(
        "grid         {} x {} x {} nodes, origin {:?}, spacing {:?}, cell {}",
        g.dims.x,
        g.dims.y,
        g.dims.z,
        g.frame.origin.to_array(),
        g.frame.spacing.to_array(),
        g.cell
    );
    if !g.frame.is_axis_aligned() {
        // Spacing alone hides a rotated or sheared grid: each index axis's world step.
        let m = g.frame.matrix();
        let step = |a: usize| {
            let c = m.col(a);
            format!("({}, {}, {})", c.x, c.y, c.z)
        };
        println!(
            "axes         i {}, j {}, k {} (world step per node)",
            step(0),
            step(1),
            step(2)
        );
    }
    for f in &scene.fields {
        let kind = match &f.source {
            isocast::field::Source::Primitive(p) => p.kind().to_string(),
            isocast::field::Source::Volume(v) => format!("volume {:?}", v.dims.to_array()),
            isocast::field::Source::Vdb(v) => format!(
                "vdb grid \"{}\" ({}), {} leaves, {} active voxels, background {}",
                v.tree.name,
                v.tree.class,
                v.tree.leaf_count(),
                v.tree.active_voxels,
                v.tree.background
            ),
            isocast::field::Source::Mesh(m) => format!(
                "mesh {}, {} vertices, {} triangles, band {} voxels, {} band bricks of {}, {} bytes",
                m.path,
                m.vertices,
                m.sdf.triangles,
                m.band_voxels,
                m.sdf.band_bricks,
                m.sdf.brick_count(),
                m.sdf.memory_bytes()
            ),
        };
        println!("field        {:<10} {kind}, iso {}", f.name, f.iso);
    }
    println!("csg          {}", scene.csg.display(&names));
    let total = g.cells_per_axis();
    let total = total.x as u64 * total.y as u64 * total.z as u64;
    let cells = &iso.cells;
    println!(
        "cells        {} stored of {total} ({:.2}%)",
        cells.len(),
        100.0 * cells.len() as f64 / total as f64
    );
    for (f, slab) in cells.slabs.iter().enumerate() {
        println!(
            "slab         {:<10} {} cells",
            names[f],
            slab.len() / cells.block_len
        );
    }
    println!(
        "program ops  {} ({:.2} per cell)",
        cells.ops.len(),
        cells.ops.len() as f64 / cells.len().max(1) as f64
    );
    println!("accel        {}: {}", accel.name, iso.accel.describe());
    println!(
        "memory       {} bytes (cells {}, accel {})",
        cells.memory_bytes() + iso.accel.memory_bytes(),
        cells.memory_bytes(),
        iso.accel.memory_bytes()
    );
    println!("time         load {load_ms:.1} ms, build {build_ms:.1} ms");
    Ok(())
}

/// Loads, builds and renders on the `--threads` workers, so that no stage uses more cores than
/// asked for.
fn render(a: RenderArgs) -> Result<()> {
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    isocast::render::thread_pool(threads)?.install(|| render_with(a, threads))
}

fn render_with(a: RenderArgs, threads: usize) -> Result<()> {
    let (scene, load_ms) = load(&a.scene)?;
    let (accel, traversal) = traverse::resolve(a.scene.accel.as_deref(), &a.traversal)?;
    let (refine, normals, shade) = (a.refine, a.normal_method, a.shade);
    check_size(a.width, a.height)?;
    if a.background.min_element() < 0.0 || a.background.max_element() > 1.0 {
        return Err(Error::Usage(
            "--background components must be from 0 to 1".into(),
        ));
    }

    check_writable(
        std::iter::once(&a.out)
            .chain(&a.depth)
            .chain(&a.normals)
            .chain(&a.time_map),
    )?;

    let mut cam = scene
        .camera
        .clone()
        .unwrap_or_else(|| Camera::framing(&scene.grid, a.fov.unwrap_or(40.0)));
    if let Some(e) = a.eye {
        cam.eye = e;
    }
    if let Some(t) = a.target {
        cam.target = t;
    }
    if let Some(u) = a.up {
        cam.up = u;
    }
    if let Some(f) = a.fov {
        cam.fov_y = f;
    }
    cam.check()
        .map_err(|m| Error::Usage(format!("camera: {m}")))?;

    let accel_opts = AccelOptions {
        leaf_cells: a.scene.leaf_cells,
    };
    let (iso, build_ms) = isocast::build_within(&scene, accel, &accel_opts, budget(&a.scene))?;
    let camera = Camera::new(&cam, a.width, a.height);
    let lights = if scene.lights.is_empty() {
        vec![camera.default_light(cam.target)]
    } else {
        scene.lights.clone()
    };
    let opts = RenderOptions {
        width: a.width,
        height: a.height,
        traversal,
        settings: SampleSettings::new(a.samples, refine),
        normals,
        threads,
        shade,
        shadows: a.shadows,
        background: a.background.as_vec3(),
        keep_depth: a.depth.is_some(),
        keep_normals: a.normals.is_some(),
        keep_time: a.time_map.is_some(),
    };
    let frame = Renderer::new(&iso, &camera, &lights, &scene.material, &opts).render()?;

    let written = Instant::now();
    isocast::image::write_png(&a.out, frame.width, frame.height, &frame.rgb)?;
    if let Some(p) = &a.depth {
        isocast::image::write_pfm(p, frame.width, frame.height, 1, &frame.depth)?;
    }
    if let Some(p) = &a.normals {
        let flat: Vec<f32> = frame.normals.iter().flatten().copied().collect();
        isocast::image::write_pfm(p, frame.width, frame.height, 3, &flat)?;
    }
    if let Some(p) = &a.time_map {
        isocast::image::write_pfm(p, frame.width, frame.height, 1, &frame.time)?;
    }
    let write_ms = written.elapsed().as_secs_f64() * 1e3;
    if a.stats {
        let rays = a.width as u64 * a.height as u64;
        let shape = iso.accel.shape();
        let stats = serde_json::json!({
            "scene": scene.name,
            "width": a.width,
            "height": a.height,
            "rays": rays,
            "hits": frame.hits,
            "fields": scene.fields.len(),
            "cells": iso.cells.len(),
            "accel": accel.name,
            "cell_bytes": iso.cells.memory_bytes(),
            "accel_bytes": iso.accel.memory_bytes(),
            "memory_bytes": iso.cells.memory_bytes() + iso.accel.memory_bytes(),
            "tree_nodes": shape.nodes,
            "tree_depth": shape.depth,
            "leaf_cells": shape.leaf_cells,
            "load_ms": load_ms,
            "build_ms": build_ms,
            "render_ms": frame.render_ms,
            "write_ms": write_ms,
            "mrays_per_s": rays as f64 / (frame.render_ms * 1e3).max(1e-9),
            "threads": threads,
            "traversal": traversal.name,
            "refine": refine.name(),
            "samples": a.samples,
            "normals": normals.name(),
            "shadows": a.shadows,
        });
        let mut stats = stats;
        if isocast::stats::Counters::ENABLED {
            // Work per traced ray (rays that meet the grid box), with the `stats` feature.
            let c = frame.counters;
            let per = |x: u64| x as f64 / c.rays.max(1) as f64;
            stats["traced_rays"] = c.rays.into();
            stats["nodes_per_ray"] = per(c.nodes).into();
            stats["cells_per_ray"] = per(c.cells).into();
            stats["samples_per_ray"] = per(c.samples).into();
            stats["lanes_per_packet_step"] =
                (c.active_lanes as f64 / c.packet_steps.max(1) as f64).into();
        }
        println!("{stats}");
    }
    Ok(())
}
