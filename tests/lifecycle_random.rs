//! Random orders of the module's calls against an oracle: objects of every kind (closed,
//! open, thin, indexed; static or dynamic) added, removed and moved, the static cache
//! invalidated, the image resized, R changed, the G-buffer's views destroyed and recreated,
//! frames submitted, thrown away, or thrown away and submitted anyway, over two or three slots.
//!
//! - After every submitted frame the AO is bit-identical to that of an oracle module with the
//!   same settings and objects: one module per setting, kept across the test, emptied and
//!   given the objects again before each comparison (a module made afresh each time would cost
//!   0.3 s on lavapipe, where a frame costs 3 ms). Every tenth sequence starts from a module
//!   made afresh, and ends compared with one; the others go on with the module the previous
//!   one left, emptied and back at its creation's settings.
//! - Once every object is removed, the settings are back to the creation's and every slot was
//!   begun again, the context's device memory is exactly what it was after the module was
//!   created (gpu-allocator's report), and nothing retired waits.
//!
//! All under synchronization validation.

mod common;

use ash::vk;
use common::rig::{max_diff, module_desc, Rig};
use common::validated;
use glam::{DMat4, DVec3};
use slicemap_ao::tooling::gpu::Buffer;
use slicemap_ao::tooling::Scene;
use slicemap_ao::{AoModule, IndexRef, ModuleDesc, Motion, ObjectDesc, ObjectId};
use std::collections::HashMap;

/// Sequences and calls a sequence in the suite.
const SEQUENCES: usize = 200;
const CALLS: usize = 50;

/// A fixed-seed generator (64-bit LCG, high bits).
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 33) as usize) % n.max(1)
    }
}

/// How an object is handed to the module.
#[derive(Debug, Clone, Copy)]
enum Kind {
    Closed,
    Open,
    Thin,
    Indexed,
}

/// What the tested module holds, to give an oracle the same: per scene object, its id and the
/// description it was added with (transform kept current).
struct Held {
    objects: Vec<Option<(ObjectId, ObjectDesc)>>,
}

/// The description of scene object `i` as `kind`, at the rig's transform.
fn desc_of(rig: &Rig, indices: &Buffer, i: usize, kind: Kind, motion: Motion) -> ObjectDesc {
    let mut d = rig.geometry.object_desc(i, motion, rig.module.grid());
    d.world_from_object = rig.transforms[i];
    match kind {
        Kind::Closed => {
            d.surface = false;
            d.thin_solid_thickness = None;
        }
        Kind::Open => {
            d.surface = true;
            d.thin_solid_thickness = None;
        }
        Kind::Thin => {
            d.surface = true;
            d.thin_solid_thickness = Some(0.5 * rig.module.grid().voxel);
        }
        Kind::Indexed => {
            // Index k names vertex k of the stream: the same triangles, drawn indexed.
            d.mesh.indices = Some(IndexRef {
                buffer: indices.handle(),
                offset: 0,
                index_type: vk::IndexType::UINT32,
            });
        }
    }
    d
}

/// `objects` added to `module`.
fn add_all(module: &mut AoModule, objects: &[Option<(ObjectId, ObjectDesc)>]) {
    for (_, d) in objects.iter().flatten() {
        // SAFETY: the rig's geometry and the index buffer outlive every module of the test.
        unsafe { module.add_object(d.clone()).unwrap() };
    }
}

/// The oracle for the rig's current settings, emptied and given `held`'s objects; created on
/// first use (the bytes it took then are added to `created_bytes`).
fn oracle_frame(
    rig: &mut Rig,
    oracles: &mut HashMap<String, (AoModule, Vec<ObjectId>)>,
    held: &Held,
    created_bytes: &mut u64,
) -> Vec<f32> {
    let desc = *rig.module.desc();
    let key = format!("{desc:?}");
    if !oracles.contains_key(&key) {
        let before = rig.ctx.allocated_bytes();
        let module = AoModule::new(&rig.ctx, &desc).unwrap();
        *created_bytes += rig.ctx.allocated_bytes() - before;
        oracles.insert(key.clone(), (module, Vec::new()));
    }
    let (oracle, ids) = oracles.get_mut(&key).unwrap();
    for id in ids.drain(..) {
        oracle.remove_object(id).unwrap();
    }
    for (_, d) in held.objects.iter().flatten() {
        // SAFETY: as in `add_all`.
        ids.push(unsafe { oracle.add_object(d.clone()).unwrap() });
    }
    std::mem::swap(&mut rig.module, oracle);
    let ao = rig.frame(0);
    std::mem::swap(&mut rig.module, oracle);
    ao
}

