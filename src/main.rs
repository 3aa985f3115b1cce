//! The `slicemap-ao` command line: one host of the library among others.

use anyhow::{bail, Result};
use clap::{Parser, Subcommand};
use glam::DVec3;
use slicemap_ao::tooling::animation::{self, AnimationDesc};
use slicemap_ao::tooling::baselines::gtao::GtaoParams;
use slicemap_ao::tooling::baselines::ssao::SsaoParams;
use slicemap_ao::tooling::compare;
use slicemap_ao::tooling::host::{floor_on_a_face_by_default, HostOptions};
use slicemap_ao::tooling::open_world::{self, OpenWorldReference};
use slicemap_ao::tooling::reference::sparse::SparseOptions;
use slicemap_ao::tooling::report::{self, ReportPlan, Score};
use slicemap_ao::tooling::scene::ThinRule;
use slicemap_ao::tooling::{Camera, Method, QueryPoint, QueryValue, Scene, Settings, SlicemapAo};
use slicemap_ao::{
    AoScale, CascadeDesc, Context, ContextDesc, Estimator, Pass, PassTimings, SliceGrid,
    SlicemapLayout, ValidationLog,
};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "slicemap-ao",
    version,
    about = "Ambient occlusion from a solid slicemap (Cox and Kautz), in Vulkan"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render the AO of a scene to a 16-bit grayscale PNG (65535 = unoccluded).
    Render(RenderArgs),
    /// Move one object of a scene along a circle, frame after frame: per-frame pass timings,
    /// flicker, and the saving of caching the static objects.
    Animate(AnimateArgs),
    /// Sweep every method's cost parameters over the built-in scenes and write the error
    /// against GPU time: report.csv, report.md, error_vs_time.png and a PNG per scene.
    Report(ReportArgs),
    /// The AO pass's cost against GTAO 3x3 and SSAO 16 in one run: every configuration on one
    /// context, frame by frame in turn; medians of per-round ratios to GTAO.
    Compare(CompareArgs),
    /// Score one view of a large scene (e.g. builtin:city2km) for the volumetric method and
    /// the screen-space baselines against the reference of the estimator's quantity (the
    /// sparse exact one for the sphere, ray-traced AO for the cosine estimator): E = sum
    /// |AO - ref| / sum (1 - ref) over the image and within 20 R, and the darkening beyond
    /// 200 R.
    OpenWorld(OpenWorldArgs),
}

#[derive(clap::Args)]
struct OpenWorldArgs {
    #[command(flatten)]
    common: SceneArgs,
    /// Timed frames per method after two warm-up frames (medians).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
    frames: u32,
    /// Columns per R of the sparse exact reference (the sphere estimator's).
    #[arg(long, default_value_t = 16.0)]
    columns_per_radius: f64,
    /// Rays a pixel of the ray-traced reference (the cosine estimator's: cosine-weighted
    /// visibility within 2R).
    #[arg(long, default_value_t = open_world::RAY_TRACED_RAYS, value_parser = clap::value_parser!(u32).range(1..=65536))]
    rays: u32,
}

#[derive(clap::Args)]
struct CompareArgs {
    #[command(flatten)]
    common: SceneArgs,
    /// Rounds: each renders one frame of every configuration.
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u32).range(1..=1000))]
    rounds: u32,
    /// Slicemap layouts to time at full resolution, comma-separated (the --layout one is
    /// always timed, at full and half resolution).
    #[arg(long, value_delimiter = ',')]
    layouts: Vec<String>,
    /// Also time the --layout one at full resolution with bent normals (RGBA16F).
    #[arg(long)]
    bent_normals: bool,
}

#[derive(clap::Args)]
struct ReportArgs {
    /// Tiny images and a few configurations (seconds on lavapipe).
    #[arg(long)]
    quick: bool,
    /// Output directory (created if missing).
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Run under VK_LAYER_KHRONOS_validation; any message fails the run (exit code 3).
    #[arg(long)]
    validate: bool,
}

