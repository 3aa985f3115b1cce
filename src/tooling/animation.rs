//! Animated runs: one object moves along a path while the rest stay, or the camera moves
//! through a static scene (the cascade levels scrolling), frame after frame, with per-frame
//! timings, the flicker figure, and the saving that caching static objects (and voxelizing
//! only the columns a scroll uncovers) brings.

use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::module::Motion;
use crate::module::{Pass, PassTimings};
use crate::tooling::camera::Camera;
use crate::tooling::host::{HostOptions, Settings, SlicemapAo};
use crate::tooling::scene::Scene;
use crate::vk::Context;
use glam::DVec3;
use std::sync::Arc;

pub use crate::tooling::host::WARM_UP_FRAMES;

/// What [`run`] animates.
#[derive(Debug, Clone, Copy)]
pub struct AnimationDesc {
    /// Timed frames with static objects cached (after [`WARM_UP_FRAMES`] untimed ones).
    pub frames: u32,
    /// Index of the scene object that moves (the others are static), unless `dynamic_share`
    /// says otherwise.
    pub moving: usize,
    /// The share of the scene's objects that move each frame (evenly spread over the object
    /// list, all along the same path), instead of the one `moving` object.
    pub dynamic_share: Option<f64>,
    /// Scene objects removed from the module and added again every frame, as when objects
    /// stream out and in: evenly spread over the static objects, or over the moving ones with
    /// `churn_dynamic`; their calls count in [`AnimationReport::record_cpu_ms`].
    pub churn: usize,
    /// `churn` takes the moving objects instead of the static ones.
    pub churn_dynamic: bool,
    /// Radius of the horizontal circle it moves along, world units: one turn over the run.
    pub path_radius: f64,
    /// Frames of the comparison run where every object is voxelized every frame (0: none); with
    /// a camera step, frames where every level is voxelized from scratch.
    pub uncached_frames: u32,
    /// Instead of moving an object: the scene stays static and the eye and target move by this
    /// step every frame.
    pub camera_step: Option<DVec3>,
    /// With or without a step: the camera also turns by this many degrees a frame about its
    /// up direction (through the eye), the scene static.
    pub camera_turn_degrees: Option<f64>,
    /// The module's layout and AO scale.
    pub options: HostOptions,
}

/// What [`run`] measured.
#[derive(Debug, Clone)]
pub struct AnimationReport {
    /// The grid the run used (level 0's window at the end, for a cascade).
    pub grid: SliceGrid,
    /// Every level's window at the end (one entry for a single grid).
    pub levels: Vec<SliceGrid>,
    /// With a camera step: the median voxelize milliseconds, in the same run, of frames that
    /// voxelize every level from scratch (the static cache invalidated before each).
    pub full_voxelize_ms: Option<f64>,
    /// GPU memory of the slicemap ([`crate::AoModule::slicemap_bytes`]).
    pub memory_bytes: u64,
    /// Pass timings of each timed, cached frame.
    pub frames: Vec<PassTimings>,
    /// CPU milliseconds of the module's recording calls, per timed frame.
    pub record_cpu_ms: Vec<f64>,
    /// Mean absolute frame-to-frame AO change over pixels whose visible surface did not move,
    /// per consecutive pair of frames.
    pub flicker: Vec<f64>,
    /// Median voxelize milliseconds with static objects cached.
    pub voxelize_cached: f64,
    /// Median voxelize milliseconds with every object voxelized every frame; `None` when
    /// [`AnimationDesc::uncached_frames`] is 0.
    pub voxelize_uncached: Option<f64>,
    /// Resident set size after the warm-up, KiB (Linux; 0 elsewhere).
    pub rss_start_kib: u64,
    /// Resident set size after the last cached frame, KiB (Linux; 0 elsewhere).
    pub rss_end_kib: u64,
}

