//! Tests that need the crate's test-only hooks.

use super::SlicemapAo;
use crate::module::SkipBarrier;
use crate::tooling::{Scene, Settings};
use crate::vk::{Context, ContextDesc};
use std::sync::Arc;

/// Leaving out the barrier between the repack's writes and the AO pass's reads must be seen by
/// synchronization validation: proof that it is on, so that the clean runs elsewhere mean
/// something.
#[test]
fn removing_the_repack_to_ao_barrier_is_a_hazard() {
    let scene = Scene::builtin("default").unwrap();
    let d = scene.defaults;
    let settings = Settings {
        radius: d.radius,
        voxels_per_radius: 4.0,
        width: 64,
        height: 48,
    };
    let ctx = Context::new(&ContextDesc { validate: true })
        .expect("a Vulkan 1.3 device with the validation layer (run scripts/setup.sh)");
    let log = ctx.validation().expect("validation is on");
    {
        let mut r = SlicemapAo::new(&ctx, &scene, settings).unwrap();
        r.skip_barrier = Some(SkipBarrier::RepackToAo);
        r.render(&d.camera()).unwrap();
    }
    assert_eq!(
        Arc::strong_count(&ctx),
        1,
        "something still holds the context"
    );
    drop(ctx);
    let messages = log.messages();
    assert!(
        messages
            .iter()
            .any(|m| m.id_name.contains("SYNC-HAZARD-READ-AFTER-WRITE")
                || m.id_name.contains("SYNC-HAZARD-READ_AFTER_WRITE")),
        "expected a read-after-write hazard, got: {:?}",
        messages.iter().map(|m| &m.id_name).collect::<Vec<_>>()
    );
}