/// What every subcommand renders: the scene, the camera, the image and the grid.
#[derive(clap::Args)]
struct SceneArgs {
    /// An OBJ file (each `o` a closed solid or a surface), a glTF file (.gltf or .glb: each
    /// triangle primitive of the default scene an object) or builtin:NAME (default, plane,
    /// wall, many, city2km, and the report's offscreen, floating-plate, thin-walls,
    /// thin-plates, room).
    #[arg(long, default_value = "builtin:default")]
    scene: String,
    /// How closed solids thinner than a voxel are voxelized: jittered-centres (the product:
    /// the thickened mid-surface at jittered voxel centres), voxel-centres (parity fill alone,
    /// the paper's rule) or faces (every voxel the faces meet, as an open mesh).
    #[arg(long, value_enum, default_value_t = ThinRuleArg::JitteredCentres)]
    thin_rule: ThinRuleArg,
    /// What the volumetric method estimates: cosine (the cosine-weighted visibility within 2R
    /// that ray-traced AO computes) or sphere (the paper's tangent-sphere empty fraction, the
    /// bytes layout's only one).
    #[arg(long, value_enum, default_value_t = EstimatorArg::Cosine)]
    estimator: EstimatorArg,
    /// Directions per pixel of the cosine estimator, 1 to 64 (each 4x4 block of pixels marches
    /// sixteen interleaved sets of this many, which the upsample pass averages; 2x2 blocks and
    /// four sets at half resolution).
    #[arg(long, default_value_t = Estimator::DEFAULT_DIRECTIONS, value_parser = clap::value_parser!(u32).range(1..=64))]
    directions: u32,
    /// Camera position, X,Y,Z (default: the scene's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    eye: Option<DVec3>,
    /// Point the camera looks at, X,Y,Z (default: the scene's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    target: Option<DVec3>,
    /// Camera up direction, X,Y,Z (default: the scene's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    up: Option<DVec3>,
    /// Vertical field of view in degrees (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    fovy: Option<f64>,
    /// Orthographic projection, HEIGHT world units tall (width by the aspect); --fovy is then
    /// ignored.
    #[arg(long, value_name = "HEIGHT", allow_hyphen_values = true)]
    ortho: Option<f64>,
    /// Image size, WxH.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    size: (u32, u32),
    /// Tangent-sphere radius R in world units (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    radius: Option<f64>,
    /// Voxels per radius K: the voxel edge is R / K.
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    voxels_per_radius: f64,
    /// AO resolution: 1, or 0.5 (half width and height, then a depth- and normal-aware
    /// upsample).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    ao_scale: f32,
    /// Slicemap layout the AO pass reads: bricks4x2 (the default, the fastest measured),
    /// bricks2x2, bricks4x4, or bytes (the first layout, kept as the reference).
    #[arg(long, default_value = "bricks4x2")]
    layout: String,
    /// GPU memory for all slicemap images and buffers, MiB: a scene whose single grid fits
    /// keeps it; a larger one gets camera-centred cascade levels that fit (the grid follows
    /// --eye).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..=1048576))]
    grid_budget_mib: u64,
    /// Force a cascade of this many levels (1 to 6), even for a scene that fits one grid.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=6))]
    levels: Option<u32>,
    /// Where cascade levels sit along the depth axis: "view" (over what the frame sees, the
    /// nearest first) or "eye" (centred on the eye).
    #[arg(long, default_value = "view", value_parser = ["view", "eye"])]
    cascade_placement: String,
    /// Where the finest voxels' faces lie along the depth axis: "centred" (the grid centred on
    /// the scene's box) or "floor" (a face on the scene's plane of most area across it, among
    /// its closed solids: the floor, voxelized at its exact height). Default: floor for the
    /// sphere estimator, centred for the cosine estimator.
    #[arg(long, value_parser = ["centred", "floor"])]
    lattice_planes: Option<String>,
    /// Run under VK_LAYER_KHRONOS_validation with synchronization validation; any message
    /// fails the run (exit code 3).
    #[arg(long)]
    validate: bool,
    /// Print one JSON object on stdout instead of the text summary.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct RenderArgs {
    #[command(flatten)]
    common: SceneArgs,
    /// AO method: the slicemap's tangent sphere, or a screen-space baseline on the same
    /// G-buffer.
    #[arg(long, value_enum, default_value_t = MethodArg::Volumetric)]
    method: MethodArg,
    /// SSAO kernel samples per pixel.
    #[arg(long, default_value_t = SsaoParams::default().samples)]
    ssao_samples: u32,
    /// GTAO slices (screen-space directions) per pixel.
    #[arg(long, default_value_t = GtaoParams::default().slices)]
    gtao_slices: u32,
    /// GTAO depth samples per side of each slice.
    #[arg(long, default_value_t = GtaoParams::default().steps)]
    gtao_steps: u32,
    /// Passes of XeGTAO's spatial denoiser after GTAO: 1 (on) or 0 (off).
    #[arg(long, default_value_t = GtaoParams::default().denoise_passes)]
    gtao_denoise: u32,
    /// Output file: the AO as a PNG (default ao.png), or with --query-points the queries'
    /// CSV (FILE.csv; without --out the CSV goes to stdout).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Timed frames after two warm-up frames (lavapipe compiles pipelines on first use);
    /// per-pass timings are the median over them.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    frames: u32,
    /// Render one more frame with the instrumented AO shader and report the mean slicemap
    /// texel loads per shaded pixel (the timed frames stay uninstrumented).
    #[arg(long)]
    count_loads: bool,
    /// Also write the bent normals (world space: the unit vector to the centroid of the
    /// tangent sphere's empty part, or with the cosine estimator the mean unblocked direction) to this 16-bit RGB PNG, channel = (b * 0.5 + 0.5) * 65535,
    /// background (0, 0, 0). Volumetric method, brick layout, --ao-scale 1.
    #[arg(long, value_name = "FILE.png")]
    bent_normals: Option<PathBuf>,
    /// Multi-bounce (Jimenez et al. 2016): brighten the AO for surfaces of this albedo, 0 to 1.
    /// Volumetric method.
    #[arg(long, value_name = "A", allow_hyphen_values = true)]
    albedo: Option<f32>,
    /// Score the image against the exact volumetric reference (the tangent sphere's empty
    /// fraction against the true meshes, on the CPU) and, on a second line, against ray-traced
    /// AO (cosine-weighted visibility within 2R): MAE, p99 and bias over the pixels off
    /// silhouettes. Scenes up to about 60 R across.
    #[arg(long)]
    score: bool,
    /// Query the AO at world points in the rendered frame, through the host-shader queries
    /// (glsl/include/slicemap_ao.glsl), and write a CSV instead of the PNG. Each row of
    /// FILE.csv is x,y,z (a point query, slicemap_ao_point) or x,y,z,nx,ny,nz (a surface
    /// query, slicemap_ao with that normal, and slicemap_bent_normal); an optional first row
    /// of names (x,y,z,nx,ny,nz) is a header; blank lines and lines starting with # are
    /// skipped; at most 2^24 rows. The output, to --out FILE.csv or else to stdout (the text
    /// summary then goes to stderr), is x,y,z,nx,ny,nz,ao,bnx,bny,bnz: one row per input row,
    /// in order, empty normal and bent-normal fields for point queries. Volumetric method,
    /// brick layout.
    #[arg(long, value_name = "FILE.csv")]
    query_points: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ThinRuleArg {
    JitteredCentres,
    VoxelCentres,
    Faces,
}

impl From<ThinRuleArg> for ThinRule {
    fn from(rule: ThinRuleArg) -> Self {
        match rule {
            ThinRuleArg::JitteredCentres => ThinRule::JitteredCentres,
            ThinRuleArg::VoxelCentres => ThinRule::VoxelCentres,
            ThinRuleArg::Faces => ThinRule::Faces,
        }
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum EstimatorArg {
    Cosine,
    Sphere,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Volumetric,
    Ssao,
    Gtao,
}

impl RenderArgs {
    fn method(&self) -> Method {
        match self.method {
            MethodArg::Volumetric => Method::Volumetric,
            MethodArg::Ssao => Method::Ssao(SsaoParams {
                samples: self.ssao_samples,
            }),
            MethodArg::Gtao => Method::Gtao(GtaoParams {
                slices: self.gtao_slices,
                steps: self.gtao_steps,
                denoise_passes: self.gtao_denoise,
            }),
        }
    }
}

#[derive(clap::Args)]
struct AnimateArgs {
    #[command(flatten)]
    common: SceneArgs,
    /// Timed frames (after two warm-up frames); the object makes one turn over them.
    #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u32).range(2..=100000))]
    frames: u32,
    /// Index of the object that moves (default: the last one of the scene).
    #[arg(long)]
    moving: Option<usize>,
    /// The share of the scene's objects that move each frame (0 to 1, evenly spread over the
    /// objects, all on the same path) instead of the one --moving object.
    #[arg(long, value_name = "F")]
    dynamic_share: Option<f64>,
    /// Objects removed from the module and added again every frame (evenly spread over the
    /// static objects), their calls counted in "record_cpu_ms".
    #[arg(long, value_name = "N", default_value_t = 0)]
    churn: usize,
    /// --churn takes the moving objects (--dynamic-share's) instead of the static ones.
    #[arg(long)]
    churn_dynamic: bool,
    /// Radius of its circular path, world units (default: a tenth of the scene's diagonal).
    #[arg(long, allow_hyphen_values = true)]
    path_radius: Option<f64>,
    /// Frames of the comparison run with every object voxelized every frame (with
    /// --camera-step: frames voxelizing every level from scratch, for "full_voxelize_ms").
    #[arg(long, default_value_t = 10)]
    uncached_frames: u32,
    /// Move the eye and target by DX,DY,DZ every frame instead of moving an object; the scene
    /// stays static (the cascade levels scroll).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, value_name = "DX,DY,DZ")]
    camera_step: Option<DVec3>,
    /// Turn the camera by DEGREES a frame about its up direction (with or without
    /// --camera-step); the scene stays static.
    #[arg(long, value_name = "DEGREES", allow_hyphen_values = true)]
    camera_turn: Option<f64>,
}

fn parse_vec3(s: &str) -> Result<DVec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|c| c.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected X,Y,Z, got '{s}'"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(DVec3::new(*x, *y, *z)),
        [_, _, _] => Err(format!("coordinates must be finite, got '{s}'")),
        _ => Err(format!(
            "expected three comma-separated numbers X,Y,Z, got '{s}'"
        )),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got '{s}'"))?;
    let bad = || format!("expected WxH with positive integers, got '{s}'");
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(format!("image size must be at least 1x1, got '{s}'"));
    }
    Ok((w, h))
}

fn main() {
    // Like any Unix filter: a closed pipe (`slicemap-ao render | head -1`) ends the process
    // quietly instead of making println! panic.
    // SAFETY: restoring the default disposition of one signal, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e)
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) =>
        {
            let _ = e.print();
            return;
        }
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            std::process::exit(2);
        }
        Err(e) => {
            // One line: clap's first line, without its usage block.
            let text = e.render().to_string();
            eprintln!("{}", text.lines().next().unwrap_or("error: bad arguments"));
            std::process::exit(2);
        }
    };
    let result = match cli.command {
        Command::Render(args) => render(&args),
        Command::Animate(args) => animate(&args),
        Command::Report(args) => report(&args),
        Command::Compare(args) => compare(&args),
        Command::OpenWorld(args) => open_world(&args),
    };
    let code = match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            1
        }
    };
    std::process::exit(code);
}

