//! The error-against-time report: over the built-in scenes, each method's cost parameters are
//! swept; every configuration is timed on the GPU (timestamp queries, median of warm frames)
//! and compared with both CPU references (`cpu_ao`) over the pixels that are not on
//! silhouettes. Writes report.csv, report.md, error_vs_time.png and one side-by-side PNG per
//! scene, each through a temporary file renamed into place.

use crate::error::{Error, Result};
use crate::module::{Pass, PassTimings};
use crate::tooling::baselines::gtao::GtaoParams;
use crate::tooling::baselines::ssao::SsaoParams;
use crate::tooling::baselines::Method;
use crate::tooling::camera::Camera;
use crate::tooling::host::{
    floor_on_a_face_by_default, HostOptions, Settings, SlicemapAo, WARM_UP_FRAMES,
};
use crate::tooling::open_world::OpenWorldRow;
use crate::tooling::reference::ao::{exact_lattice, references, ReferenceOptions, References};
use crate::tooling::reference::sparse::SparseOptions;
use crate::tooling::scene::Scene;
use crate::vk::Context;
use crate::{AoScale, Estimator, SlicemapLayout};
use indicatif::{ProgressBar, ProgressStyle};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The scenes the report runs over: the core's default scene, then the screen-space failure
/// cases.
pub const REPORT_SCENE_NAMES: &[&str] = &[
    "default",
    "offscreen",
    "floating-plate",
    "thin-walls",
    "thin-plates",
    "room",
];

/// What one report sweeps.
#[derive(Debug, Clone)]
pub struct ReportPlan {
    /// Built-in scene names to run, in order (see [`REPORT_SCENE_NAMES`]).
    pub scenes: Vec<String>,
    /// Square image sizes; the volumetric method runs at every one, the screen-space methods at
    /// the first (the main size).
    pub sizes: Vec<u32>,
    /// Slicemap densities K (voxels per R) swept for the volumetric method.
    pub voxels_per_radius: Vec<f64>,
    /// SSAO kernel sample counts swept.
    pub ssao_samples: Vec<u32>,
    /// GTAO (slices, steps per side) pairs swept.
    pub gtao: Vec<(u32, u32)>,
    /// GTAO denoise passes swept for every pair of `gtao` (0: off, 1: XeGTAO's denoiser).
    pub gtao_denoise_passes: Vec<u32>,
    /// Densities K at which the volumetric method also runs at half resolution (AO scale 0.5),
    /// at the main size.
    pub half_resolution: Vec<f64>,
    /// Slicemap layouts besides the default, run at the default K and the main size.
    pub layouts: Vec<SlicemapLayout>,
    /// Direction counts of the cosine estimator, at the default K and the main size (besides
    /// its default count at every K of `voxels_per_radius`, and at half resolution).
    pub cosine_directions: Vec<u32>,
    /// Timed frames per configuration (after the warm-up frames); timings are their medians.
    pub frames: u32,
    /// How the CPU references are computed (their progress flag is set by [`run`]).
    pub references: ReferenceOptions,
    /// Square size of the open-world rows: `builtin:city2km` from the street and
    /// from 40 up, the default estimator and the screen-space methods scored against the
    /// reference of its quantity (ray-traced AO); `None`: none.
    pub open_world_size: Option<u32>,
}

impl ReportPlan {
    /// The full sweep.
    pub fn full() -> Self {
        Self {
            scenes: REPORT_SCENE_NAMES.iter().map(|s| s.to_string()).collect(),
            sizes: vec![512, 256],
            voxels_per_radius: vec![2.0, 3.0, 4.0, 6.0, 8.0],
            ssao_samples: vec![4, 8, 16, 32, 64],
            gtao: vec![(1, 2), (2, 2), (3, 3), (4, 4), (9, 3), (8, 8)],
            gtao_denoise_passes: vec![0, 1],
            half_resolution: vec![2.0, 4.0, 8.0],
            layouts: vec![SlicemapLayout::Bricks2x2, SlicemapLayout::Bytes],
            cosine_directions: vec![6, 24, 48],
            frames: 7,
            references: ReferenceOptions::default(),
            open_world_size: Some(512),
        }
    }

    /// Tiny sizes and few configurations: minutes on lavapipe, seconds of it in the test suite.
    pub fn quick() -> Self {
        Self {
            scenes: REPORT_SCENE_NAMES.iter().map(|s| s.to_string()).collect(),
            sizes: vec![64, 32],
            voxels_per_radius: vec![2.0, 4.0, 8.0],
            ssao_samples: vec![8, 16, 32],
            gtao: vec![(1, 2), (3, 3), (9, 3)],
            gtao_denoise_passes: vec![0, 1],
            half_resolution: vec![4.0],
            layouts: vec![SlicemapLayout::Bytes],
            cosine_directions: vec![6],
            frames: 5,
            references: ReferenceOptions {
                columns_per_radius: 16.0,
                rays: 64,
                ..ReferenceOptions::default()
            },
            open_world_size: Some(64),
        }
    }

    fn configurations(&self) -> Vec<(Method, f64, u32, Variant)> {
        let main = self.sizes[0];
        let default = Variant::default();
        let mut out = Vec::new();
        for &size in &self.sizes {
            for &k in &self.voxels_per_radius {
                out.push((Method::Volumetric, k, size, default));
            }
        }
        for &k in &self.half_resolution {
            let half = Variant {
                ao_scale: AoScale::Half,
                ..default
            };
            out.push((Method::Volumetric, k, main, half));
        }
        let k = DEFAULT_VOXELS_PER_RADIUS;
        for &layout in &self.layouts {
            let v = Variant { layout, ..default };
            out.push((Method::Volumetric, k, main, v));
        }
        let cosine = Variant {
            estimator: Estimator::cosine(),
            ..default
        };
        for &k in &self.voxels_per_radius {
            out.push((Method::Volumetric, k, main, cosine));
        }
        for &directions in &self.cosine_directions {
            let estimator = Estimator::Cosine { directions };
            let v = Variant {
                estimator,
                ..default
            };
            out.push((Method::Volumetric, k, main, v));
        }
        let half = Variant {
            ao_scale: AoScale::Half,
            ..cosine
        };
        out.push((Method::Volumetric, k, main, half));
        for &samples in &self.ssao_samples {
            out.push((Method::Ssao(SsaoParams { samples }), k, main, default));
        }
        for &(slices, steps) in &self.gtao {
            for &denoise_passes in &self.gtao_denoise_passes {
                let p = GtaoParams {
                    slices,
                    steps,
                    denoise_passes,
                };
                out.push((Method::Gtao(p), k, main, default));
            }
        }
        out
    }
}

/// How a volumetric configuration reads its slicemap: the layout, the AO resolution and the
/// estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variant {
    /// The slicemap's layout.
    pub layout: SlicemapLayout,
    /// 1, or 0.5 for half-resolution AO with its upsample.
    pub ao_scale: AoScale,
    /// What the AO pass estimates.
    pub estimator: Estimator,
}

impl Default for Variant {
    fn default() -> Self {
        Self {
            layout: SlicemapLayout::default(),
            ao_scale: AoScale::Full,
            estimator: Estimator::Sphere,
        }
    }
}

/// The volumetric method's default voxel density (the paper's), also the density of the
/// screen-space configurations' grid (built, never used).
const DEFAULT_VOXELS_PER_RADIUS: f64 = 4.0;

