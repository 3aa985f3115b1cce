//! Where an object's triangles are: the host's buffers, read in place.

use ash::vk;

/// Vertex position formats the voxelizer reads (the fourth component, if any, is ignored).
pub const POSITION_FORMATS: [vk::Format; 3] = [
    vk::Format::R32G32B32_SFLOAT,
    vk::Format::R32G32B32A32_SFLOAT,
    vk::Format::R16G16B16A16_SFLOAT,
];

/// Where a mesh's triangles are: the caller's buffers, read in place.
///
/// The buffers need VERTEX_BUFFER (and INDEX_BUFFER) usage, and their contents must be
/// available to vertex attribute and index reads when the voxelization executes (the host's
/// upload barrier).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshRef {
    /// The host's vertex buffer (VERTEX_BUFFER usage).
    pub vertex_buffer: vk::Buffer,
    /// Byte offset of vertex 0's position in `vertex_buffer`: vertex n's position is read at
    /// `vertex_offset + n * vertex_stride`.
    pub vertex_offset: vk::DeviceSize,
    /// Bytes from one vertex to the next.
    pub vertex_stride: u32,
    /// Format of the position: one of [`POSITION_FORMATS`].
    pub position_format: vk::Format,
    /// The index buffer for an indexed mesh; `None` draws `count` vertices from `first`.
    pub indices: Option<IndexRef>,
    /// First index when indexed, else first vertex.
    pub first: u32,
    /// Index count when indexed, else vertex count (a triangle list: a multiple of 3).
    pub count: u32,
    /// Added to each index (indexed draws only).
    pub base_vertex: i32,
}

/// A mesh's index buffer, read in place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IndexRef {
    /// The host's index buffer (INDEX_BUFFER usage).
    pub buffer: vk::Buffer,
    /// Byte offset of index 0 in `buffer` (a multiple of the index size).
    pub offset: vk::DeviceSize,
    /// UINT16 or UINT32.
    pub index_type: vk::IndexType,
}

/// Bytes of one position in `format` (one of [`POSITION_FORMATS`]): the smallest vertex stride
/// a mesh of that format can have.
pub(crate) fn position_bytes(format: vk::Format) -> u32 {
    match format {
        vk::Format::R16G16B16A16_SFLOAT => 8,
        vk::Format::R32G32B32_SFLOAT => 12,
        _ => 16,
    }
}