impl SceneArgs {
    /// The scene, camera and settings the arguments describe, checked before any GPU work.
    fn resolve(&self) -> Result<(Scene, Camera, Settings)> {
        let scene = Scene {
            thin_rule: self.thin_rule.into(),
            ..Scene::from_arg(&self.scene)?
        };
        let d = scene.defaults;
        let default = d.camera();
        let camera = Camera {
            eye: self.eye.unwrap_or(default.eye),
            target: self.target.unwrap_or(default.target),
            up: self.up.unwrap_or(default.up),
            fovy_degrees: self.fovy.unwrap_or(default.fovy_degrees),
            ortho_height: self.ortho,
        };
        camera.validate()?;
        let radius = self.radius.unwrap_or(d.radius);
        if !(radius.is_finite() && radius > 0.0) {
            bail!("--radius must be a positive number, got {radius}");
        }
        let settings = Settings {
            radius,
            voxels_per_radius: self.voxels_per_radius,
            width: self.size.0,
            height: self.size.1,
        };
        let scale = AoScale::from_factor(self.ao_scale)
            .map_err(|_| anyhow::anyhow!("--ao-scale must be 1 or 0.5, got {}", self.ao_scale))?;
        let layout = SlicemapLayout::from_name(&self.layout)?;
        if scale == AoScale::Half && layout.brick().is_none() {
            bail!("--ao-scale 0.5 needs a brick layout, not {}", layout.name());
        }
        Ok((scene, camera, settings))
    }

    /// The module's layout, AO scale and (with `count_loads`) load counter.
    fn host_options(&self, count_loads: bool) -> Result<HostOptions> {
        Ok(HostOptions {
            layout: SlicemapLayout::from_name(&self.layout)?,
            ao_scale: AoScale::from_factor(self.ao_scale)?,
            count_loads,
            cascade: CascadeDesc {
                budget_bytes: self.grid_budget_mib << 20,
                levels: self.levels,
                follow_view: self.cascade_placement == "view",
            },
            estimator: self.estimator(),
            lattice_planes: self.floor_on_a_face(),
            ..HostOptions::default()
        })
    }

    fn context(&self) -> Result<(Arc<Context>, Option<Arc<ValidationLog>>)> {
        let ctx = Context::new(&ContextDesc {
            validate: self.validate,
        })?;
        let log = ctx.validation();
        Ok((ctx, log))
    }

    /// The estimator `--estimator` and `--directions` name.
    fn estimator(&self) -> Estimator {
        match self.estimator {
            EstimatorArg::Sphere => Estimator::Sphere,
            EstimatorArg::Cosine => Estimator::Cosine {
                directions: self.directions,
            },
        }
    }

    /// Whether the finest voxels put a face on the floor: `--lattice-planes`, or the
    /// estimator's default.
    fn floor_on_a_face(&self) -> bool {
        match self.lattice_planes.as_deref() {
            Some(planes) => planes == "floor",
            None => floor_on_a_face_by_default(self.estimator()),
        }
    }

