//! Tooling around the core.

pub mod animation;
pub mod baselines;
pub mod camera;
pub mod host;
pub mod png;
pub mod reference;
pub mod report;
pub mod scene;