/// Error of a method against a reference over the counted pixels.
#[derive(Debug, Clone, Copy)]
pub struct ErrorStats {
    /// Mean absolute error.
    pub mae: f64,
    /// Root-mean-square error.
    pub rmse: f64,
    /// 99th percentile of |error|.
    pub p99: f64,
    /// Mean signed error (method - reference): positive is too bright.
    pub bias: f64,
}

/// Error of `values` against `reference` over the pixels whose `skip` is false (the
/// silhouette mask); `None` when no pixel counts.
pub fn error_stats(values: &[f32], reference: &[f64], skip: &[bool]) -> Option<ErrorStats> {
    let errors: Vec<f64> = values
        .iter()
        .zip(reference)
        .zip(skip)
        .filter(|(_, s)| !**s)
        .map(|((v, r), _)| *v as f64 - r)
        .collect();
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let p99 = abs[((abs.len() - 1) as f64 * 0.99).round() as usize];
    Some(ErrorStats {
        mae: abs.iter().sum::<f64>() / n,
        rmse: (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        p99,
        bias: errors.iter().sum::<f64>() / n,
    })
}

/// Most columns the exact reference of [`exact_score`] may trace (a column a few thousand
/// units long in memory each): past this, a view takes minutes and gigabytes; large scenes are
/// scored by the sparse reference (`open_world`).
pub const EXACT_SCORE_MAX_COLUMNS: usize = 1 << 22;

/// An image's error against the exact volumetric reference ([`exact_score`]).
#[derive(Debug, Clone, Copy)]
pub struct Score {
    /// Pixels counted: those that see geometry and are not on a silhouette.
    pub pixels: usize,
    /// The error over them; `None` when no pixel counts.
    pub stats: Option<ErrorStats>,
}

/// An image's error against both references ([`scores`]).
#[derive(Debug, Clone, Copy)]
pub struct Scores {
    /// Against the exact volumetric reference (the tangent sphere's empty fraction).
    pub exact: Score,
    /// Against ray-traced AO (cosine-weighted visibility within 2R, [`ReferenceOptions`]'s
    /// default rays).
    pub ray_traced: Score,
}

/// The error of `ao` against the exact volumetric reference and against ray-traced AO, over
/// the same pixels off silhouettes: [`exact_score`] with the ray-traced reference traced too.
///
/// # Errors
/// As [`exact_score`].
pub fn scores(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    ao: &[f32],
) -> Result<Scores> {
    let refs = scored_references(
        scene,
        camera,
        width,
        height,
        radius,
        ao,
        &ReferenceOptions::default(),
    )?;
    let score = |reference: &[f64]| Score {
        pixels: refs.silhouette.iter().filter(|s| !**s).count(),
        stats: error_stats(ao, reference, &refs.silhouette),
    };
    Ok(Scores {
        exact: score(&refs.exact),
        ray_traced: score(&refs.ray_traced),
    })
}

/// The references for scoring `ao`, after the checks [`exact_score`] makes.
fn scored_references(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    ao: &[f32],
    options: &ReferenceOptions,
) -> Result<References> {
    check_exact_score(scene, radius)?;
    if ao.len() != width as usize * height as usize {
        return Err(Error::InvalidArgument(format!(
            "an image of {} values to score, not {width}x{height}",
            ao.len()
        )));
    }
    references(scene, camera, width, height, radius, options)
}

/// The exact reference's columns for `scene` at tangent-sphere radius `radius`
/// ([`exact_lattice`], as [`references`] traces them): refused when they number more than
/// [`EXACT_SCORE_MAX_COLUMNS`], before any work is done, as is a radius that is not a finite
/// positive number.
pub fn check_exact_score(scene: &Scene, radius: f64) -> Result<()> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "radius must be a positive number, got {radius}"
        )));
    }
    let lattice = exact_lattice(&scene.bounds(), radius, &ReferenceOptions::default())?;
    let columns = lattice.columns();
    if columns > EXACT_SCORE_MAX_COLUMNS {
        return Err(Error::InvalidArgument(format!(
            "scoring this scene needs {:.2e} columns of the exact reference, over the {:.2e} it may trace: score a scene this large with open-world",
            columns as f64, EXACT_SCORE_MAX_COLUMNS as f64
        )));
    }
    Ok(())
}

/// The error of `ao` (`width` x `height`, row 0 at the top, as the renderer returns it) of
/// `scene` seen by `camera` against the exact volumetric reference at radius `radius`
/// ([`references`], its default columns per R), over the pixels off silhouettes.
///
/// # Errors
/// As [`check_exact_score`] and [`references`]; [`Error::InvalidArgument`] when `ao` does not
/// hold `width` x `height` values.
pub fn exact_score(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    ao: &[f32],
) -> Result<Score> {
    let options = ReferenceOptions {
        // The ray-traced reference is not scored: one ray a pixel keeps it cheap.
        rays: 1,
        ..ReferenceOptions::default()
    };
    let refs = scored_references(scene, camera, width, height, radius, ao, &options)?;
    Ok(Score {
        pixels: refs.silhouette.iter().filter(|s| !**s).count(),
        stats: error_stats(ao, &refs.exact, &refs.silhouette),
    })
}

/// The exact reference's AO below which a pixel counts toward the bent normals' error: pixels
/// with some occlusion (elsewhere the bent normal is the normal by definition).
pub const BENT_NORMAL_AO_BELOW: f64 = 0.97;

/// Angle between bent normals and the exact reference's, in degrees.
#[derive(Debug, Clone, Copy)]
pub struct AngleStats {
    /// Pixels counted.
    pub pixels: usize,
    /// Mean angle.
    pub mean: f64,
    /// 95th percentile.
    pub p95: f64,
}