    /// The `"estimator"`, `"directions"` and `"lattice_planes"` keys of `--json` (directions
    /// null for the sphere; the lattice planes as chosen, "floor" or "centred").
    fn estimator_json(&self, json: &mut serde_json::Value) {
        let e = self.estimator();
        json["estimator"] = e.name().into();
        json["directions"] = e.directions().into();
        json["lattice_planes"] = if self.floor_on_a_face() {
            "floor"
        } else {
            "centred"
        }
        .into();
    }

    /// The `--thin-rule` value, as typed.
    fn thin_rule_name(&self) -> String {
        use clap::ValueEnum;
        self.thin_rule
            .to_possible_value()
            .map_or_else(String::new, |v| v.get_name().to_string())
    }

    fn summary(&self, device: &str, grid: &SliceGrid) -> String {
        format!(
            "{} on {device}: {}x{} pixels, grid {}x{}x{} voxels of {:.4} (depth {}, {} attachment{})",
            self.scene,
            self.size.0,
            self.size.1,
            grid.dims[0],
            grid.dims[1],
            grid.dims[2],
            grid.voxel,
            grid.depth_axis_name(),
            grid.attachments(),
            if grid.attachments() == 1 { "" } else { "s" }
        )
    }
}

fn passes_json(t: &PassTimings) -> serde_json::Value {
    Pass::ALL
        .iter()
        .map(|p| (p.name().to_string(), t.ms(*p).into()))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// The `"grid"` object: level 0's grid (the single grid) at the top, as before cascades, and
/// every level (one entry for a single grid).
fn grid_json(levels: &[SliceGrid], layout: &str, memory_bytes: u64) -> serde_json::Value {
    let level = |g: &SliceGrid| {
        serde_json::json!({
            "dims": g.dims,
            "voxel": g.voxel,
            "origin": g.origin.to_array(),
            "depth_axis": g.depth_axis_name(),
        })
    };
    let grid = levels.first().copied().unwrap_or(SliceGrid {
        origin: glam::DVec3::ZERO,
        voxel: 0.0,
        dims: [0; 3],
        depth_axis: 0,
    });
    serde_json::json!({
        "dims": grid.dims,
        "voxel": grid.voxel,
        "depth_axis": grid.depth_axis_name(),
        "attachments": grid.attachments(),
        "layout": layout,
        "memory_bytes": memory_bytes,
        "levels": levels.iter().map(level).collect::<Vec<_>>(),
    })
}

/// Prints what validation reported (after every Vulkan object is gone: leaks are reported at
/// device destruction) and returns the exit code: 0, or 3 when it reported anything.
fn finish_validation(
    log: Option<&ValidationLog>,
    json: bool,
    text: bool,
) -> (serde_json::Value, i32) {
    let counts = log.map(|l| l.counts()).unwrap_or_default();
    if let Some(log) = log {
        let messages = log.messages();
        const SHOWN: usize = 8;
        for m in messages.iter().take(SHOWN) {
            eprintln!("validation: [{}] {}", m.id_name, m.text);
        }
        if messages.len() > SHOWN {
            eprintln!("validation: ... and {} more", messages.len() - SHOWN);
        }
        if text && !json {
            println!(
                "validation: {} errors, {} warnings",
                counts.errors, counts.warnings
            );
        }
    }
    let code = if counts.errors + counts.warnings > 0 {
        3
    } else {
        0
    };
    (
        serde_json::json!({ "errors": counts.errors, "warnings": counts.warnings }),
        code,
    )
}

fn render(args: &RenderArgs) -> Result<i32> {
    let c = &args.common;
    let (scene, camera, settings) = c.resolve()?;
    let method = args.method();
    method.validate()?;
    // With --query-points the output is the queries' CSV, to --out or else to stdout (the text
    // summary then goes to stderr).
    if args.query_points.is_some() {
        if !method.uses_slicemap() {
            bail!("--query-points needs --method volumetric: the queries read the slicemap");
        }
        if SlicemapLayout::from_name(&c.layout)?.brick().is_none() {
            bail!(
                "--query-points needs a brick layout: the queries read bricks, not {}",
                c.layout
            );
        }
        if let Some(out) = &args.out {
            check_output_path(out, "csv")?;
        } else if c.json {
            bail!("--query-points without --out writes its CSV to stdout, which --json would share: give --out FILE.csv");
        }
    }
    let png_out = args.out.clone().unwrap_or_else(|| PathBuf::from("ao.png"));
    if args.query_points.is_none() {
        check_output_path(&png_out, "png")?;
    }
    let to_stderr = args.query_points.is_some() && args.out.is_none();
    // The text summary: on stdout, except when stdout carries the queries' CSV.
    macro_rules! say {
        ($($t:tt)*) => {
            if to_stderr {
                eprintln!($($t)*)
            } else {
                println!($($t)*)
            }
        };
    }
    if let Some(path) = &args.bent_normals {
        check_output_path(path, "png")?;
        if !method.uses_slicemap() {
            bail!("--bent-normals needs --method volumetric");
        }
        if args.count_loads {
            bail!("--bent-normals and --count-loads: the instrumented variant writes no bent normals; run them apart");
        }
    }
    if let Some(albedo) = args.albedo {
        if !method.uses_slicemap() {
            bail!("--albedo needs --method volumetric");
        }
        if !(0.0..=1.0).contains(&albedo) {
            bail!("--albedo must be in [0, 1], got {albedo}");
        }
    }
    if args.score {
        report::check_exact_score(&scene, settings.radius)?;
    }
    // The queries' rows, read before any GPU work.
    let queries = match &args.query_points {
        Some(path) => Some(read_query_points(path)?),
        None => None,
    };
    let (ctx, log) = c.context()?;
    let device = ctx.device_name();
    let count = args.count_loads && method.uses_slicemap();
    let options = HostOptions {
        bent_normal_format: args
            .bent_normals
            .as_ref()
            .map(|_| ash::vk::Format::R16G16B16A16_SFLOAT),
        albedo: args.albedo,
        ..c.host_options(count)?
    };
    let (ao, bent, timings, grid, loads, memory, values) = {
        let mut renderer =
            SlicemapAo::with_method_and_options(&ctx, &scene, settings, method, options)?;
        let (ao, timings) = renderer.measure(&camera, args.frames)?;
        // One more frame, the same view, with the queries run after its AO.
        let values = match &queries {
            Some(rows) => {
                let points: Vec<QueryPoint> = rows.iter().map(QueryRow::point).collect();
                Some(renderer.render_and_query(&camera, &points)?.1)
            }
            None => None,
        };
        let bent = match &args.bent_normals {
            Some(_) => Some(renderer.read_bent_normals()?),
            None => None,
        };
        let loads = if count {
            Some(renderer.count_loads(&camera)?.0.per_pixel())
        } else {
            None
        };
        let memory = renderer.module().slicemap_bytes();
        (
            ao,
            bent,
            timings,
            renderer.module().level_grids(),
            loads,
            memory,
            values,
        )
    };
    let levels = grid;
    let grid = levels[0];
    let surfaces = scene.surface_names(&grid);
    drop(ctx);
    let score = if args.score {
        let (w, h) = (settings.width, settings.height);
        Some(report::scores(&scene, &camera, w, h, settings.radius, &ao)?)
    } else {
        None
    };
    match (&queries, &values) {
        (Some(rows), Some(values)) => write_query_csv(args.out.as_deref(), rows, values)?,
        _ => slicemap_ao::tooling::png::write_ao(&png_out, settings.width, settings.height, &ao)?,
    }
    if let (Some(path), Some(bent)) = (&args.bent_normals, &bent) {
        slicemap_ao::tooling::png::write_bent_normals(path, settings.width, settings.height, bent)?;
    }
    if !c.json {
        say!("{} ({})", c.summary(&device, &grid), method.name());
        if levels.len() > 1 {
            say!(
                "  {} cascade levels of {}x{}x{} voxels, voxels {:.4} to {:.4}; slicemap memory {:.1} MiB",
                levels.len(),
                grid.dims[0],
                grid.dims[1],
                grid.dims[2],
                grid.voxel,
                levels[levels.len() - 1].voxel,
                memory as f64 / (1u64 << 20) as f64
            );
        }
        if !surfaces.is_empty() {
            say!(
                "voxelized as surfaces (open or thinner than a voxel, not filled): {}",
                surfaces.join(", ")
            );
        }
        for p in Pass::ALL {
            say!("  {:<9} {:8.3} ms", p.name(), timings.ms(p));
        }
        say!("  {:<9} {:8.3} ms", "total", timings.total());
        if let Some(l) = loads {
            say!(
                "  slicemap loads: {l:.2} per shaded pixel ({} layout)",
                options.layout.name()
            );
        }
        if let Some(scores) = score {
            for (name, score) in [
                ("the exact volumetric reference", scores.exact),
                ("ray-traced AO", scores.ray_traced),
            ] {
                match score {
                    Score {
                        pixels,
                        stats: Some(e),
                    } => say!(
                        "  against {name}, {pixels} pixels off silhouettes: MAE {:.5}, p99 {:.5}, bias {:+.5}",
                        e.mae, e.p99, e.bias
                    ),
                    Score { stats: None, .. } => {
                        say!("  against {name}: no pixel off silhouettes")
                    }
                }
            }
        }
    }
    let (validation, code) = finish_validation(log.as_deref(), c.json, c.validate && !to_stderr);
    if to_stderr && c.validate {
        eprintln!(
            "validation: {} errors, {} warnings",
            validation["errors"], validation["warnings"]
        );
    }
    if c.json {
        let mut json = serde_json::json!({ "method": method.name(), "passes": passes_json(&timings), "grid": grid_json(&levels, options.layout.name(), memory), "validation": validation, "surfaces": surfaces });
        if let Some(rows) = &queries {
            json["query_points"] = rows.len().into();
        }
        if let Some(l) = loads {
            json["ao_loads_per_pixel"] = l.into();
        }
        if let Some(scores) = score {
            let score_json = |reference: &str, score: Score| {
                serde_json::json!({
                    "reference": reference,
                    "pixels": score.pixels,
                    "mae": score.stats.map(|e| e.mae),
                    "rmse": score.stats.map(|e| e.rmse),
                    "p99": score.stats.map(|e| e.p99),
                    "bias": score.stats.map(|e| e.bias),
                })
            };
            json["score"] = score_json("exact volumetric", scores.exact);
            json["score_ray_traced"] = score_json("ray-traced", scores.ray_traced);
        }
        c.estimator_json(&mut json);
        json["thin_rule"] = c.thin_rule_name().into();
        println!("{json}");
    } else {
        match (&queries, &args.out) {
            (Some(rows), Some(out)) => {
                say!("wrote {} ({} query points)", out.display(), rows.len())
            }
            (Some(_), None) => {}
            (None, _) => say!("wrote {}", png_out.display()),
        }
        if let Some(path) = &args.bent_normals {
            say!("wrote {}", path.display());
        }
    }
    Ok(code)
}

fn animate(args: &AnimateArgs) -> Result<i32> {
    let c = &args.common;
    let (scene, camera, settings) = c.resolve()?;
    let moving = args.moving.unwrap_or(scene.objects.len() - 1);
    let path_radius = args.path_radius.unwrap_or(scene.bounds().diagonal() * 0.1);
    if !(path_radius.is_finite() && path_radius >= 0.0) {
        bail!("--path-radius must be a non-negative number, got {path_radius}");
    }
    let desc = AnimationDesc {
        frames: args.frames,
        moving,
        dynamic_share: args.dynamic_share,
        churn: args.churn,
        churn_dynamic: args.churn_dynamic,
        path_radius,
        uncached_frames: args.uncached_frames,
        camera_step: args.camera_step,
        camera_turn_degrees: args.camera_turn,
        options: c.host_options(false)?,
    };
    let (ctx, log) = c.context()?;
    let device = ctx.device_name();
    let report = animation::run(&ctx, &scene, &camera, settings, &desc)?;
    let grid = report.grid;
    drop(ctx);
    let median = report.median();
    let saving = report
        .voxelize_uncached
        .map(|u| 1.0 - report.voxelize_cached / u);
    if !c.json {
        println!("{}", c.summary(&device, &grid));
        let camera_moves = args.camera_step.is_some() || args.camera_turn.is_some();
        if camera_moves {
            println!(
                "the camera moves by {} and turns by {} degrees a frame through the static scene; {} frames, {} level(s)",
                args.camera_step.unwrap_or(DVec3::ZERO),
                args.camera_turn.unwrap_or(0.0),
                args.frames,
                report.levels.len()
            );
        } else if let Some(share) = args.dynamic_share {
            println!(
                "a share {share} of the {} objects moves on a circle of radius {path_radius:.3}; {} frames",
                scene.objects.len(),
                args.frames
            );
        } else {
            println!(
                "object {moving} ('{}') moves on a circle of radius {path_radius:.3}; {} frames",
                scene.objects[moving].name, args.frames
            );
        }
        for p in Pass::ALL {
            println!("  {:<9} {:8.3} ms (median)", p.name(), median.ms(p));
        }
        let flicker_pixels = if camera_moves {
            "that see the same surface point (reprojected, within 0.02 R)"
        } else {
            "whose surface did not move"
        };
        println!(
            "  flicker   {:.5} mean |dAO| per frame over pixels {flicker_pixels}",
            report.mean_flicker()
        );
        if let (Some(u), Some(s)) = (report.voxelize_uncached, saving) {
            println!(
                "  voxelize  {:.3} ms with static objects cached, {u:.3} ms with all {} objects every frame: {:.0}% saved",
                report.voxelize_cached,
                scene.objects.len(),
                100.0 * s
            );
        }
        if let Some(full) = report.full_voxelize_ms {
            let times: Vec<f64> = report.frames.iter().map(|t| t.ms(Pass::Voxelize)).collect();
            let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
            let worst = times.iter().cloned().fold(0.0, f64::max);
            println!(
                "  voxelize  {:.3} ms per frame (median; mean {mean:.3}, worst {worst:.3}) against {full:.3} ms voxelizing every level from scratch: {:.3}x",
                report.voxelize_cached,
                report.voxelize_cached / full
            );
        }
        if let Some(ms) = report.median_record_cpu_ms() {
            println!("  record    {ms:.3} ms of CPU for the module's recording calls (median)");
        }
        println!(
            "  memory    {} KiB resident after warm-up, {} KiB at the end",
            report.rss_start_kib, report.rss_end_kib
        );
    }
    let (validation, code) = finish_validation(log.as_deref(), c.json, c.validate);
    if c.json {
        let per_frame: Vec<serde_json::Value> = report.frames.iter().map(passes_json).collect();
        let mut json = serde_json::json!({
                "frames": per_frame,
                "median": passes_json(&median),
                "record_cpu_ms": report.median_record_cpu_ms(),
                "churn": { "objects": args.churn, "dynamic": args.churn_dynamic },
                "flicker": { "mean": report.mean_flicker(), "per_frame": report.flicker },
                "static_cache": {
                    "voxelize_ms": report.voxelize_cached,
                    "voxelize_ms_all_dynamic": report.voxelize_uncached,
                    "saving": saving,
                },
                "memory": { "rss_start_kib": report.rss_start_kib, "rss_end_kib": report.rss_end_kib },
                "grid": grid_json(&report.levels, desc.options.layout.name(), report.memory_bytes),
                "full_voxelize_ms": report.full_voxelize_ms,
                "camera_step": args.camera_step.map(|s| s.to_array()),
                "camera_turn_degrees": args.camera_turn,
                "validation": validation,
        });
        c.estimator_json(&mut json);
        println!("{json}");
    }
    Ok(code)
}

fn open_world(args: &OpenWorldArgs) -> Result<i32> {
    let c = &args.common;
    let (scene, camera, settings) = c.resolve()?;
    if !(args.columns_per_radius.is_finite() && (1.0..=64.0).contains(&args.columns_per_radius)) {
        bail!(
            "--columns-per-radius must be between 1 and 64, got {}",
            args.columns_per_radius
        );
    }
    let methods = [
        Method::Volumetric,
        Method::Gtao(GtaoParams::default()),
        Method::Ssao(SsaoParams::default()),
    ];
    let exact = SparseOptions {
        columns_per_radius: args.columns_per_radius,
        progress: !c.json,
        ..SparseOptions::default()
    };
    // Each estimator is scored against its own quantity.
    let reference = OpenWorldReference::for_estimator(c.estimator(), exact, args.rays);
    let (ctx, log) = c.context()?;
    let device = ctx.device_name();
    let rows = open_world::evaluate(
        &ctx,
        &scene,
        &camera,
        settings,
        &methods,
        c.host_options(false)?,
        args.frames,
        &reference,
    )?;
    drop(ctx);
    let (validation, code) = finish_validation(log.as_deref(), c.json, c.validate);
    let layout = c.host_options(false)?.layout;
    if c.json {
        let rows: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                let e = &r.error;
                let mut row = serde_json::json!({
                    "method": r.method,
                    "e_image": e.e_image,
                    "e_near": e.e_near,
                    "far_darkening": e.far_darkening,
                    "reference_occlusion": e.reference_occlusion,
                    "pixels": e.pixels,
                    "near_pixels": e.near_pixels,
                    "far_unoccluded_pixels": e.far_unoccluded_pixels,
                    "method_ms": r.method_ms(),
                    "passes": passes_json(&r.timings),
                });
                if !r.levels.is_empty() {
                    row["grid"] = grid_json(&r.levels, layout.name(), r.memory_bytes);
                    row["seen_depth_ranges"] = r
                        .seen
                        .iter()
                        .map(|s| s.map(|(a, b)| [a, b]))
                        .collect::<Vec<_>>()
                        .into();
                }
                row
            })
            .collect();
        let mut json = serde_json::json!({ "eye": camera.eye.to_array(), "reference": reference.name(), "columns_per_radius": args.columns_per_radius, "rows": rows, "validation": validation });
        if let OpenWorldReference::RayTraced { rays, .. } = reference {
            json["rays"] = rays.into();
        }
        c.estimator_json(&mut json);
        println!("{json}");
    } else {
        println!(
            "{} on {device}: {}x{} pixels, eye {}, R {}; {}",
            c.scene,
            settings.width,
            settings.height,
            camera.eye,
            settings.radius,
            reference.describe()
        );
        println!("  method       E image   E <20R   1-AO >200R   ms (method)   slicemap");
        for r in &rows {
            let e = &r.error;
            let memory = if r.levels.is_empty() {
                "-".to_string()
            } else {
                format!(
                    "{} level(s), {:.1} MiB",
                    r.levels.len(),
                    r.memory_bytes as f64 / (1u64 << 20) as f64
                )
            };
            println!(
                "  {:<10} {:>9.4} {:>8.4} {:>12.5} {:>13.2}   {memory}",
                r.method,
                e.e_image,
                e.e_near,
                e.far_darkening,
                r.method_ms()
            );
        }
        if let Some(r) = rows.first() {
            let e = &r.error;
            println!(
                "  pixels: {} scored, {} within 20 R, {} beyond 200 R and unoccluded; the reference's occlusion, sum (1 - ref): {:.4}",
                e.pixels, e.near_pixels, e.far_unoccluded_pixels, e.reference_occlusion
            );
            // Where each level's slices sit along the depth axis, against what the view saw
            // within the level's columns.
            for (l, (g, seen)) in r.levels.iter().zip(&r.seen).enumerate() {
                let w = g.depth_axis;
                let (from, to) = (g.origin[w], g.origin[w] + g.slices() as f64 * g.voxel);
                let seen = match seen {
                    Some((a, b)) => format!("seen {a:.2} to {b:.2}"),
                    None => "nothing seen".to_string(),
                };
                let (wu, hv) = g.raster();
                let (u, v) = ((w + 1) % 3, (w + 2) % 3);
                let axis = ["x", "y", "z"];
                println!(
                    "  level {l}: voxel {:.4}, {} {:.1} to {:.1}, {} {:.1} to {:.1}, slices along {} from {from:.2} to {to:.2}; {seen}",
                    g.voxel,
                    axis[u],
                    g.origin[u],
                    g.origin[u] + wu as f64 * g.voxel,
                    axis[v],
                    g.origin[v],
                    g.origin[v] + hv as f64 * g.voxel,
                    axis[w]
                );
            }
        }
    }
    Ok(code)
}

