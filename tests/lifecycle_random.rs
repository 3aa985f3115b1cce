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
//! A failing sequence is shrunk before it is reported: run again from a module made afresh
//! with calls left out, halves first, then quarters, down to single calls, for as long as it
//! still fails, and printed as the calls that are left.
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
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Closed,
    Open,
    Thin,
    Indexed,
}

/// One call of a sequence, drawn before the sequence runs, so that a failing one can be run
/// again with calls left out. A call that does not apply (adding an object the module holds,
/// removing one it does not) does nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Call {
    Add {
        object: usize,
        kind: Kind,
        motion: Motion,
    },
    Remove {
        object: usize,
    },
    /// A step of `(x, z) * 0.05` world units.
    Move {
        object: usize,
        x: i8,
        z: i8,
    },
    InvalidateStaticCache,
    /// To size 0 (the creation's) or 1.
    Resize {
        size: usize,
    },
    /// To radius 0 (the creation's) or 1.
    SetRadius {
        radius: usize,
    },
    /// The host recreates its G-buffer (new images and views, maybe the old handle values).
    RecreateGbuffer,
    /// A frame recorded and thrown away: reset unsubmitted, or submitted anyway.
    Discard {
        submit: bool,
    },
    /// A frame submitted and compared with the oracle's.
    Frame,
}

/// `calls` calls over `objects` scene objects.
fn draw_calls(rng: &mut Lcg, objects: usize, calls: usize) -> Vec<Call> {
    (0..calls)
        .map(|_| match rng.below(100) {
            0..=27 => Call::Add {
                object: rng.below(objects),
                kind: [Kind::Closed, Kind::Open, Kind::Thin, Kind::Indexed][rng.below(4)],
                motion: [Motion::Static, Motion::Dynamic][rng.below(2)],
            },
            28..=37 => Call::Remove {
                object: rng.below(objects),
            },
            38..=49 => Call::Move {
                object: rng.below(objects),
                x: rng.below(5) as i8 - 2,
                z: rng.below(5) as i8 - 2,
            },
            50..=51 => Call::InvalidateStaticCache,
            52..=57 => Call::Resize { size: rng.below(2) },
            58 => Call::SetRadius {
                radius: rng.below(2),
            },
            59..=61 => Call::RecreateGbuffer,
            62..=69 => Call::Discard {
                submit: rng.below(2) == 0,
            },
            _ => Call::Frame,
        })
        .collect()
}