/// The angle of `bent` (per pixel, world space) to the exact reference's bent normals over the
/// pixels that are not silhouettes and whose exact AO is below [`BENT_NORMAL_AO_BELOW`]; `None`
/// when no pixel counts.
pub fn bent_normal_error(bent: &[[f32; 3]], refs: &References) -> Option<AngleStats> {
    let mut angles: Vec<f64> = bent
        .iter()
        .enumerate()
        .filter(|(i, _)| !refs.silhouette[*i] && refs.exact[*i] < BENT_NORMAL_AO_BELOW)
        .map(|(i, b)| {
            let b = glam::DVec3::new(b[0] as f64, b[1] as f64, b[2] as f64).normalize_or_zero();
            b.dot(refs.bent_normals[i])
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .collect();
    if angles.is_empty() {
        return None;
    }
    angles.sort_by(f64::total_cmp);
    Some(AngleStats {
        pixels: angles.len(),
        mean: angles.iter().sum::<f64>() / angles.len() as f64,
        p95: angles[((angles.len() - 1) as f64 * 0.95).round() as usize],
    })
}

/// The bent normals of the volumetric method at K = 4 on one scene at the main size.
#[derive(Debug, Clone, Copy)]
struct BentNormalRow {
    /// Against the exact reference's bent normals (`None`: no pixel counted).
    bent: Option<AngleStats>,
    /// The plain normal against them (what a renderer without bent normals uses).
    plain: Option<AngleStats>,
    /// The AO pass's GPU time with bent normals and without, the same run, alternating, ms.
    ao_ms: (f64, f64),
}

/// One configuration on one scene.
#[derive(Debug, Clone)]
pub struct Row {
    /// Built-in scene name.
    pub scene: String,
    /// AO method and its quality parameters.
    pub method: Method,
    /// Slicemap density K; the screen-space methods build (but never read) a grid at the default.
    pub voxels_per_radius: f64,
    /// Square image size, pixels per side.
    pub size: u32,
    /// The slicemap layout and AO scale (the defaults for the screen-space methods).
    pub variant: Variant,
    /// Per-pass GPU medians, in milliseconds.
    pub timings: PassTimings,
    /// Pixels the error statistics count (those off the silhouette mask).
    pub pixels: usize,
    /// Error against the exact volumetric reference.
    pub vs_exact: ErrorStats,
    /// Error against the ray-traced reference.
    pub vs_ray_traced: ErrorStats,
}

impl Row {
    /// The method's own GPU time: voxelize + repack + AO (+ upsample at half resolution) for
    /// the volumetric method, the AO pass (and GTAO's denoiser, when on) for the screen-space
    /// ones. The G-buffer, shared by all, is left out.
    pub fn method_ms(&self) -> f64 {
        let t = &self.timings;
        t.ms(Pass::Voxelize)
            + t.ms(Pass::Repack)
            + t.ms(Pass::Ao)
            + t.ms(Pass::Upsample)
            + t.ms(Pass::Denoise)
    }

    /// The default layout at full resolution.
    pub fn is_default_variant(&self) -> bool {
        self.variant == Variant::default()
    }

    /// What the configuration is, e.g. "volumetric K=4 512x512".
    pub fn label(&self) -> String {
        format!(
            "{} {}x{}",
            parameters(&self.method, self.voxels_per_radius, self.variant),
            self.size,
            self.size
        )
    }
}

fn parameters(method: &Method, voxels_per_radius: f64, variant: Variant) -> String {
    match method {
        Method::Volumetric => {
            let mut s = format!("volumetric K={voxels_per_radius}");
            if variant.layout != SlicemapLayout::default() {
                s += &format!(" {}", variant.layout.name());
            }
            if let Estimator::Cosine { directions } = variant.estimator {
                s += &format!(" cosine N={directions}");
            }
            if variant.ao_scale != AoScale::Full {
                s += " half";
            }
            s
        }
        Method::Ssao(p) => format!("ssao N={}", p.samples),
        Method::Gtao(p) if p.denoise_passes > 0 => {
            format!("gtao {}x{} denoised", p.slices, p.steps)
        }
        Method::Gtao(p) => format!("gtao {}x{}", p.slices, p.steps),
    }
}

/// The curve a configuration belongs to: the method's name, GTAO with its denoiser apart, the
/// volumetric method at half resolution and in other layouts apart.
fn series(method: &Method, variant: Variant) -> &'static str {
    match method {
        Method::Gtao(p) if p.denoise_passes > 0 => "gtao+denoise",
        Method::Volumetric if variant.estimator != Estimator::Sphere => {
            if variant.ao_scale != AoScale::Full {
                "cosine half"
            } else {
                "cosine"
            }
        }
        Method::Volumetric if variant.ao_scale != AoScale::Full => "volumetric half",
        Method::Volumetric if variant.layout == SlicemapLayout::Bytes => "volumetric bytes",
        Method::Volumetric if variant.layout != SlicemapLayout::default() => {
            "volumetric other layout"
        }
        m => m.name(),
    }
}

/// Images kept for the side-by-side figure: the references and each method's default.
struct SceneImages {
    scene: String,
    size: u32,
    references: References,
    /// The exact reference scored against the ray-traced one: how far apart the two are.
    reference_gap: ErrorStats,
    methods: Vec<(String, Vec<f32>)>,
    bent_normals: BentNormalRow,
}

/// Everything a report measured.
pub struct ReportData {
    /// The plan that was run.
    pub plan: ReportPlan,
    /// One row per (scene, configuration), in run order.
    pub rows: Vec<Row>,
    /// Name of the Vulkan device the timings come from.
    pub device: String,
    /// Wall-clock seconds the whole run took, references included.
    pub seconds: f64,
    /// The open-world rows per view (see [`ReportPlan::open_world_size`]).
    pub open_world: Vec<(String, Vec<OpenWorldRow>)>,
    images: Vec<SceneImages>,
}

/// Whether (method, K) is the method's default (K = 4, `SsaoParams::default`,
/// `GtaoParams::default` with and without its denoiser): the configurations the side-by-side
/// figure shows.
fn is_shown(method: &Method, k: f64, variant: Variant) -> bool {
    let gtao = GtaoParams::default();
    match method {
        Method::Volumetric => {
            let default = Variant::default();
            let cosine = Variant {
                estimator: Estimator::cosine(),
                ..default
            };
            k == DEFAULT_VOXELS_PER_RADIUS && (variant == default || variant == cosine)
        }
        Method::Ssao(p) => *p == SsaoParams::default(),
        Method::Gtao(p) => (p.slices, p.steps) == (gtao.slices, gtao.steps),
    }
}

/// Runs the sweep. `progress` shows bars on stderr.
pub fn run(ctx: &Arc<Context>, plan: &ReportPlan, progress: bool) -> Result<ReportData> {
    if plan.sizes.is_empty()
        || plan.voxels_per_radius.is_empty()
        || plan.ssao_samples.is_empty()
        || plan.gtao.is_empty()
        || plan.gtao_denoise_passes.is_empty()
    {
        return Err(Error::InvalidArgument(
            "the report plan sweeps nothing".into(),
        ));
    }
    let start = std::time::Instant::now();
    let configurations = plan.configurations();
    let bar = if progress {
        let bar = ProgressBar::new((configurations.len() * plan.scenes.len()) as u64);
        if let Ok(style) = ProgressStyle::with_template("{msg:>32} [{bar:40}] {pos}/{len} {eta}") {
            bar.set_style(style.progress_chars("=> "));
        }
        bar
    } else {
        ProgressBar::hidden()
    };
    let mut rows = Vec::new();
    let mut images = Vec::new();
    for name in &plan.scenes {
        let scene = Scene::builtin(name)?;
        let camera = Camera::of_scene(&scene);
        let radius = scene.defaults.radius;
        let mut refs = Vec::new();
        for &size in &plan.sizes {
            bar.set_message(format!("{name}: references {size}x{size}"));
            let options = ReferenceOptions {
                progress,
                ..plan.references
            };
            // The references draw their own bars meanwhile.
            refs.push(bar.suspend(|| references(&scene, &camera, size, size, radius, &options))?);
        }
        let mut shown = Vec::new();
        for (method, k, size, variant) in &configurations {
            bar.set_message(format!("{name}: {}", parameters(method, *k, *variant)));
            let settings = Settings {
                radius,
                voxels_per_radius: *k,
                width: *size,
                height: *size,
            };
            let options = HostOptions {
                layout: variant.layout,
                ao_scale: variant.ao_scale,
                ..options_for(variant.estimator)
            };
            let mut renderer =
                SlicemapAo::with_method_and_options(ctx, &scene, settings, *method, options)?;
            let (ao, timings) = renderer.measure(&camera, plan.frames)?;
            let r = &refs[plan.sizes.iter().position(|s| s == size).unwrap_or(0)];
            let (Some(vs_exact), Some(vs_ray_traced)) = (
                error_stats(&ao, &r.exact, &r.silhouette),
                error_stats(&ao, &r.ray_traced, &r.silhouette),
            ) else {
                return Err(Error::InvalidArgument(format!(
                    "scene {name} at {size}x{size}: no pixel away from silhouettes"
                )));
            };
            rows.push(Row {
                scene: name.clone(),
                method: *method,
                voxels_per_radius: *k,
                size: *size,
                variant: *variant,
                timings,
                pixels: r.silhouette.iter().filter(|s| !**s).count(),
                vs_exact,
                vs_ray_traced,
            });
            if *size == plan.sizes[0] && is_shown(method, *k, *variant) {
                shown.push((parameters(method, *k, *variant), ao));
            }
            bar.inc(1);
        }
        let main = refs.swap_remove(0);
        bar.set_message(format!("{name}: bent normals"));
        let bent_normals = bent_normal_row(ctx, &scene, &camera, &main, plan.frames)?;
        let exact: Vec<f32> = main.exact.iter().map(|v| *v as f32).collect();
        let reference_gap = error_stats(&exact, &main.ray_traced, &main.silhouette)
            .ok_or_else(|| Error::InvalidArgument(format!("scene {name}: no pixel counted")))?;
        images.push(SceneImages {
            scene: name.clone(),
            size: plan.sizes[0],
            references: main,
            reference_gap,
            methods: shown,
            bent_normals,
        });
    }
    bar.finish_and_clear();
    let open_world = match plan.open_world_size {
        Some(size) => open_world_rows(ctx, size, plan.frames, progress)?,
        None => Vec::new(),
    };
    Ok(ReportData {
        plan: plan.clone(),
        rows,
        device: ctx.device_name(),
        seconds: start.elapsed().as_secs_f64(),
        open_world,
        images,
    })
}

/// The tooling's options for `estimator`, with the lattice planes the command line picks for it.
fn options_for(estimator: Estimator) -> HostOptions {
    HostOptions {
        estimator,
        lattice_planes: floor_on_a_face_by_default(estimator),
        ..HostOptions::default()
    }
}

/// What the open-world table is scored against: the default estimator's quantity.
fn open_world_reference(progress: bool) -> crate::tooling::open_world::OpenWorldReference {
    crate::tooling::open_world::OpenWorldReference::for_estimator(
        Estimator::default(),
        SparseOptions {
            progress,
            ..SparseOptions::default()
        },
        crate::tooling::open_world::RAY_TRACED_RAYS,
    )
}

/// `builtin:city2km` at `size` from its two views, every default method scored against the
/// reference of the default estimator's quantity (ray-traced AO for the cosine estimator).
fn open_world_rows(
    ctx: &Arc<Context>,
    size: u32,
    frames: u32,
    progress: bool,
) -> Result<Vec<(String, Vec<OpenWorldRow>)>> {
    let scene = Scene::builtin("city2km")?;
    let views = [
        ("street level", crate::tooling::scene::city::STREET_VIEW),
        ("40 units up", crate::tooling::scene::city::RAISED_VIEW),
    ];
    let methods = [
        Method::Volumetric,
        Method::Gtao(GtaoParams::default()),
        Method::Ssao(SsaoParams::default()),
    ];
    let mut out = Vec::new();
    for (name, view) in views {
        let settings = Settings {
            radius: view.radius,
            voxels_per_radius: DEFAULT_VOXELS_PER_RADIUS,
            width: size,
            height: size,
        };
        let rows = crate::tooling::open_world::evaluate(
            ctx,
            &scene,
            &view.camera(),
            settings,
            &methods,
            options_for(Estimator::default()),
            frames,
            &open_world_reference(progress),
        )?;
        out.push((name.to_string(), rows));
    }
    Ok(out)
}

/// Renders `refs`' view with the sphere estimator at K = 4 (whose bent normal the exact
/// reference computes), with bent normals (RGBA16F) and without, alternating frame by frame,
/// and scores the bent normals and the plain normals.
fn bent_normal_row(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    refs: &References,
    frames: u32,
) -> Result<BentNormalRow> {
    let settings = Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: DEFAULT_VOXELS_PER_RADIUS,
        width: refs.width,
        height: refs.height,
    };
    let without = options_for(Estimator::Sphere);
    let with = HostOptions {
        bent_normal_format: Some(ash::vk::Format::R16G16B16A16_SFLOAT),
        ..without
    };
    let motion = |_| crate::module::Motion::Dynamic;
    let mut bent = SlicemapAo::with_options(ctx, scene, settings, motion, with)?;
    let mut plain = SlicemapAo::with_options(ctx, scene, settings, motion, without)?;
    let (mut with_ms, mut without_ms) = (Vec::new(), Vec::new());
    for frame in 0..WARM_UP_FRAMES + frames.max(1) {
        let a = bent.render(camera)?.1.ms(Pass::Ao);
        let b = plain.render(camera)?.1.ms(Pass::Ao);
        if frame >= WARM_UP_FRAMES {
            with_ms.push(a);
            without_ms.push(b);
        }
    }
    let median = |v: &mut Vec<f64>| crate::module::median(v).unwrap_or(0.0);
    let normals: Vec<[f32; 3]> = refs
        .surface
        .iter()
        .map(|s| s.map_or([0.0; 3], |s| s.normal.as_vec3().to_array()))
        .collect();
    Ok(BentNormalRow {
        bent: bent_normal_error(&bent.read_bent_normals()?, refs),
        plain: bent_normal_error(&normals, refs),
        ao_ms: (median(&mut with_ms), median(&mut without_ms)),
    })
}