fn compare(args: &CompareArgs) -> Result<i32> {
    let c = &args.common;
    let (scene, camera, settings) = c.resolve()?;
    let chosen = c.host_options(false)?;
    let mut configs: Vec<compare::Config> = compare::Config::baselines().to_vec();
    let volumetric = |options| compare::Config {
        method: Method::Volumetric,
        options,
    };
    configs.push(volumetric(HostOptions {
        ao_scale: AoScale::Full,
        ..chosen
    }));
    if chosen.layout.brick().is_some() {
        configs.push(volumetric(HostOptions {
            ao_scale: AoScale::Half,
            ..chosen
        }));
    }
    if args.bent_normals {
        configs.push(volumetric(HostOptions {
            ao_scale: AoScale::Full,
            bent_normal_format: Some(ash::vk::Format::R16G16B16A16_SFLOAT),
            ..chosen
        }));
    }
    for name in &args.layouts {
        let layout = SlicemapLayout::from_name(name)?;
        if layout != chosen.layout {
            configs.push(volumetric(HostOptions {
                layout,
                ao_scale: AoScale::Full,
                ..chosen
            }));
        }
    }
    let (ctx, log) = c.context()?;
    let device = ctx.device_name();
    let measured = compare::run(&ctx, &scene, &camera, settings, &configs, args.rounds)?;
    drop(ctx);
    let gtao = &measured[0];
    if !c.json {
        println!(
            "{} on {device}: {}x{} pixels, K = {}, {} rounds (AO ms include the upsample)",
            c.scene, c.size.0, c.size.1, c.voxels_per_radius, args.rounds
        );
        for m in &measured {
            let loads = m
                .loads_per_pixel
                .map(|l| format!(", {l:.2} loads per shaded pixel"))
                .unwrap_or_default();
            println!(
                "  {:<28} {:8.3} ms  {:5.2}x {}{loads}",
                m.config.label(),
                m.median_ms(),
                m.ratio_to(gtao),
                gtao.config.label()
            );
        }
    }
    let (validation, code) = finish_validation(log.as_deref(), c.json, c.validate);
    if c.json {
        let rows: Vec<serde_json::Value> = measured
            .iter()
            .map(|m| {
                serde_json::json!({
                    "config": m.config.label(),
                    "ms": m.median_ms(),
                    "upsample_ms": m.median_upsample_ms(),
                    "ratio_to_gtao": m.ratio_to(gtao),
                    "loads_per_pixel": m.loads_per_pixel,
                })
            })
            .collect();
        let mut json =
            serde_json::json!({ "scene": c.scene, "configs": rows, "validation": validation });
        c.estimator_json(&mut json);
        println!("{json}");
    }
    Ok(code)
}