impl AnimationReport {
    /// The report of a run on `r` after its warm-up: its grid and memory, the resident set
    /// now, nothing timed yet.
    fn started(r: &SlicemapAo) -> Self {
        Self {
            grid: r.grid,
            levels: r.module().level_grids(),
            full_voxelize_ms: None,
            memory_bytes: r.module().slicemap_bytes(),
            frames: Vec::new(),
            record_cpu_ms: Vec::new(),
            flicker: Vec::new(),
            voxelize_cached: 0.0,
            voxelize_uncached: None,
            rss_start_kib: rss_kib(),
            rss_end_kib: 0,
        }
    }

    /// Mean of [`Self::flicker`] over the frame pairs; 0 when there are none.
    pub fn mean_flicker(&self) -> f64 {
        if self.flicker.is_empty() {
            0.0
        } else {
            self.flicker.iter().sum::<f64>() / self.flicker.len() as f64
        }
    }

    /// Per-pass median of the cached frames' timings.
    pub fn median(&self) -> PassTimings {
        PassTimings::median(&self.frames)
    }

    /// Median of [`Self::record_cpu_ms`]; `None` without timed frames.
    pub fn median_record_cpu_ms(&self) -> Option<f64> {
        let mut v = self.record_cpu_ms.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    }
}

/// The moving object's offset from where the scene has it, at `frame` of `frames`.
pub fn path_offset(desc: &AnimationDesc, frame: u32) -> DVec3 {
    let a = std::f64::consts::TAU * frame as f64 / desc.frames.max(1) as f64;
    DVec3::new(a.cos() - 1.0, 0.0, a.sin()) * desc.path_radius
}