/// Checks that `dir` exists or can be created, before any work.
pub fn prepare_output(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Io {
        path: dir.display().to_string(),
        message: format!("cannot create the output directory ({e})"),
    })?;
    if !dir.is_dir() {
        return Err(Error::Io {
            path: dir.display().to_string(),
            message: "not a directory".into(),
        });
    }
    Ok(())
}

/// Writes `bytes` to `dir/name` through a temporary file renamed into place.
fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let io = |e: std::io::Error| Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let result = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, &path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(path)
}

fn encode_png(width: u32, height: u32, rgb: Vec<u8>) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(width, height, rgb)
        .ok_or_else(|| Error::InvalidArgument("internal: image size mismatch".into()))?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::Io {
        path: "png".into(),
        message: e.to_string(),
    })?;
    Ok(bytes)
}

/// Writes every file of the report into `dir`; returns their paths.
pub fn write(data: &ReportData, dir: &Path) -> Result<Vec<PathBuf>> {
    prepare_output(dir)?;
    let mut written = vec![
        write_file(dir, "report.csv", csv(data).as_bytes())?,
        write_file(dir, "report.md", markdown(data).as_bytes())?,
    ];
    let (w, h, rgb) = plot(data)?;
    written.push(write_file(
        dir,
        "error_vs_time.png",
        &encode_png(w, h, rgb)?,
    )?);
    for images in &data.images {
        let (w, h, rgb) = side_by_side(images)?;
        written.push(write_file(
            dir,
            &format!("{}.png", images.scene),
            &encode_png(w, h, rgb)?,
        )?);
        if let Some((w, h, rgb)) = strip(images)? {
            let name = format!("{}-strip.png", images.scene);
            written.push(write_file(dir, &name, &encode_png(w, h, rgb)?)?);
        }
    }
    Ok(written)
}

/// Header line of report.csv: the column names, in the order each row writes them.
pub const CSV_HEADER: &str = "scene,method,parameters,width,height,voxels_per_radius,voxelize_ms,repack_ms,gbuffer_ms,ao_ms,denoise_ms,method_ms,pixels,exact_mae,exact_rmse,exact_p99,exact_bias,rt_mae,rt_rmse,rt_p99,rt_bias,layout,ao_scale,upsample_ms";

