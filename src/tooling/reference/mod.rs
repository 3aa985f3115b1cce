//! CPU references.

pub mod ao;
pub mod cosine;
pub mod sparse;
pub mod voxels;

pub use sparse::{
    open_world_error, sparse_exact, sparse_exact_with, OpenWorldError, SparseOptions,
    SparseReference,
};