/// Empties every oracle and begins its slot again: each is back at its creation's memory.
fn empty_oracles(rig: &mut Rig, oracles: &mut HashMap<String, (AoModule, Vec<ObjectId>)>) {
    for (oracle, ids) in oracles.values_mut() {
        for id in ids.drain(..) {
            oracle.remove_object(id).unwrap();
        }
        // Slot 0 begun again (its last frame completed) destroys what waited for it; the frame
        // is thrown away unsubmitted.
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; the oracle's last frame was waited for.
        unsafe { oracle.begin_frame(cmd, 0).unwrap() };
        oracle.discard_frame(0).unwrap();
    }
}

/// One sequence of `calls` random calls from a module with `desc`'s settings and no objects:
/// made afresh when `fresh` (and then compared with one made afresh at the end), else the
/// rig's; returns the frames it submitted.
#[allow(clippy::too_many_arguments)]
fn sequence(
    rig: &mut Rig,
    indices: &Buffer,
    oracles: &mut HashMap<String, (AoModule, Vec<ObjectId>)>,
    desc: ModuleDesc,
    rng: &mut Lcg,
    calls: usize,
    fresh: bool,
    label: &str,
) -> usize {
    let ctx = rig.ctx.clone();
    let sizes = [(desc.width, desc.height), (32, 24)];
    let radii = [(desc.radius, desc.voxels_per_radius), (0.6, 3.0)];
    let slots = desc.frames_in_flight;
    // The oracles are at their creation's memory here; what new ones take is counted.
    let mut oracle_bytes = 0;
    if fresh {
        rig.module = AoModule::new(&ctx, &desc).unwrap();
        rig.gbuffer = Rig::gbuffer(&ctx, &desc);
        rig.readback = Rig::readback(&ctx, &desc);
    }
    let now = rig.module.desc();
    let same = (
        now.width,
        now.height,
        now.radius,
        now.voxels_per_radius,
        now.frames_in_flight,
    ) == (
        desc.width,
        desc.height,
        desc.radius,
        desc.voxels_per_radius,
        desc.frames_in_flight,
    );
    assert!(same, "{label}: the creation's settings");
    let created = ctx.allocated_bytes();
    let n = rig.geometry.objects.len();
    let mut held = Held {
        objects: vec![None; n],
    };
    let mut slot = 0;
    let mut frames = 0;
    for call in 0..calls {
        match rng.below(100) {
            0..=27 => {
                let i = rng.below(n);
                if held.objects[i].is_none() {
                    let kind = [Kind::Closed, Kind::Open, Kind::Thin, Kind::Indexed][rng.below(4)];
                    let motion = [Motion::Static, Motion::Dynamic][rng.below(2)];
                    let d = desc_of(rig, indices, i, kind, motion);
                    // SAFETY: as in `add_all`.
                    let id = unsafe { rig.module.add_object(d.clone()).unwrap() };
                    held.objects[i] = Some((id, d));
                }
            }
            28..=37 => {
                let i = rng.below(n);
                if let Some((id, _)) = held.objects[i].take() {
                    rig.module.remove_object(id).unwrap();
                }
            }
            38..=49 => {
                let i = rng.below(n);
                let step = DVec3::new(
                    rng.below(5) as f64 * 0.05 - 0.1,
                    0.0,
                    rng.below(5) as f64 * 0.05 - 0.1,
                );
                rig.transforms[i] = DMat4::from_translation(step) * rig.transforms[i];
                if let Some((id, d)) = &mut held.objects[i] {
                    d.world_from_object = rig.transforms[i];
                    rig.module.set_transform(*id, rig.transforms[i]).unwrap();
                }
            }
            50..=51 => rig.module.invalidate_static_cache(),
            52..=57 => {
                let (w, h) = sizes[rng.below(2)];
                rig.module.resize(w, h).unwrap();
                let d = *rig.module.desc();
                rig.gbuffer = Rig::gbuffer(&ctx, &d);
                rig.readback = Rig::readback(&ctx, &d);
            }
            58 => {
                let (r, k) = radii[rng.below(2)];
                rig.module.set_radius(r, k).unwrap();
            }
            59..=61 => {
                // The host recreates its G-buffer (new images and views, maybe the old handle
                // values).
                let d = *rig.module.desc();
                rig.gbuffer = Rig::gbuffer(&ctx, &d);
            }
            62..=69 => {
                // A frame recorded and thrown away: reset unsubmitted, or submitted anyway.
                let cmd = rig.submit.begin().unwrap();
                // SAFETY: `cmd` was just begun and the slot's last frame waited for.
                unsafe {
                    let inputs = rig.own_inputs(cmd);
                    rig.module.begin_frame(cmd, slot).unwrap();
                    rig.module.record_frame(cmd, slot, &inputs).unwrap();
                }
                rig.module.discard_frame(slot).unwrap();
                if rng.below(2) == 0 {
                    rig.submit.submit_and_wait().unwrap();
                }
            }
            _ => {
                let got = rig.frame(slot);
                let expected = oracle_frame(rig, oracles, &held, &mut oracle_bytes);
                let worst = max_diff(&got, &expected);
                assert!(worst == 0.0, "{label}, call {call}: AO differs by {worst}");
                frames += 1;
                slot = (slot + 1) % slots;
            }
        }
    }
    if fresh {
        // Against a module made afresh, too.
        let got = rig.frame(slot);
        let made = AoModule::new(&ctx, rig.module.desc()).unwrap();
        let tested = std::mem::replace(&mut rig.module, made);
        add_all(&mut rig.module, &held.objects);
        let expected = rig.frame(0);
        rig.module = tested;
        assert_eq!(
            max_diff(&got, &expected),
            0.0,
            "{label}: against a fresh module"
        );
    }
    // Everything removed, the creation's settings, every slot begun again: the memory of the
    // module's creation, nothing retired.
    for (id, _) in held.objects.iter_mut().filter_map(Option::take) {
        rig.module.remove_object(id).unwrap();
    }
    if (
        rig.module.desc().radius,
        rig.module.desc().voxels_per_radius,
    ) != radii[0]
    {
        rig.module.set_radius(radii[0].0, radii[0].1).unwrap();
    }
    rig.module.resize(desc.width, desc.height).unwrap();
    rig.gbuffer = Rig::gbuffer(&ctx, &desc);
    rig.readback = Rig::readback(&ctx, &desc);
    for s in 0..slots {
        rig.frame(s);
    }
    empty_oracles(rig, oracles);
    assert_eq!(
        rig.module.retired_count(),
        0,
        "{label}: retired objects wait"
    );
    assert_eq!(
        ctx.allocated_bytes(),
        created + oracle_bytes,
        "{label}: device memory after everything was removed"
    );
    frames
}