impl Row {
    /// voxelize, repack, gbuffer, ao, denoise and method milliseconds: the timing columns.
    fn timing_columns(&self) -> [f64; 6] {
        let t = &self.timings;
        [
            t.ms(Pass::Voxelize),
            t.ms(Pass::Repack),
            t.ms(Pass::GBuffer),
            t.ms(Pass::Ao),
            t.ms(Pass::Denoise),
            self.method_ms(),
        ]
    }

    /// MAE, RMSE, p99 and bias against the exact reference, then against the ray-traced one.
    fn error_columns(&self) -> [f64; 8] {
        let (e, q) = (&self.vs_exact, &self.vs_ray_traced);
        [e.mae, e.rmse, e.p99, e.bias, q.mae, q.rmse, q.p99, q.bias]
    }
}

fn csv(data: &ReportData) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in &data.rows {
        let timings: Vec<String> = r
            .timing_columns()
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect();
        let errors: Vec<String> = r
            .error_columns()
            .iter()
            .map(|v| format!("{v:.5}"))
            .collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{:.4}",
            r.scene,
            r.method.name(),
            parameters(&r.method, r.voxels_per_radius, r.variant),
            r.size,
            r.size,
            r.voxels_per_radius,
            timings.join(","),
            r.pixels,
            errors.join(","),
            r.variant.layout.name(),
            r.variant.ao_scale.factor(),
            r.timings.ms(Pass::Upsample)
        );
    }
    s
}

/// A configuration's mean over scenes: (label, series (see [`series`]), size, ms, MAE vs
/// exact, MAE vs ray-traced).
struct Mean {
    label: String,
    method: &'static str,
    size: u32,
    ms: f64,
    exact: f64,
    ray_traced: f64,
}

fn means(data: &ReportData) -> Vec<Mean> {
    let mut out: Vec<Mean> = Vec::new();
    let scenes = data.plan.scenes.len() as f64;
    for r in &data.rows {
        let label = r.label();
        match out.iter_mut().find(|m| m.label == label) {
            Some(m) => {
                m.ms += r.method_ms() / scenes;
                m.exact += r.vs_exact.mae / scenes;
                m.ray_traced += r.vs_ray_traced.mae / scenes;
            }
            None => out.push(Mean {
                label,
                method: series(&r.method, r.variant),
                size: r.size,
                ms: r.method_ms() / scenes,
                exact: r.vs_exact.mae / scenes,
                ray_traced: r.vs_ray_traced.mae / scenes,
            }),
        }
    }
    out
}

/// The configurations no other beats on both time and error, fastest first.
fn pareto(means: &[Mean], error: impl Fn(&Mean) -> f64) -> Vec<&Mean> {
    let mut front: Vec<&Mean> = means
        .iter()
        .filter(|m| {
            !means.iter().any(|o| {
                o.ms <= m.ms && error(o) <= error(m) && (o.ms < m.ms || error(o) < error(m))
            })
        })
        .collect();
    front.sort_by(|a, b| a.ms.total_cmp(&b.ms));
    front
}

/// The Pareto summary: both fronts, as markdown lists (pasted into the closing note too).
pub fn pareto_summary(data: &ReportData) -> String {
    let main = data.plan.sizes[0];
    let means: Vec<Mean> = means(data).into_iter().filter(|m| m.size == main).collect();
    let mut s = String::new();
    for (name, error) in [
        ("exact volumetric", (|m: &Mean| m.exact) as fn(&Mean) -> f64),
        ("ray-traced", |m: &Mean| m.ray_traced),
    ] {
        let _ = writeln!(
            s,
            "Pareto front at {main}x{main}, mean MAE against the {name} reference over the scenes against mean GPU ms:\n"
        );
        for m in pareto(&means, error) {
            let _ = writeln!(s, "- {}: {:.3} ms, MAE {:.4}", m.label, m.ms, error(m));
        }
        s.push('\n');
    }
    s
}

/// The open-world table: E over the image and within 20 R, darkening beyond 200 R, cost.
fn open_world_markdown(data: &ReportData) -> String {
    let mut s = String::new();
    if data.open_world.is_empty() {
        return s;
    }
    let size = data.plan.open_world_size.unwrap_or(0);
    let reference = open_world_reference(false).describe();
    let _ = writeln!(
        s,
        "\n## Open world: builtin:city2km at {size}x{size}, R = 0.5\n\nE = sum |AO - ref| / sum (1 - ref) over non-silhouette pixels against the reference of the default estimator's quantity ({reference}); - where no pixel of the set is occluded. Goals: E <= 0.5 over the image, <= 0.35 within 20 R, below GTAO's; 1 - AO <= 0.005 beyond 200 R where the reference is 1; slicemap within 64 MiB.\n\n| view | method | E image | E within 20 R | 1 - AO beyond 200 R | method ms | slicemap |\n|---|---|---|---|---|---|---|"
    );
    for (view, rows) in &data.open_world {
        for r in rows {
            let e = &r.error;
            let memory = if r.levels.is_empty() {
                "-".to_string()
            } else {
                format!(
                    "{} levels of {}x{}x{}, {:.1} MiB",
                    r.levels.len(),
                    r.levels[0].dims[0],
                    r.levels[0].dims[1],
                    r.levels[0].dims[2],
                    r.memory_bytes as f64 / (1u64 << 20) as f64
                )
            };
            // NaN: no pixel of that set is occluded (or none is counted).
            let value = |x: f64, digits: usize| {
                if x.is_finite() {
                    format!("{x:.digits$}")
                } else {
                    "-".to_string()
                }
            };
            let _ = writeln!(
                s,
                "| {view} | {} | {} | {} | {} | {:.1} | {memory} |",
                r.method,
                value(e.e_image, 3),
                value(e.e_near, 3),
                value(e.far_darkening, 5),
                r.method_ms()
            );
        }
    }
    s
}