fn report(args: &ReportArgs) -> Result<i32> {
    report::prepare_output(&args.out)?;
    let plan = if args.quick {
        ReportPlan::quick()
    } else {
        ReportPlan::full()
    };
    let ctx = Context::new(&ContextDesc {
        validate: args.validate,
    })?;
    let log = ctx.validation();
    let data = report::run(&ctx, &plan, true)?;
    drop(ctx);
    let (_, code) = finish_validation(log.as_deref(), false, args.validate);
    let written = report::write(&data, &args.out)?;
    print!("{}", report::pareto_summary(&data));
    println!(
        "{} configurations x {} scenes on {} in {:.1} s; wrote {} files to {}",
        data.rows.len() / plan.scenes.len().max(1),
        plan.scenes.len(),
        data.device,
        data.seconds,
        written.len(),
        args.out.display()
    );
    Ok(code)
}

/// Fails before any rendering when the output (a file ending in `.ext`) cannot be written
/// where asked.
fn check_output_path(out: &Path, ext: &str) -> Result<()> {
    if out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.eq_ignore_ascii_case(ext))
        != Some(true)
    {
        if ext == "png" {
            bail!("--out {}: the output must be a .png file", out.display());
        }
        bail!(
            "--out {}: with --query-points the output must be a .{ext} file",
            out.display()
        );
    }
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!(
            "--out {}: directory {} does not exist",
            out.display(),
            dir.display()
        );
    }
    if out.is_dir() {
        bail!("--out {}: is a directory", out.display());
    }
    Ok(())
}

