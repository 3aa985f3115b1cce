//! Random orders of the module's calls against a fresh module: objects added (static or
//! dynamic), removed and moved, the static cache invalidated, the image resized, R changed,
//! frames submitted or discarded over two slots. After each sequence the module's next frame
//! must be bit-identical to that of a fresh module given the same objects and settings, and
//! once its objects are removed and its slots begun again nothing retired may wait. Under
//! synchronization validation.

mod common;

use common::rig::{max_diff, module_desc, Rig};
use common::validated;
use glam::{DMat4, DVec3};
use slicemap_ao::tooling::Scene;
use slicemap_ao::{AoModule, Motion, ObjectId};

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

/// What the tested module holds, to rebuild it fresh: per scene object, its id and motion.
struct Held {
    ids: Vec<Option<(ObjectId, Motion)>>,
}

fn add(rig: &mut Rig, held: &mut Held, i: usize, motion: Motion) {
    let mut d = rig.geometry.object_desc(i, motion, rig.module.grid());
    d.world_from_object = rig.transforms[i];
    // SAFETY: the rig's geometry buffers outlive the module (the rig's field order).
    let id = unsafe { rig.module.add_object(d).unwrap() };
    held.ids[i] = Some((id, motion));
}

/// A fresh module with `rig`'s settings, objects and transforms, in place of the rig's own,
/// which is returned.
fn fresh_in(rig: &mut Rig, held: &Held) -> AoModule {
    let desc = *rig.module.desc();
    let fresh = AoModule::new(&rig.ctx, &desc).unwrap();
    let tested = std::mem::replace(&mut rig.module, fresh);
    for (i, h) in held.ids.iter().enumerate() {
        if let Some((_, motion)) = h {
            let mut d = rig.geometry.object_desc(i, *motion, rig.module.grid());
            d.world_from_object = rig.transforms[i];
            // SAFETY: as in `add`.
            unsafe { rig.module.add_object(d).unwrap() };
        }
    }
    tested
}

#[test]
fn random_call_sequences_agree_with_a_fresh_module() {
    let scene = Scene::builtin("default").unwrap();
    let sizes = [(24, 16), (32, 24)];
    let radii = [(0.5, 4.0), (0.6, 3.0)];
    let sequences = 24;
    let calls = 30;
    let mut frames = 0;
    validated(|ctx| {
        let mut rng = Lcg(0x5eed_1234_abcd_0001);
        for s in 0..sequences {
            let mut desc = module_desc(&scene, sizes[0].0, sizes[0].1, 2);
            desc.radius = radii[0].0;
            let mut rig = Rig::new(ctx, &scene, &desc);
            let n = rig.geometry.objects.len();
            // The rig adds every object as static; start from nothing instead.
            rig.module = AoModule::new(ctx, &desc).unwrap();
            let mut held = Held { ids: vec![None; n] };
            let mut slot = 0;
            for _ in 0..calls {
                match rng.below(9) {
                    0 | 1 => {
                        let i = rng.below(n);
                        if held.ids[i].is_none() {
                            let motion = [Motion::Static, Motion::Dynamic][rng.below(2)];
                            add(&mut rig, &mut held, i, motion);
                        }
                    }
                    2 => {
                        let i = rng.below(n);
                        if let Some((id, _)) = held.ids[i].take() {
                            rig.module.remove_object(id).unwrap();
                        }
                    }
                    3 => {
                        let i = rng.below(n);
                        let step = DVec3::new(
                            rng.below(5) as f64 * 0.05 - 0.1,
                            0.0,
                            rng.below(5) as f64 * 0.05 - 0.1,
                        );
                        rig.transforms[i] = DMat4::from_translation(step) * rig.transforms[i];
                        if let Some((id, _)) = held.ids[i] {
                            rig.module.set_transform(id, rig.transforms[i]).unwrap();
                        }
                    }
                    4 => rig.module.invalidate_static_cache(),
                    5 => {
                        let (w, h) = sizes[rng.below(2)];
                        rig.module.resize(w, h).unwrap();
                        let d = *rig.module.desc();
                        rig.gbuffer = Rig::gbuffer(ctx, &d);
                        rig.readback = Rig::readback(ctx, &d);
                    }
                    6 => {
                        let (r, k) = radii[rng.below(2)];
                        rig.module.set_radius(r, k).unwrap();
                    }
                    7 => {
                        // A frame recorded and discarded (the host resets its command buffer).
                        let cmd = rig.submit.begin().unwrap();
                        // SAFETY: `cmd` was just begun; it is reset unsubmitted.
                        unsafe {
                            let inputs = rig.own_inputs(cmd);
                            rig.module.begin_frame(cmd, slot).unwrap();
                            rig.module.record_frame(cmd, slot, &inputs).unwrap();
                        }
                        rig.module.discard_frame(slot).unwrap();
                    }
                    _ => {
                        rig.frame(slot);
                        frames += 1;
                        slot = 1 - slot;
                    }
                }
            }
            let got = rig.frame(slot);
            let tested = fresh_in(&mut rig, &held);
            let expected = rig.frame(0);
            assert_eq!(max_diff(&got, &expected), 0.0, "sequence {s}");
            // The tested module, emptied and with both slots begun again, keeps nothing
            // retired.
            let _fresh = std::mem::replace(&mut rig.module, tested);
            for (id, _) in held.ids.iter_mut().filter_map(Option::take) {
                rig.module.remove_object(id).unwrap();
            }
            rig.frame(0);
            rig.frame(1);
            assert_eq!(rig.module.retired_count(), 0, "sequence {s}");
        }
    });
    println!("{sequences} sequences of {calls} calls, {frames} frames submitted");
    assert!(frames > sequences);
}