fn markdown(data: &ReportData) -> String {
    let plan = &data.plan;
    let mut s = String::new();
    let _ = writeln!(s, "# AO error against GPU time\n");
    let _ = writeln!(
        s,
        "Device: {}. {} configurations over {} scenes in {:.0} s. Times are GPU milliseconds from timestamp queries, per-pass medians of {} frames after {WARM_UP_FRAMES} warm-up frames. **method ms** is the method's own cost: voxelize + repack + AO for the volumetric method, the AO pass for SSAO, the AO pass plus the denoiser for GTAO when it runs one; the G-buffer (shared by all) is shown apart. Errors are over pixels that see geometry and are not within a pixel of a silhouette (a depth discontinuity of more than R / 4 or the background). References: exact volumetric (the tangent sphere's empty fraction against the true meshes, {} columns per R) and ray-traced (cosine-weighted visibility within {}R, {} rays per pixel). Screen-space methods use an effect radius of 2R; GTAO runs without and with XeGTAO's spatial denoiser (one pass, \"denoised\"), SSAO without.\n",
        data.device,
        data.rows.len() / plan.scenes.len().max(1),
        plan.scenes.len(),
        data.seconds,
        plan.frames,
        plan.references.columns_per_radius,
        plan.references.max_distance_in_r,
        plan.references.rays,
    );
    s.push_str(&pareto_summary(data));
    s.push_str(&findings(data));
    s.push_str(&open_world_markdown(data));
    let main = plan.sizes[0];
    for (scene, images) in plan.scenes.iter().zip(&data.images) {
        let shown: Vec<&str> = images.methods.iter().map(|m| m.0.as_str()).collect();
        let shown = shown.join(", ");
        let _ = writeln!(s, "## {scene}\n");
        let _ = writeln!(
            s,
            "![{scene}]({scene}.png)\n\nTop row: exact reference, ray-traced reference, then {shown} at {main}x{main}; middle row: signed error against the exact reference; bottom row: against the ray-traced reference (red: too dark, blue: too bright, full colour at 0.5; grey: silhouettes, not counted).\n"
        );
        let _ = writeln!(s, "| configuration | voxelize | repack | gbuffer | ao | upsample | denoise | method ms | MAE exact | RMSE exact | p99 exact | bias exact | MAE rt | RMSE rt | p99 rt | bias rt |");
        let _ = writeln!(
            s,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for r in data.rows.iter().filter(|r| &r.scene == scene) {
            let mut columns = r.timing_columns().to_vec();
            // After the AO column: the upsample (0 at full resolution).
            columns.insert(4, r.timings.ms(Pass::Upsample));
            let timings: Vec<String> = columns.iter().map(|v| format!("{v:.2}")).collect();
            // Biases (the 4th of each reference's four) keep their sign.
            let errors: Vec<String> = r
                .error_columns()
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    if i % 4 == 3 {
                        format!("{v:+.4}")
                    } else {
                        format!("{v:.4}")
                    }
                })
                .collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                r.label(),
                timings.join(" | "),
                errors.join(" | ")
            );
        }
        let b = &images.bent_normals;
        let angles = match (b.bent, b.plain) {
            (Some(bent), Some(plain)) => format!(
                "angle to the exact reference's over {} pixels with exact AO below {BENT_NORMAL_AO_BELOW}: mean {:.2}, p95 {:.2} degrees (the plain normal: mean {:.2}, p95 {:.2})",
                bent.pixels, bent.mean, bent.p95, plain.mean, plain.p95
            ),
            _ => format!("no pixel with exact AO below {BENT_NORMAL_AO_BELOW} to score"),
        };
        let _ = writeln!(
            s,
            "\nBent normals (volumetric, K = 4, RGBA16F): {angles}; AO pass {:.2} ms with them, {:.2} ms without ({:+.0}%; medians of {} frames, alternating).",
            b.ao_ms.0,
            b.ao_ms.1,
            100.0 * (b.ao_ms.0 / b.ao_ms.1 - 1.0),
            plan.frames
        );
        s.push('\n');
    }
    s
}

/// Sentences derived from the numbers (so that they stay true for any run).
fn findings(data: &ReportData) -> String {
    let mut s = String::from("## What the numbers show\n\n");
    let main = data.plan.sizes[0];
    let best = |scene: &str, method: &str, error: fn(&Row) -> f64| {
        data.rows
            .iter()
            .filter(|r| {
                r.scene == scene
                    && r.method.name() == method
                    && r.size == main
                    && r.is_default_variant()
            })
            .min_by(|a, b| error(a).total_cmp(&error(b)))
    };
    let vol: Vec<&Row> = data
        .rows
        .iter()
        .filter(|r| r.method.name() == "volumetric" && r.size == main && r.is_default_variant())
        .collect();
    let means = means(data);
    let lowest = |m: &str| {
        means
            .iter()
            .filter(|x| x.method == m && x.size == main)
            .min_by(|a, b| a.ray_traced.total_cmp(&b.ray_traced))
    };
    if let (Some(v), Some(o), Some(g)) = (lowest("volumetric"), lowest("ssao"), lowest("gtao")) {
        let _ = writeln!(
            s,
            "- Against the ray-traced reference, averaged over the scenes, the best configuration of the sphere estimator ({}) reaches MAE {:.4} in {:.2} ms; the best SSAO ({}) {:.4} in {:.2} ms; the best GTAO without its denoiser ({}) {:.4} in {:.2} ms.",
            v.label, v.ray_traced, v.ms, o.label, o.ray_traced, o.ms, g.label, g.ray_traced, g.ms
        );
    }
    if let Some(c) = lowest("cosine") {
        let _ = writeln!(
            s,
            "- The best configuration of the cosine estimator ({}) reaches MAE {:.4} against the ray-traced reference in {:.2} ms.",
            c.label, c.ray_traced, c.ms
        );
    }
    if let Some(g) = lowest("gtao+denoise") {
        let _ = writeln!(
            s,
            "- The best GTAO with XeGTAO's denoiser ({}) reaches MAE {:.4} against the ray-traced reference in {:.2} ms.",
            g.label, g.ray_traced, g.ms
        );
    }
    // GTAO with and without its denoiser: what the filter costs and what it buys.
    let mean_of = |label: String| means.iter().find(|m| m.label == label && m.size == main);
    for &(slices, steps) in &data.plan.gtao {
        let rows = |denoised: bool| -> Vec<&Row> {
            data.rows
                .iter()
                .filter(|r| {
                    r.size == main
                        && matches!(r.method, Method::Gtao(p) if (p.slices, p.steps) == (slices, steps) && (p.denoise_passes > 0) == denoised)
                })
                .collect()
        };
        let (plain, denoised) = (rows(false), rows(true));
        if plain.is_empty() || denoised.is_empty() {
            continue;
        }
        let mean = |rows: &[&Row], f: &dyn Fn(&Row) -> f64| {
            rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64
        };
        let errors = |rows: &[&Row]| {
            [
                mean(rows, &|r| r.vs_ray_traced.mae),
                mean(rows, &|r| r.vs_ray_traced.rmse),
                mean(rows, &|r| r.vs_exact.mae),
                mean(rows, &|r| r.vs_exact.rmse),
            ]
        };
        let (a, b) = (errors(&plain), errors(&denoised));
        let _ = writeln!(
            s,
            "- GTAO {slices}x{steps}: XeGTAO's denoiser takes {:.2} ms (method ms {:.2} without it, {:.2} with it) and moves MAE / RMSE from {:.4} / {:.4} to {:.4} / {:.4} against the ray-traced reference, from {:.4} / {:.4} to {:.4} / {:.4} against the exact one (means over the scenes).",
            mean(&denoised, &|r| r.timings.ms(Pass::Denoise)),
            mean(&plain, &|r| r.method_ms()),
            mean(&denoised, &|r| r.method_ms()),
            a[0], a[1], b[0], b[1], a[2], a[3], b[2], b[3]
        );
    }
    let gtao = GtaoParams::default();
    if let (Some(v), Some(g)) = (
        mean_of(format!(
            "volumetric K={DEFAULT_VOXELS_PER_RADIUS} {main}x{main}"
        )),
        mean_of(format!(
            "gtao {}x{} denoised {main}x{main}",
            gtao.slices, gtao.steps
        )),
    ) {
        let _ = writeln!(
            s,
            "- The volumetric method needs no denoiser (its estimate is deterministic and continuous in the shading point): at K={DEFAULT_VOXELS_PER_RADIUS} it reaches mean MAE {:.4} (ray-traced) and {:.4} (exact) in {:.2} ms, against {:.4} and {:.4} in {:.2} ms for GTAO {}x{} as it ships, denoised.",
            v.ray_traced, v.exact, v.ms, g.ray_traced, g.exact, g.ms, gtao.slices, gtao.steps
        );
    }
    if let (Some(lo), Some(hi)) = (
        vol.iter()
            .filter(|r| r.scene == "default")
            .min_by(|a, b| a.voxels_per_radius.total_cmp(&b.voxels_per_radius)),
        vol.iter()
            .filter(|r| r.scene == "default")
            .max_by(|a, b| a.voxels_per_radius.total_cmp(&b.voxels_per_radius)),
    ) {
        let _ = writeln!(
            s,
            "- On the default scene the volumetric method's error against the exact reference (its discretization error alone) goes from MAE {:.4} at K={} ({:.2} ms) to {:.4} at K={} ({:.2} ms); against the ray-traced reference it is {:.4} at K={}.",
            lo.vs_exact.mae, lo.voxels_per_radius, lo.method_ms(), hi.vs_exact.mae, hi.voxels_per_radius, hi.method_ms(), hi.vs_ray_traced.mae, hi.voxels_per_radius
        );
    }
    let scenes = data.images.len().max(1) as f64;
    let gap = |f: fn(&ErrorStats) -> f64| {
        data.images.iter().map(|i| f(&i.reference_gap)).sum::<f64>() / scenes
    };
    let _ = writeln!(
        s,
        "- The references differ: the exact volumetric one scores MAE {:.4} (bias {:+.4}) against the ray-traced one, averaged over the scenes. The tangent sphere's empty volume is not cosine-weighted visibility within 2R, so the sphere estimator's error against the ray-traced reference cannot fall much below that, however fine its grid; the cosine estimator computes the ray-traced quantity itself.",
        gap(|e| e.mae),
        gap(|e| e.bias)
    );
    for scene in &data.plan.scenes {
        let rt = |r: &Row| r.vs_ray_traced.mae;
        if let (Some(v), Some(o), Some(g)) = (
            best(scene, "volumetric", rt),
            best(scene, "ssao", rt),
            best(scene, "gtao", rt),
        ) {
            let _ = writeln!(
                s,
                "- {scene}: lowest MAE against the ray-traced reference per method: volumetric {:.4} ({}), SSAO {:.4} ({}), GTAO {:.4} ({}); mean bias of those: {:+.4}, {:+.4}, {:+.4}.",
                v.vs_ray_traced.mae,
                parameters(&v.method, v.voxels_per_radius, v.variant),
                o.vs_ray_traced.mae,
                parameters(&o.method, o.voxels_per_radius, o.variant),
                g.vs_ray_traced.mae,
                parameters(&g.method, g.voxels_per_radius, g.variant),
                v.vs_ray_traced.bias,
                o.vs_ray_traced.bias,
                g.vs_ray_traced.bias
            );
        }
    }
    s.push('\n');
    s
}