/// The process's resident memory, MiB (Linux; 0 elsewhere).
fn rss_mib() -> f64 {
    let pages = std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<f64>().ok())
        .unwrap_or(0.0);
    pages * 4096.0 / (1 << 20) as f64
}

/// `sequences` sequences of `calls` calls, every `fresh_every`-th from a module made afresh.
fn run(sequences: usize, calls: usize, fresh_every: usize) {
    let scene = Scene::builtin("default").unwrap();
    let mut frames = 0;
    validated(|ctx| {
        let base = module_desc(&scene, 24, 16, 2);
        let mut rig = Rig::new(ctx, &scene, &base);
        let vertices: u32 = rig
            .geometry
            .objects
            .iter()
            .map(|o| o.vertex_count)
            .sum::<u32>()
            + rig.geometry.objects[0].first_vertex;
        let index_data: Vec<u8> = (0..vertices).flat_map(|i| i.to_le_bytes()).collect();
        let usage = vk::BufferUsageFlags::INDEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER;
        let indices = Buffer::with_data(ctx, "identity indices", &index_data, usage).unwrap();
        let mut oracles = HashMap::new();
        let mut rng = Lcg(0x5eed_1234_abcd_0001);
        let mut desc = base;
        for s in 0..sequences {
            let fresh = s % fresh_every == 0;
            if fresh {
                desc.frames_in_flight = 2 + rng.below(2);
            }
            let label = format!("sequence {s} ({} slots)", desc.frames_in_flight);
            let (r, indices) = (&mut rig, &indices);
            frames += sequence(
                r,
                indices,
                &mut oracles,
                desc,
                &mut rng,
                calls,
                fresh,
                &label,
            );
            if sequences < 20 {
                let (resident, n) = (rss_mib(), oracles.len());
                println!("{label}: {frames} frames, {n} oracles, resident {resident:.0} MiB");
            }
        }
        drop(oracles);
        drop(rig);
        drop(indices);
    });
    println!("{sequences} sequences of {calls} calls, {frames} frames submitted and compared");
    assert!(frames > sequences);
}

#[test]
fn random_call_sequences_agree_with_an_oracle_and_give_back_their_memory() {
    run(SEQUENCES, CALLS, 10);
}

/// 10,000 calls on one module: ten sequences of 1,000, each ending emptied and back at the
/// creation's settings, with the resident memory after each
/// (`cargo test --release --test lifecycle_random -- --ignored --nocapture`).
#[test]
#[ignore = "a soak of 10,000 calls, minutes on lavapipe"]
fn a_soak_of_ten_thousand_calls() {
    run(10, 1_000, usize::MAX);
}