/// The calls of a failing run that a failure needs: `calls` with runs of calls left out, halves
/// first, then quarters and so on down to single calls (repeated until none can go), wherever
/// `fails` still holds without them.
fn shrink<C: Clone>(mut calls: Vec<C>, mut fails: impl FnMut(&[C]) -> bool) -> Vec<C> {
    let mut chunk = (calls.len() / 2).max(1);
    loop {
        let mut removed = false;
        let mut start = 0;
        while start < calls.len() {
            let end = (start + chunk).min(calls.len());
            let trial: Vec<C> = calls[..start]
                .iter()
                .chain(&calls[end..])
                .cloned()
                .collect();
            if fails(&trial) {
                calls = trial;
                removed = true;
            } else {
                start = end;
            }
        }
        if chunk > 1 {
            chunk /= 2;
        } else if !removed {
            return calls;
        }
    }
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

/// One sequence of calls from a module with `desc`'s settings and no objects: made afresh when
/// `fresh` (and then compared with one made afresh at the end), else the rig's. Returns the
/// frames it submitted, or what went wrong first.
#[allow(clippy::too_many_arguments)]
fn sequence(
    rig: &mut Rig,
    indices: &Buffer,
    oracles: &mut HashMap<String, (AoModule, Vec<ObjectId>)>,
    desc: ModuleDesc,
    calls: &[Call],
    fresh: bool,
    label: &str,
) -> Result<usize, String> {
    let ctx = rig.ctx.clone();
    let sizes = [(desc.width, desc.height), (32, 24)];
    let radii = [(desc.radius, desc.voxels_per_radius), (0.6, 3.0)];
    let slots = desc.frames_in_flight;
    let refused = |call: usize, e: slicemap_ao::Error| format!("{label}, call {call}: {e}");
    // The oracles are at their creation's memory here; what new ones take is counted.
    let mut oracle_bytes = 0;
    if fresh {
        rig.module = AoModule::new(&ctx, &desc).map_err(|e| refused(0, e))?;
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
    if !same {
        return Err(format!("{label}: not at the creation's settings"));
    }
    let created = ctx.allocated_bytes();
    let n = rig.geometry.objects.len();
    let mut held = Held {
        objects: vec![None; n],
    };
    let mut slot = 0;
    let mut frames = 0;
    for (k, call) in calls.iter().enumerate() {
        match *call {
            Call::Add {
                object,
                kind,
                motion,
            } => {
                if held.objects[object].is_none() {
                    let d = desc_of(rig, indices, object, kind, motion);
                    // SAFETY: as in `add_all`.
                    let id =
                        unsafe { rig.module.add_object(d.clone()) }.map_err(|e| refused(k, e))?;
                    held.objects[object] = Some((id, d));
                }
            }
            Call::Remove { object } => {
                if let Some((id, _)) = held.objects[object].take() {
                    rig.module.remove_object(id).map_err(|e| refused(k, e))?;
                }
            }
            Call::Move { object, x, z } => {
                let step = DVec3::new(x as f64 * 0.05, 0.0, z as f64 * 0.05);
                rig.transforms[object] = DMat4::from_translation(step) * rig.transforms[object];
                if let Some((id, d)) = &mut held.objects[object] {
                    d.world_from_object = rig.transforms[object];
                    let t = rig.transforms[object];
                    rig.module
                        .set_transform(*id, t)
                        .map_err(|e| refused(k, e))?;
                }
            }
            Call::InvalidateStaticCache => rig.module.invalidate_static_cache(),
            Call::Resize { size } => {
                let (w, h) = sizes[size];
                rig.module.resize(w, h).map_err(|e| refused(k, e))?;
                let d = *rig.module.desc();
                rig.gbuffer = Rig::gbuffer(&ctx, &d);
                rig.readback = Rig::readback(&ctx, &d);
            }
            Call::SetRadius { radius } => {
                let (r, v) = radii[radius];
                rig.module.set_radius(r, v).map_err(|e| refused(k, e))?;
            }
            Call::RecreateGbuffer => {
                let d = *rig.module.desc();
                rig.gbuffer = Rig::gbuffer(&ctx, &d);
            }
            Call::Discard { submit } => {
                let cmd = rig.submit.begin().unwrap();
                // SAFETY: `cmd` was just begun and the slot's last frame waited for.
                unsafe {
                    let inputs = rig.own_inputs(cmd);
                    rig.module
                        .begin_frame(cmd, slot)
                        .map_err(|e| refused(k, e))?;
                    rig.module
                        .record_frame(cmd, slot, &inputs)
                        .map_err(|e| refused(k, e))?;
                }
                rig.module.discard_frame(slot).map_err(|e| refused(k, e))?;
                if submit {
                    rig.submit.submit_and_wait().unwrap();
                }
            }
            Call::Frame => {
                let got = rig.frame(slot);
                let expected = oracle_frame(rig, oracles, &held, &mut oracle_bytes);
                let worst = max_diff(&got, &expected);
                if worst != 0.0 {
                    return Err(format!("{label}, call {k}: AO differs by {worst}"));
                }
                frames += 1;
                slot = (slot + 1) % slots;
            }
        }
    }
    if fresh {
        // Against a module made afresh, too.
        let got = rig.frame(slot);
        let made = AoModule::new(&ctx, rig.module.desc()).map_err(|e| refused(calls.len(), e))?;
        let tested = std::mem::replace(&mut rig.module, made);
        add_all(&mut rig.module, &held.objects);
        let expected = rig.frame(0);
        rig.module = tested;
        let worst = max_diff(&got, &expected);
        if worst != 0.0 {
            return Err(format!(
                "{label}: AO differs from a fresh module's by {worst}"
            ));
        }
    }
    // Everything removed, the creation's settings, every slot begun again: the memory of the
    // module's creation, nothing retired.
    for (id, _) in held.objects.iter_mut().filter_map(Option::take) {
        rig.module
            .remove_object(id)
            .map_err(|e| refused(calls.len(), e))?;
    }
    if (
        rig.module.desc().radius,
        rig.module.desc().voxels_per_radius,
    ) != radii[0]
    {
        let (r, v) = radii[0];
        rig.module
            .set_radius(r, v)
            .map_err(|e| refused(calls.len(), e))?;
    }
    rig.module
        .resize(desc.width, desc.height)
        .map_err(|e| refused(calls.len(), e))?;
    rig.gbuffer = Rig::gbuffer(&ctx, &desc);
    rig.readback = Rig::readback(&ctx, &desc);
    for s in 0..slots {
        rig.frame(s);
    }
    empty_oracles(rig, oracles);
    if rig.module.retired_count() != 0 {
        return Err(format!("{label}: retired objects wait"));
    }
    let (now, then) = (ctx.allocated_bytes(), created + oracle_bytes);
    if now != then {
        return Err(format!(
            "{label}: device memory after everything was removed: {now} bytes, {then} after creation"
        ));
    }
    Ok(frames)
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
            let drawn = draw_calls(&mut rng, rig.geometry.objects.len(), calls);
            let transforms = rig.transforms.clone();
            match sequence(
                &mut rig,
                &indices,
                &mut oracles,
                desc,
                &drawn,
                fresh,
                &label,
            ) {
                Ok(f) => frames += f,
                Err(failure) => {
                    // Each try from a module made afresh, the objects where the sequence
                    // found them, and oracles made afresh (they are the product too: a bug
                    // may have left them wrong).
                    let mut again = |calls: &[Call]| {
                        rig.transforms.clone_from(&transforms);
                        oracles.clear();
                        sequence(&mut rig, &indices, &mut oracles, desc, calls, true, &label)
                            .is_err()
                    };
                    if !again(&drawn) {
                        panic!("{failure}\n(not again from a module made afresh) calls: {drawn:?}");
                    }
                    let needed = shrink(drawn.clone(), again);
                    panic!(
                        "{failure}\nshrunk to {} of its {} calls, from a module made afresh: {needed:?}",
                        needed.len(),
                        drawn.len()
                    );
                }
            }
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

/// The shrinker keeps what a failure needs and drops the rest: here the failure needs an add
/// of object 3 and, later, a frame.
#[test]
fn a_failing_sequence_shrinks_to_the_calls_it_needs() {
    let mut rng = Lcg(7);
    let mut calls = draw_calls(&mut rng, 6, 50);
    let add = Call::Add {
        object: 3,
        kind: Kind::Thin,
        motion: Motion::Static,
    };
    calls.insert(10, add);
    calls.push(Call::Frame);
    let fails = |c: &[Call]| {
        c.iter()
            .position(|x| *x == add)
            .is_some_and(|i| c[i..].contains(&Call::Frame))
    };
    assert!(fails(&calls));
    let mut tries = 0;
    let needed = shrink(calls, |c| {
        tries += 1;
        fails(c)
    });
    assert_eq!(needed, vec![add, Call::Frame], "after {tries} tries");
}