/// Mean absolute AO change between two frames over the pixels whose depth is the same in both
/// (and that see geometry): those whose visible surface did not move. `None` if there are none.
pub fn flicker(prev_ao: &[f32], prev_depth: &[f32], ao: &[f32], depth: &[f32]) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    let pixels = prev_ao.iter().zip(prev_depth).zip(ao.iter().zip(depth));
    for ((pa, pd), (a, d)) in pixels {
        if *d > 0.0 && d == pd {
            sum += (a - pa).abs() as f64;
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Mean absolute AO change between two frames of a moving camera over the pixels that see the
/// same surface point in both: each pixel's point (from its depth, through `world_from_clip`)
/// projected into the previous frame (`prev_clip_from_world`), taken where the previous
/// frame's nearest pixel sees a point within `tolerance` of it. `None` if there are none.
#[allow(clippy::too_many_arguments)]
pub fn reprojected_flicker(
    prev_ao: &[f32],
    prev_depth: &[f32],
    prev_clip_from_world: &glam::DMat4,
    prev_world_from_clip: &glam::DMat4,
    ao: &[f32],
    depth: &[f32],
    world_from_clip: &glam::DMat4,
    size: (u32, u32),
    tolerance: f64,
) -> Option<f64> {
    let (w, h) = (size.0 as usize, size.1 as usize);
    let point = |m: &glam::DMat4, x: usize, y: usize, d: f32| {
        let ndc = DVec3::new(
            (x as f64 + 0.5) / w as f64 * 2.0 - 1.0,
            (y as f64 + 0.5) / h as f64 * 2.0 - 1.0,
            d as f64,
        );
        m.project_point3(ndc)
    };
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if i >= depth.len() || depth[i] <= 0.0 {
                continue;
            }
            let p = point(world_from_clip, x, y, depth[i]);
            let q = prev_clip_from_world.project_point3(p);
            let (px, py) = ((q.x + 1.0) * 0.5 * w as f64, (q.y + 1.0) * 0.5 * h as f64);
            if !(px >= 0.0 && py >= 0.0 && px < w as f64 && py < h as f64) {
                continue;
            }
            let j = py as usize * w + px as usize;
            if j >= prev_depth.len() || prev_depth[j] <= 0.0 {
                continue;
            }
            let prev_point = point(
                prev_world_from_clip,
                px as usize,
                py as usize,
                prev_depth[j],
            );
            if (prev_point - p).length() <= tolerance {
                sum += (ao[i] - prev_ao[j]).abs() as f64;
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// How the camera of a camera run moves every frame.
#[derive(Debug, Clone, Copy)]
pub struct CameraMotion {
    /// The eye and target move by this.
    pub step: DVec3,
    /// The view direction turns by this many degrees about the up direction.
    pub turn_degrees: f64,
}

/// The camera of frame `frame` of a run whose camera moves by `motion` every frame.
pub fn stepped_camera(camera: &Camera, motion: CameraMotion, frame: u32) -> Camera {
    let offset = motion.step * frame as f64;
    let turn = glam::DQuat::from_axis_angle(
        camera.up.normalize_or_zero(),
        (motion.turn_degrees * frame as f64).to_radians(),
    );
    let eye = camera.eye + offset;
    Camera {
        eye,
        target: eye + turn * (camera.target - camera.eye),
        ..*camera
    }
}

/// Runs the animation: `desc.frames` timed frames with static objects cached, then
/// `desc.uncached_frames` with every object dynamic, for the comparison; with a camera step
/// or turn, the camera moves through the static scene instead (see `run_camera`).
pub fn run(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    settings: Settings,
    desc: &AnimationDesc,
) -> Result<AnimationReport> {
    if desc.camera_step.is_some() || desc.camera_turn_degrees.is_some() {
        if desc.churn > 0 {
            return Err(Error::InvalidArgument(
                "churn moves objects in and out of a static view: not with a moving camera".into(),
            ));
        }
        let motion = CameraMotion {
            step: desc.camera_step.unwrap_or(DVec3::ZERO),
            turn_degrees: desc.camera_turn_degrees.unwrap_or(0.0),
        };
        return run_camera(ctx, scene, camera, settings, desc, motion);
    }
    if desc.moving >= scene.objects.len() {
        return Err(Error::InvalidArgument(format!(
            "moving object {} out of range: the scene has {} objects",
            desc.moving,
            scene.objects.len()
        )));
    }
    let movers: Vec<usize> = match desc.dynamic_share {
        Some(share) => {
            if !(share.is_finite() && (0.0..=1.0).contains(&share)) {
                return Err(Error::InvalidArgument(format!(
                    "the dynamic share must be 0 to 1, got {share}"
                )));
            }
            // Object i moves when the running count of movers steps up at it.
            let count = |i: usize| (i as f64 * share).floor() as usize;
            (0..scene.objects.len())
                .filter(|&i| count(i + 1) > count(i))
                .collect()
        }
        None => vec![desc.moving],
    };
    let moves = |i: usize| movers.binary_search(&i).is_ok();
    let motion = |i: usize| {
        if moves(i) {
            Motion::Dynamic
        } else {
            Motion::Static
        }
    };
    let move_all = |r: &mut SlicemapAo, f: u32| -> Result<()> {
        for &i in &movers {
            r.move_object(i, path_offset(desc, f))?;
        }
        Ok(())
    };
    let pool: Vec<usize> = (0..scene.objects.len())
        .filter(|&i| moves(i) == desc.churn_dynamic)
        .collect();
    if desc.churn > pool.len() {
        return Err(Error::InvalidArgument(format!(
            "churn of {} objects a frame: the scene has {} {} objects",
            desc.churn,
            pool.len(),
            if desc.churn_dynamic {
                "moving"
            } else {
                "static"
            }
        )));
    }
    // Object (k + 1/2) n / churn of the pool, k < churn, leaves and comes back each frame (the
    // scenes' first object, a floor, stays); the module's CPU time of those calls.
    let churn = |r: &mut SlicemapAo| -> Result<f64> {
        let started = std::time::Instant::now();
        for k in 0..desc.churn {
            r.readd_object(pool[(2 * k + 1) * pool.len() / (2 * desc.churn)])?;
        }
        Ok(started.elapsed().as_secs_f64() * 1e3)
    };
    let mut r = SlicemapAo::with_options(ctx, scene, settings, motion, desc.options)?;
    for f in 0..WARM_UP_FRAMES {
        move_all(&mut r, f)?;
        churn(&mut r)?;
        r.render(camera)?;
    }
    let mut report = AnimationReport::started(&r);
    let mut prev: Option<(Vec<f32>, Vec<f32>)> = None;
    for f in 0..desc.frames {
        move_all(&mut r, f)?;
        let churn_ms = churn(&mut r)?;
        let (ao, depth, timings) = r.render_with_depth(camera)?;
        if let Some((pa, pd)) = &prev {
            if let Some(x) = flicker(pa, pd, &ao, &depth) {
                report.flicker.push(x);
            }
        }
        report.frames.push(timings);
        report.record_cpu_ms.push(r.record_cpu_ms() + churn_ms);
        prev = Some((ao, depth));
    }
    report.rss_end_kib = rss_kib();
    report.voxelize_cached = report.median().ms(Pass::Voxelize);
    drop(r);

    if desc.uncached_frames > 0 {
        let mut r =
            SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Dynamic, desc.options)?;
        let mut frames = Vec::new();
        for f in 0..WARM_UP_FRAMES + desc.uncached_frames {
            move_all(&mut r, f)?;
            let (_, t) = r.render(camera)?;
            if f >= WARM_UP_FRAMES {
                frames.push(t);
            }
        }
        report.voxelize_uncached = Some(PassTimings::median(&frames).ms(Pass::Voxelize));
    }
    Ok(report)
}

/// The camera run: every object static, the camera moving by `motion` every frame, the
/// flicker over reprojected pixels; then `desc.uncached_frames` frames with the static cache
/// invalidated before each, for the median full voxelization of every level.
fn run_camera(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    settings: Settings,
    desc: &AnimationDesc,
    motion: CameraMotion,
) -> Result<AnimationReport> {
    if !(motion.step.is_finite() && motion.turn_degrees.is_finite()) {
        return Err(Error::InvalidArgument(format!(
            "camera step and turn must be finite, got {} and {}",
            motion.step, motion.turn_degrees
        )));
    }
    let mut r = SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Static, desc.options)?;
    for f in 0..WARM_UP_FRAMES {
        r.render(&stepped_camera(camera, motion, f))?;
    }
    let mut report = AnimationReport::started(&r);
    // The same surface point: within 2% of R (a pixel's point moves with its footprint).
    let tolerance = 0.02 * settings.radius;
    let mut prev: Option<(Vec<f32>, Vec<f32>, Camera)> = None;
    for f in WARM_UP_FRAMES..WARM_UP_FRAMES + desc.frames {
        let cam = stepped_camera(camera, motion, f);
        let (ao, depth, timings) = r.render_with_depth(&cam)?;
        if let Some((pa, pd, pc)) = &prev {
            let x = reprojected_flicker(
                pa,
                pd,
                &r.clip_from_world(pc),
                &r.world_from_clip(pc),
                &ao,
                &depth,
                &r.world_from_clip(&cam),
                (settings.width, settings.height),
                tolerance,
            );
            if let Some(x) = x {
                report.flicker.push(x);
            }
        }
        report.frames.push(timings);
        report.record_cpu_ms.push(r.record_cpu_ms());
        prev = Some((ao, depth, cam));
    }
    report.rss_end_kib = rss_kib();
    report.voxelize_cached = report.median().ms(Pass::Voxelize);
    report.levels = r.module().level_grids();
    report.grid = report.levels[0];
    if desc.uncached_frames > 0 {
        let mut full = Vec::new();
        let last = WARM_UP_FRAMES + desc.frames;
        for f in last..last + desc.uncached_frames {
            r.invalidate_static_cache();
            let (_, t) = r.render(&stepped_camera(camera, motion, f))?;
            full.push(t);
        }
        report.full_voxelize_ms = Some(PassTimings::median(&full).ms(Pass::Voxelize));
    }
    Ok(report)
}

/// This process's resident set size in KiB, from /proc/self/statm (0 where there is none).
pub fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|p| p.parse::<u64>().ok())
        })
        .map_or(0, |pages| pages * 4)
}