/// The most rows `--query-points` takes (the query probe's limit).
const MAX_QUERY_POINTS: usize = 1 << 24;

/// One row of a `--query-points` file: a world point and, for a surface query, its normal
/// (as written: any length but zero).
struct QueryRow {
    position: DVec3,
    normal: Option<DVec3>,
}

impl QueryRow {
    /// The query: `slicemap_ao_point`, or `slicemap_ao` and `slicemap_bent_normal` with the
    /// normal made unit here (in f64, so that no length under- or overflows in f32).
    fn point(&self) -> QueryPoint {
        match self.normal {
            Some(n) => {
                let n = n / n.abs().max_element();
                QueryPoint::surface(self.position, n.normalize())
            }
            None => QueryPoint::point(self.position),
        }
    }

    /// Parses a row's trimmed fields: x,y,z or x,y,z,nx,ny,nz, each a finite number within
    /// the f32 range, the normal not zero.
    fn parse(fields: &[&str]) -> Result<Self, String> {
        const NAMES: [&str; 6] = ["x", "y", "z", "nx", "ny", "nz"];
        if !matches!(fields.len(), 3 | 6) {
            return Err(format!(
                "expected 3 fields (x,y,z) or 6 (x,y,z,nx,ny,nz), got {}",
                fields.len()
            ));
        }
        let mut v = [0.0f64; 6];
        for ((value, field), name) in v.iter_mut().zip(fields).zip(NAMES) {
            if field.is_empty() {
                return Err(format!("field {name} is empty"));
            }
            let x: f64 = field
                .parse()
                .map_err(|_| format!("field {name} '{field}' is not a number"))?;
            if !(x.is_finite() && x.abs() <= f32::MAX as f64) {
                return Err(format!(
                    "field {name} '{field}' is not a finite number within the f32 range"
                ));
            }
            *value = x;
        }
        let position = DVec3::new(v[0], v[1], v[2]);
        let normal = (fields.len() == 6).then(|| DVec3::new(v[3], v[4], v[5]));
        if normal == Some(DVec3::ZERO) {
            return Err("the normal nx,ny,nz is zero".into());
        }
        Ok(Self { position, normal })
    }
}