fn plotting_error(e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: "plotters".into(),
        message: format!("drawing failed: {e}"),
    }
}

/// The system font the plot's text uses (Debian's fonts-dejavu-core, see scripts/setup.sh).
pub const PLOT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

fn register_font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<std::result::Result<(), String>> =
        std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(PLOT_FONT).map_err(|e| {
                format!("{PLOT_FONT}: {e} (install fonts-dejavu-core, scripts/setup.sh)")
            })?;
            plotters::style::register_font(
                "sans-serif",
                plotters::style::FontStyle::Normal,
                Box::leak(bytes.into_boxed_slice()),
            )
            .map_err(|_| format!("{PLOT_FONT}: not a usable font"))
        })
        .clone()
        .map_err(|message| Error::Io {
            path: PLOT_FONT.into(),
            message,
        })
}

/// error_vs_time.png: mean MAE over the scenes against mean method ms (log axis), one curve
/// per method (and per image size for the volumetric method); left against the exact
/// reference, right against the ray-traced one.
fn plot(data: &ReportData) -> Result<(u32, u32, Vec<u8>)> {
    use plotters::prelude::*;
    register_font()?;
    let (w, h) = (1400u32, 600u32);
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    let means = means(data);
    let mut series: Vec<(String, Vec<&Mean>)> = Vec::new();
    for m in &means {
        let name = if m.method == "volumetric" {
            format!("volumetric {}x{}", m.size, m.size)
        } else {
            m.method.to_string()
        };
        match series.iter_mut().find(|s| s.0 == name) {
            Some(s) => s.1.push(m),
            None => series.push((name, vec![m])),
        }
    }
    for s in &mut series {
        s.1.sort_by(|a, b| a.ms.total_cmp(&b.ms));
    }
    let ms_lo = means
        .iter()
        .map(|m| m.ms)
        .fold(f64::INFINITY, f64::min)
        .max(1e-3)
        * 0.7;
    let ms_hi = means
        .iter()
        .map(|m| m.ms)
        .fold(0.0, f64::max)
        .max(ms_lo * 2.0)
        * 1.4;
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plotting_error)?;
        let panels = root.split_evenly((1, 2));
        let colours = [
            RGBColor(0, 90, 200),
            RGBColor(200, 40, 40),
            RGBColor(20, 150, 60),
            RGBColor(120, 60, 180),
            RGBColor(230, 140, 0),
            RGBColor(0, 170, 190),
            RGBColor(140, 90, 40),
            RGBColor(220, 80, 170),
            RGBColor(90, 90, 90),
        ];
        for (panel, (title, error)) in panels.iter().zip([
            (
                "against the exact volumetric reference",
                (|m: &Mean| m.exact) as fn(&Mean) -> f64,
            ),
            ("against the ray-traced reference", |m: &Mean| m.ray_traced),
        ]) {
            let err_hi = means.iter().map(error).fold(0.0, f64::max).max(1e-3) * 1.15;
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("Mean MAE {title}"), ("sans-serif", 20))
                .margin(15)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d((ms_lo..ms_hi).log_scale(), 0.0..err_hi)
                .map_err(plotting_error)?;
            chart
                .configure_mesh()
                .x_desc("GPU ms (method's passes, mean over scenes, log scale)")
                .y_desc("MAE")
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(plotting_error)?;
            for (k, (name, points)) in series.iter().enumerate() {
                let colour = colours[k % colours.len()];
                let xy: Vec<(f64, f64)> = points.iter().map(|m| (m.ms, error(m))).collect();
                chart
                    .draw_series(LineSeries::new(xy.clone(), colour.stroke_width(2)))
                    .map_err(plotting_error)?
                    .label(name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                    });
                chart
                    .draw_series(xy.iter().map(|p| Circle::new(*p, 4, colour.filled())))
                    .map_err(plotting_error)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(plotting_error)?;
        }
        root.present().map_err(plotting_error)?;
    }
    Ok((w, h, rgb))
}

/// Per scene: the references and each method's image on the top row, the signed error against
/// the exact reference below, against the ray-traced one at the bottom.
/// Height of the side-by-side figure's title strip, pixels.
const TITLE_STRIP: usize = 20;

fn grey(v: f64) -> [u8; 3] {
    let g = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [g, g, g]
}

/// Diverging: blue (too bright) through white to red (too dark), full at |e| = 0.5; grey where
/// `skip` (silhouettes).
fn heat(e: f64, skip: bool) -> [u8; 3] {
    if skip {
        return [128, 128, 128];
    }
    let a = (e.abs() / 0.5).min(1.0);
    let fade = (255.0 * (1.0 - a)).round() as u8;
    if e < 0.0 {
        [255, fade, fade]
    } else {
        [fade, fade, 255]
    }
}

