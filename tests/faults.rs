//! Running out of device memory: `Context::fail_allocation_after(n)` (feature
//! `fault-injection`, which this crate's tests turn on) makes the n-th device allocation from
//! now fail, for every n that `AoModule::new`, `resize` and `set_radius` reach, and the first
//! frame's (`add_object` makes none). Each failure is an `Err` that leaks nothing (the allocator's
//! report is back at its level before the call) and leaves the module as it was: the next
//! frame is bit-identical to a fresh module's. Under synchronization validation, whose
//! leak checks at device destruction fail the test too.

mod common;

use common::rig::{max_diff, module_desc, Rig};
use common::validated;
use slicemap_ao::tooling::Scene;
use slicemap_ao::{AoModule, Error};

fn scene() -> Scene {
    Scene::builtin("default").unwrap()
}

/// Calls `f` with the n-th allocation failing, for n = 0, 1, ... until it succeeds; checks
/// every failure is `Error::Memory` with nothing left allocated by it. Returns how many
/// allocations `f` makes.
fn fail_each_allocation<T>(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    what: &str,
    mut f: impl FnMut() -> slicemap_ao::Result<T>,
) -> u64 {
    for n in 0..10_000u64 {
        let before = ctx.allocated_bytes();
        ctx.fail_allocation_after(Some(n));
        let result = f();
        ctx.fail_allocation_after(None);
        match result {
            Ok(_) => return n,
            Err(Error::Memory(message)) => {
                assert!(
                    message.contains("out of device memory"),
                    "{what}: {message}"
                );
                assert_eq!(
                    ctx.allocated_bytes(),
                    before,
                    "{what} failing at allocation {n} leaked device memory"
                );
            }
            Err(e) => panic!("{what} failing at allocation {n}: {e}"),
        }
    }
    panic!("{what} never succeeded");
}

#[test]
fn every_allocation_of_new_can_fail_and_leaks_nothing() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 32, 24, 2);
        let baseline = ctx.allocated_bytes();
        let n = fail_each_allocation(ctx, "AoModule::new", || AoModule::new(ctx, &desc));
        println!("AoModule::new makes {n} allocations");
        assert!(n > 4, "AoModule::new allocated only {n} times");
        assert_eq!(ctx.allocated_bytes(), baseline);
    });
}

#[test]
fn a_failed_resize_or_set_radius_leaves_the_module_as_it_was() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 32, 24, 2);
        let expected = Rig::new(ctx, &scene(), &desc).frame(0);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        rig.frame(0);
        let mut failures = 0;
        for n in 0.. {
            ctx.fail_allocation_after(Some(n));
            let resized = rig.module.resize(48, 40);
            ctx.fail_allocation_after(None);
            if resized.is_ok() {
                break;
            }
            assert!(matches!(resized, Err(Error::Memory(_))), "{resized:?}");
            failures += 1;
            // Still 32 x 24: its next frame is a fresh module's.
            let ao = rig.frame(failures % 2);
            assert_eq!(max_diff(&ao, &expected), 0.0, "after resize failing at {n}");
        }
        println!("resize failed at each of its {failures} allocations");
        assert!(failures > 0);
        // Back to the first size, then R.
        rig.module.resize(32, 24).unwrap();
        let mut failures = 0;
        for n in 0.. {
            ctx.fail_allocation_after(Some(n));
            let changed = rig.module.set_radius(0.6, 4.0);
            ctx.fail_allocation_after(None);
            if changed.is_ok() {
                break;
            }
            assert!(matches!(changed, Err(Error::Memory(_))), "{changed:?}");
            failures += 1;
            let ao = rig.frame(failures % 2);
            assert_eq!(
                max_diff(&ao, &expected),
                0.0,
                "after set_radius failing at {n}"
            );
        }
        println!("set_radius failed at each of its {failures} allocations");
        assert!(failures > 0);
    });
}

/// `add_object` allocates nothing; the first frame with overlapping objects makes the one
/// allocation recording can make (the overlap scratch), and failing it fails that frame's
/// voxelize with `Error::Memory`: the host discards the frame, nothing leaks, and the next
/// frame is a fresh module's.
#[test]
fn add_object_allocates_nothing_and_a_failed_first_overlap_frame_is_discarded_cleanly() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 32, 24, 2);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        // The box again, over itself: two overlap layers.
        let before = ctx.allocated_bytes();
        let twice = |rig: &mut Rig| {
            let mut d =
                rig.geometry
                    .object_desc(2, slicemap_ao::Motion::Dynamic, rig.module.grid());
            d.world_from_object = rig.transforms[2];
            // SAFETY: the rig's geometry outlives its module (field order).
            unsafe { rig.module.add_object(d).unwrap() };
        };
        twice(&mut rig);
        assert_eq!(
            ctx.allocated_bytes(),
            before,
            "add_object allocates nothing"
        );
        let cmd = rig.submit.begin().unwrap();
        ctx.fail_allocation_after(Some(0));
        // SAFETY: `cmd` was just begun; it is reset unsubmitted below.
        let voxelized = unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0)
        };
        ctx.fail_allocation_after(None);
        assert!(matches!(voxelized, Err(Error::Memory(_))), "{voxelized:?}");
        rig.module.discard_frame(0).unwrap();
        assert_eq!(ctx.allocated_bytes(), before, "the failed frame leaked");
        let ao = rig.frame(1);
        assert!(ctx.allocated_bytes() > before, "the scratch exists now");
        let mut fresh = Rig::new(ctx, &scene(), &desc);
        twice(&mut fresh);
        let expected = fresh.frame(0);
        assert_eq!(
            max_diff(&ao, &expected),
            0.0,
            "the frame after the failed one"
        );
    });
}
