//! Shared by the integration tests: a validated lavapipe context whose log must stay empty.
#![allow(dead_code)]

pub mod rig;

use glam::{DMat3, DVec3, DVec4};
use slicemap_ao::tooling::reference::voxels as reference;
use slicemap_ao::tooling::scene::{Object, Scene, SceneDefaults};
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::SliceGrid;
use slicemap_ao::ValidationLog;
use slicemap_ao::{Context, ContextDesc};
use std::sync::Arc;

/// Runs `f` with a context under validation (synchronization validation and best practices),
/// destroys everything, then fails on any message not on the allow-list (leaks included).
pub fn validated<T>(f: impl FnOnce(&Arc<Context>) -> T) -> T {
    let (value, log) = validated_log(f);
    assert_clean(&log);
    value
}

/// Like `validated`, but hands the log back instead of asserting on it.
pub fn validated_log<T>(f: impl FnOnce(&Arc<Context>) -> T) -> (T, Arc<ValidationLog>) {
    let ctx = Context::new(&ContextDesc { validate: true })
        .expect("a Vulkan 1.3 device with the validation layer (run scripts/setup.sh)");
    let log = ctx.validation().expect("validation is on");
    let value = f(&ctx);
    assert_eq!(
        Arc::strong_count(&ctx),
        1,
        "something still holds the context"
    );
    drop(ctx);
    (value, log)
}

pub fn assert_clean(log: &ValidationLog) {
    let messages = log.messages();
    let text: Vec<String> = messages
        .iter()
        .map(|m| format!("[{}] {}", m.id_name, m.text))
        .collect();
    assert!(
        messages.is_empty(),
        "validation reported {} message(s):\n{}",
        messages.len(),
        text.join("\n")
    );
    let c = log.counts();
    assert_eq!((c.errors, c.warnings), (0, 0));
}

pub fn scene(objects: Vec<Object>, radius: f64) -> Scene {
    let mut s = Scene::new(objects).expect("a valid scene");
    s.defaults = SceneDefaults {
        radius,
        ..s.defaults
    };
    s
}

/// Moves an object by `d`.
pub fn translated(mut o: Object, d: DVec3) -> Object {
    o.positions.iter_mut().for_each(|p| *p += d);
    o
}

/// Rotates an object about its box centre.
pub fn rotated(mut o: Object, axis: DVec3, angle: f64) -> Object {
    let c = o.bounds().centre();
    let r = DMat3::from_axis_angle(axis.normalize(), angle);
    o.positions.iter_mut().for_each(|p| *p = c + r * (*p - c));
    o
}

/// The scene's default camera.
pub fn camera_of(s: &Scene) -> Camera {
    s.defaults.camera()
}

/// The world ray (origin, direction) through each pixel's centre, row 0 at the top.
pub fn pixel_rays(r: &SlicemapAo, camera: &Camera) -> Vec<(DVec3, DVec3)> {
    let (w, h) = (r.settings.width, r.settings.height);
    let inv = r.world_from_clip(camera);
    let unproject = |x: f64, y: f64, z: f64| {
        let p = inv * DVec4::new(x, y, z, 1.0);
        p.truncate() / p.w
    };
    let mut rays = Vec::new();
    for j in 0..h {
        for i in 0..w {
            let (x, y) = (
                (i as f64 + 0.5) / w as f64 * 2.0 - 1.0,
                (j as f64 + 0.5) / h as f64 * 2.0 - 1.0,
            );
            let (a, b) = (unproject(x, y, 1.0), unproject(x, y, 0.5));
            rays.push((a, (b - a).normalize()));
        }
    }
    rays
}

/// The GPU slicemap against the CPU voxelizer.
pub struct Comparison {
    pub filled: usize,
    pub ambiguous: usize,
    pub mismatches: usize,
    pub grid: SliceGrid,
    /// The GPU's bits, voxel (i, j, k) at (k * height + j) * width + i.
    pub gpu: Vec<bool>,
}

/// Voxelizes `scene` (voxel R / 4) on the GPU and on the CPU and counts the voxels that differ
/// outside those the CPU marks as ambiguous.
pub fn compare_with_cpu(ctx: &Arc<Context>, scene: &Scene, radius: f64) -> Comparison {
    let settings = Settings {
        radius,
        voxels_per_radius: 4.0,
        width: 8,
        height: 8,
    };
    let mut r = SlicemapAo::new(ctx, scene, settings).expect("renderer");
    compare_renderer_with_cpu(&mut r, scene)
}

/// Voxelizes what `r` holds on the GPU and `scene` (the same objects, where `r` has them) on
/// the CPU, over `r`'s grid, and counts the voxels that differ outside those the CPU marks as
/// ambiguous.
pub fn compare_renderer_with_cpu(r: &mut SlicemapAo, scene: &Scene) -> Comparison {
    let bits = r.voxelize_and_read().expect("voxelize");
    let cpu = reference::voxelize(scene, &r.grid);
    let (mut filled, mut ambiguous, mut mismatches) = (0, 0, 0);
    let mut gpu = vec![false; cpu.filled.len()];
    for k in 0..cpu.slices {
        for j in 0..cpu.height {
            for i in 0..cpu.width {
                let idx = cpu.index(i, j, k);
                gpu[idx] = bits.get(i, j, k);
                filled += cpu.filled[idx] as usize;
                if cpu.ambiguous[idx] {
                    ambiguous += 1;
                } else if cpu.filled[idx] != gpu[idx] {
                    mismatches += 1;
                }
            }
        }
    }
    Comparison {
        filled,
        ambiguous,
        mismatches,
        grid: r.grid,
        gpu,
    }
}

/// An open quad (two triangles) with corners in order around it.
pub fn open_quad(name: &str, corners: [DVec3; 4]) -> Object {
    Object {
        name: name.into(),
        positions: corners.to_vec(),
        normals: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// A GLB container: the JSON chunk (space-padded) and the binary chunk (zero-padded).
pub fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    glb_container(&serde_json::to_vec(json).unwrap(), bin)
}

/// A GLB container around a JSON chunk of any bytes (JSON or not) and a binary chunk, padded
/// as [`glb`] pads them.
pub fn glb_container(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut text = json.to_vec();
    text.resize(text.len().div_ceil(4) * 4, b' ');
    let mut bin = bin.to_vec();
    bin.resize(bin.len().div_ceil(4) * 4, 0);
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}
