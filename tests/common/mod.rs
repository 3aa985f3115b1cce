//! Shared by the integration tests: a validated lavapipe context whose log must stay empty.
#![allow(dead_code)]

use glam::{DMat3, DVec3};
use slicemap_ao::scene::{Object, Scene, SceneDefaults};
use slicemap_ao::vk::validation::ValidationLog;
use slicemap_ao::vk::{Context, ContextDesc};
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

/// Rotates an object about its box centre.
pub fn rotated(mut o: Object, axis: DVec3, angle: f64) -> Object {
    let c = o.bounds().centre();
    let r = DMat3::from_axis_angle(axis.normalize(), angle);
    o.positions.iter_mut().for_each(|p| *p = c + r * (*p - c));
    o
}