/// Reads a `--query-points` file: rows x,y,z or x,y,z,nx,ny,nz, fields trimmed; blank lines
/// and lines starting with `#` skipped; the first row a header when none of its fields is
/// empty or a number. Any other row that does not parse is an error naming the file and the
/// line, and so are a file without rows and one of over 2^24.
fn read_query_points(path: &Path) -> Result<Vec<QueryRow>> {
    let name = path.display();
    if path.is_dir() {
        bail!("--query-points {name}: is a directory");
    }
    let file = std::fs::File::open(path)
        .map_err(|e| anyhow::anyhow!("--query-points {name}: cannot open: {e}"))?;
    let mut rows = Vec::new();
    let mut first = true;
    for (i, line) in std::io::BufReader::new(file).split(b'\n').enumerate() {
        let n = i + 1;
        let line = line.map_err(|e| anyhow::anyhow!("--query-points {name}: cannot read: {e}"))?;
        let Ok(line) = std::str::from_utf8(&line) else {
            bail!("--query-points {name}:{n}: not UTF-8 text");
        };
        let line = if n == 1 {
            line.strip_prefix('\u{feff}').unwrap_or(line)
        } else {
            line
        };
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if std::mem::take(&mut first)
            && fields
                .iter()
                .all(|f| !f.is_empty() && f.parse::<f64>().is_err())
        {
            continue;
        }
        if rows.len() == MAX_QUERY_POINTS {
            bail!("--query-points {name}:{n}: more than 2^24 rows");
        }
        let row = QueryRow::parse(&fields)
            .map_err(|e| anyhow::anyhow!("--query-points {name}:{n}: {e}"))?;
        rows.push(row);
    }
    if rows.is_empty() {
        bail!("--query-points {name}: no rows (x,y,z or x,y,z,nx,ny,nz)");
    }
    Ok(rows)
}

/// A number as the queries' CSV writes it: the shortest digits that read back as the same
/// value, with an exponent below 1e-5 and from 1e16 (where plain digits run long).
struct CsvNumber<T>(T);

impl<T: Copy + Into<f64> + std::fmt::Display + std::fmt::LowerExp> std::fmt::Display
    for CsvNumber<T>
{
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let m = self.0.into().abs();
        if m != 0.0 && !(1.0e-5..1.0e16).contains(&m) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// Writes the queries' CSV (`x,y,z,nx,ny,nz,ao,bnx,bny,bnz`, a row per query in order; the
/// normal and bent normal empty for point queries) to `out` through a temporary file in its
/// directory renamed into place, or to stdout.
fn write_query_csv(out: Option<&Path>, rows: &[QueryRow], values: &[QueryValue]) -> Result<()> {
    if rows.len() != values.len() {
        bail!("{} query values for {} rows", values.len(), rows.len());
    }
    let write = |w: &mut dyn Write| -> std::io::Result<()> {
        writeln!(w, "x,y,z,nx,ny,nz,ao,bnx,bny,bnz")?;
        for (r, v) in rows.iter().zip(values) {
            let p = r.position.to_array().map(CsvNumber);
            write!(w, "{},{},{},", p[0], p[1], p[2])?;
            let ao = CsvNumber(v.ao);
            match r.normal {
                Some(n) => {
                    let n = n.to_array().map(CsvNumber);
                    let b = v.bent_normal.map(CsvNumber);
                    writeln!(
                        w,
                        "{},{},{},{ao},{},{},{}",
                        n[0], n[1], n[2], b[0], b[1], b[2]
                    )?;
                }
                None => writeln!(w, ",,,{ao},,,")?,
            }
        }
        w.flush()
    };
    let Some(out) = out else {
        let mut w = std::io::BufWriter::new(std::io::stdout().lock());
        return write(&mut w).map_err(|e| anyhow::anyhow!("writing the CSV to stdout: {e}"));
    };
    let tmp = out.with_extension(format!("csv.tmp{}", std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|f| {
            let mut w = std::io::BufWriter::new(f);
            write(&mut w)?;
            w.into_inner().map_err(|e| e.into_error())?.sync_all()
        })
        .and_then(|_| std::fs::rename(&tmp, out));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        bail!("--out {}: {e}", out.display());
    }
    Ok(())
}
