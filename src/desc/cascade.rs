//! How large the slicemap may be, and how many cascade levels it may have.

/// Most levels a cascade may have (the AO pass's cascade block holds this many).
pub const MAX_LEVELS: u32 = 6;

/// How the module sizes its slicemap (see docs/cascades.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CascadeDesc {
    /// GPU memory for all slicemap images and buffers, bytes (default 64 MiB). A scene whose
    /// single grid fits keeps it; a larger one gets camera-following levels within it.
    pub budget_bytes: u64,
    /// Force a cascade of this many levels (1 to [`MAX_LEVELS`]), even for a scene that fits
    /// one grid; `None`: a single grid when it fits, else as many levels as cover the scene
    /// (while the coarsest keeps at least half a voxel per R).
    pub levels: Option<u32>,
    /// Place each level's slices along the depth axis over what the frame sees (the nearest
    /// of it first, read back from the depth of an earlier frame), rather than centred on the
    /// eye. Default true; false gives eye-centred levels.
    pub follow_view: bool,
}

impl Default for CascadeDesc {
    fn default() -> Self {
        Self {
            budget_bytes: 64 << 20,
            levels: None,
            follow_view: true,
        }
    }
}