/// A grid of `n` x `n` tiles with titles over its columns: each cell is (column, row, pixels).
fn tiles(
    n: usize,
    titles: &[String],
    rows: usize,
    cells: &[(usize, usize, Vec<[u8; 3]>)],
) -> Result<(u32, u32, Vec<u8>)> {
    let columns = titles.len();
    let gap = 4usize;
    let (w, h) = (
        columns * n + (columns - 1) * gap,
        TITLE_STRIP + rows * n + (rows - 1) * gap,
    );
    let mut rgb = vec![255u8; w * h * 3];
    for (col, row, pixels) in cells {
        for j in 0..n {
            for i in 0..n {
                let x = col * (n + gap) + i;
                let y = TITLE_STRIP + row * (n + gap) + j;
                rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&pixels[j * n + i]);
            }
        }
    }
    use plotters::prelude::*;
    register_font()?;
    let root = BitMapBackend::with_buffer(&mut rgb, (w as u32, h as u32)).into_drawing_area();
    for (col, title) in titles.iter().enumerate() {
        let x = (col * (n + gap) + 2) as i32;
        root.draw_text(title, &("sans-serif", 14).into_font().color(&BLACK), (x, 3))
            .map_err(plotting_error)?;
    }
    root.present().map_err(plotting_error)?;
    drop(root);
    Ok((w as u32, h as u32, rgb))
}

/// Every method beside the two references, and below each its signed error against the exact
/// and the ray-traced reference.
fn side_by_side(images: &SceneImages) -> Result<(u32, u32, Vec<u8>)> {
    let refs = &images.references;
    let pixels = refs.exact.len();
    let map = |f: &dyn Fn(usize) -> [u8; 3]| (0..pixels).map(f).collect::<Vec<_>>();
    let mut cells = vec![
        (0, 0, map(&|p| grey(refs.exact[p]))),
        (1, 0, map(&|p| grey(refs.ray_traced[p]))),
    ];
    for (k, (_, ao)) in images.methods.iter().enumerate() {
        let col = 2 + k;
        let skip = |p: usize| refs.silhouette[p];
        cells.push((col, 0, map(&|p| grey(ao[p] as f64))));
        cells.push((
            col,
            1,
            map(&|p| heat(ao[p] as f64 - refs.exact[p], skip(p))),
        ));
        cells.push((
            col,
            2,
            map(&|p| heat(ao[p] as f64 - refs.ray_traced[p], skip(p))),
        ));
    }
    let titles: Vec<String> = ["exact", "ray-traced"]
        .into_iter()
        .map(String::from)
        .chain(
            images
                .methods
                .iter()
                .map(|m| m.0.replace("volumetric", "vol.")),
        )
        .collect();
    tiles(images.size as usize, &titles, 3, &cells)
}

/// One row: the cosine estimator at full resolution, GTAO with its denoiser and the ray-traced
/// reference; `None` when the scene's shown methods lack either.
fn strip(images: &SceneImages) -> Result<Option<(u32, u32, Vec<u8>)>> {
    let find = |pick: &dyn Fn(&str) -> bool| images.methods.iter().find(|m| pick(&m.0));
    let product = find(&|l| l.contains("cosine") && !l.contains("half"));
    let gtao = find(&|l| l.starts_with("gtao") && l.contains("denoised"));
    let (Some(product), Some(gtao)) = (product, gtao) else {
        return Ok(None);
    };
    let grey_of = |ao: &[f32]| ao.iter().map(|a| grey(*a as f64)).collect::<Vec<_>>();
    let reference = images
        .references
        .ray_traced
        .iter()
        .map(|a| grey(*a))
        .collect();
    let cells = [
        (0, 0, grey_of(&product.1)),
        (1, 0, grey_of(&gtao.1)),
        (2, 0, reference),
    ];
    let titles = [
        "slicemap-ao (cosine)".to_string(),
        "GTAO 3x3 + denoiser".to_string(),
        "ray-traced reference".to_string(),
    ];
    tiles(images.size as usize, &titles, 1, &cells).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_stats_skip_masked_pixels_and_sign_the_bias() {
        // Errors +0.1, -0.3, +0.2 counted; the masked pixel's 0.9 would dominate every statistic.
        let values = [0.6f32, 0.2, 0.7, 0.0];
        let reference = [0.5, 0.5, 0.5, 0.9];
        let stats = error_stats(&values, &reference, &[false, false, false, true]).unwrap();
        assert!((stats.mae - 0.2).abs() < 1e-6, "{stats:?}");
        assert!((stats.bias - 0.0).abs() < 1e-6, "{stats:?}");
        assert!(
            (stats.rmse - (0.14f64 / 3.0).sqrt()).abs() < 1e-6,
            "{stats:?}"
        );
        assert!((stats.p99 - 0.3).abs() < 1e-6, "{stats:?}");
        assert!(error_stats(&values, &reference, &[true; 4]).is_none());
    }

    /// The plane seen from above reads exactly 1 in the exact reference: an image of ones
    /// scores 0, one of 0.75 scores 0.25 too dark; a mismatched image and a scene too large
    /// for the exact reference are refused.
    #[test]
    fn exact_score_counts_the_pixels_off_silhouettes_and_refuses_what_it_cannot_score() {
        let scene = Scene::builtin("plane").unwrap();
        let camera = Camera {
            eye: glam::DVec3::new(0.0, 2.0, 0.01),
            target: glam::DVec3::ZERO,
            up: glam::DVec3::Y,
            fovy_degrees: 40.0,
            ortho_height: None,
        };
        let (w, h) = (12, 10);
        let ones = vec![1.0f32; 120];
        let score = exact_score(&scene, &camera, w, h, 0.3, &ones).unwrap();
        assert!(score.pixels > 0 && score.pixels <= 120, "{score:?}");
        let e = score.stats.unwrap();
        assert!(e.mae < 1e-9 && e.p99 < 1e-9, "{e:?}");
        let e = exact_score(&scene, &camera, w, h, 0.3, &vec![0.75; 120])
            .unwrap()
            .stats
            .unwrap();
        assert!(
            (e.bias + 0.25).abs() < 1e-6 && (e.mae - 0.25).abs() < 1e-6,
            "{e:?}"
        );
        assert!(exact_score(&scene, &camera, w, h, 0.3, &ones[..119]).is_err());
        // The same plane at a radius 1000 times smaller needs about 10^6 times the columns.
        assert!(check_exact_score(&scene, 0.3).is_ok());
        assert!(check_exact_score(&scene, 3e-4).is_err());
        assert!(
            check_exact_score(&scene, -0.3).is_err() && check_exact_score(&scene, 0.0).is_err()
        );
    }

    #[test]
    fn pareto_keeps_only_undominated_configurations_fastest_first() {
        let mean = |label: &str, ms: f64, mae: f64| Mean {
            label: label.into(),
            method: "m",
            size: 1,
            ms,
            exact: mae,
            ray_traced: mae,
        };
        let means = [
            mean("slow and good", 10.0, 0.01),
            mean("dominated", 5.0, 0.05),
            mean("fast", 1.0, 0.04),
            mean("middle", 4.0, 0.02),
        ];
        let front: Vec<&str> = pareto(&means, |m| m.exact)
            .iter()
            .map(|m| m.label.as_str())
            .collect();
        assert_eq!(front, ["fast", "middle", "slow and good"]);
    }
}
