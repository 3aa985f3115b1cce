//! Tooling around the core (feature "tooling"): the standalone host, scenes, CPU references,
//! screen-space baselines, the report and the animated runs. The core never imports it.
//!
//! [`SlicemapAo`] creates everything but the context itself and waits for each frame; AO comes
//! back per pixel, row 0 at the top, 1 = unoccluded.
//!
//! ```
//! use slicemap_ao::tooling::{Camera, Scene, Settings, SlicemapAo};
//! use slicemap_ao::{Context, ContextDesc};
//!
//! let ctx = Context::new(&ContextDesc { validate: false })?;
//! let scene = Scene::builtin("plane")?;
//! let d = scene.defaults;
//! let camera = Camera {
//!     eye: d.eye, target: d.target, up: d.up, fovy_degrees: d.fovy_degrees, ortho_height: None,
//! };
//! let settings = Settings { radius: d.radius, voxels_per_radius: 4.0, width: 8, height: 8 };
//! let mut renderer = SlicemapAo::new(&ctx, &scene, settings)?;
//! let (ao, timings) = renderer.render(&camera)?;
//! assert_eq!(ao.len(), 8 * 8);
//! assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
//! assert!(timings.total() >= 0.0);
//! # Ok::<(), slicemap_ao::Error>(())
//! ```

pub mod animation;
pub mod baselines;
pub mod camera;
pub mod compare;
pub mod gpu;
pub mod host;
pub mod open_world;
pub mod png;
pub mod query;
pub mod reference;
pub mod report;
pub mod scene;

pub use baselines::Method;
pub use camera::Camera;
pub use host::{Settings, SlicemapAo};
pub use query::{QueryPoint, QueryProbe, QueryValue};
pub use scene::Scene;

// CPU mirrors of the passes' rules, which the references and the tests check the GPU against.
pub use crate::passes::ao::analytic_loads;
pub use crate::passes::repack::SlicemapBits;
pub use crate::passes::voxelize_surface::{voxelization, Voxelization};
