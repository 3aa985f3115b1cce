//! Barriers described as the access before and the access after (vk-sync style), turned into
//! synchronization2 `VkImageMemoryBarrier2`s. Call sites say *what* is ordered; this file says
//! *how* each access maps to stages, access masks and layouts.

use ash::vk;

/// One way a pass touches an image or buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// No earlier access in this command buffer that matters (first use; contents undefined).
    Nothing,
    /// Written as a colour attachment, layout COLOR_ATTACHMENT_OPTIMAL.
    ColorAttachmentWrite,
    /// Depth-tested and written as a depth attachment, layout DEPTH_ATTACHMENT_OPTIMAL.
    DepthAttachmentWrite,
    /// Storage image read by a compute shader (layout GENERAL).
    ComputeStorageRead,
    /// Storage image written by a compute shader (layout GENERAL).
    ComputeStorageWrite,
    /// Storage image read and written by a compute shader (layout GENERAL).
    ComputeStorageReadWrite,
    /// Storage buffer or image read and written (atomics) by a fragment shader (layout GENERAL).
    FragmentStorageReadWrite,
    /// Sampled (texelFetch) in a fragment shader, layout SHADER_READ_ONLY_OPTIMAL; for a buffer,
    /// read as a uniform texel buffer (the repacked slicemap).
    FragmentSampledRead,
    /// Sampled in a compute shader, layout SHADER_READ_ONLY_OPTIMAL.
    ComputeSampledRead,
    /// A buffer read as a uniform texel buffer by vertex, fragment and compute shaders: the
    /// repacked slicemap, read by the AO pass and by host shaders' queries.
    ShaderTexelRead,
    /// Sampled in a fragment shader while the image stays in GENERAL (the R8 slicemap, which
    /// a compute pass writes every frame).
    FragmentSampledReadGeneral,
    /// Source of a copy, layout TRANSFER_SRC_OPTIMAL.
    TransferRead,
    /// Destination of a copy, layout TRANSFER_DST_OPTIMAL.
    TransferWrite,
    /// Read by the host after the submission completes (buffers: no layout).
    HostRead,
}

impl Access {
    /// The pipeline stages of the access.
    pub fn stage(self) -> vk::PipelineStageFlags2 {
        use vk::PipelineStageFlags2 as S;
        match self {
            Access::Nothing => S::NONE,
            Access::ColorAttachmentWrite => S::COLOR_ATTACHMENT_OUTPUT,
            Access::DepthAttachmentWrite => S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            Access::ComputeStorageRead
            | Access::ComputeStorageWrite
            | Access::ComputeStorageReadWrite
            | Access::ComputeSampledRead => S::COMPUTE_SHADER,
            Access::FragmentSampledRead
            | Access::FragmentSampledReadGeneral
            | Access::FragmentStorageReadWrite => S::FRAGMENT_SHADER,
            Access::ShaderTexelRead => S::VERTEX_SHADER | S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
            Access::TransferRead | Access::TransferWrite => S::COPY,
            Access::HostRead => S::HOST,
        }
    }

    /// The memory access flags of the access.
    pub fn access(self) -> vk::AccessFlags2 {
        use vk::AccessFlags2 as A;
        match self {
            Access::Nothing => A::NONE,
            Access::ColorAttachmentWrite => A::COLOR_ATTACHMENT_WRITE,
            // Depth testing reads as well as writes the attachment.
            Access::DepthAttachmentWrite => {
                A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE
            }
            Access::ComputeStorageRead => A::SHADER_STORAGE_READ,
            Access::ComputeStorageWrite => A::SHADER_STORAGE_WRITE,
            Access::ComputeStorageReadWrite | Access::FragmentStorageReadWrite => {
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE
            }
            // Best practices: SHADER_READ, not SHADER_SAMPLED_READ, with SHADER_READ_ONLY_OPTIMAL.
            Access::FragmentSampledRead
            | Access::FragmentSampledReadGeneral
            | Access::ComputeSampledRead
            | Access::ShaderTexelRead => A::SHADER_READ,
            Access::TransferRead => A::TRANSFER_READ,
            Access::TransferWrite => A::TRANSFER_WRITE,
            Access::HostRead => A::HOST_READ,
        }
    }

    /// The image layout the access needs (UNDEFINED for [`Access::Nothing`] and the buffer
    /// accesses [`Access::HostRead`] and [`Access::ShaderTexelRead`]).
    pub fn layout(self) -> vk::ImageLayout {
        use vk::ImageLayout as L;
        match self {
            Access::Nothing | Access::HostRead | Access::ShaderTexelRead => L::UNDEFINED,
            Access::ColorAttachmentWrite => L::COLOR_ATTACHMENT_OPTIMAL,
            Access::DepthAttachmentWrite => L::DEPTH_ATTACHMENT_OPTIMAL,
            Access::ComputeStorageRead
            | Access::ComputeStorageWrite
            | Access::ComputeStorageReadWrite
            | Access::FragmentStorageReadWrite
            | Access::FragmentSampledReadGeneral => L::GENERAL,
            Access::FragmentSampledRead | Access::ComputeSampledRead => L::SHADER_READ_ONLY_OPTIMAL,
            Access::TransferRead => L::TRANSFER_SRC_OPTIMAL,
            Access::TransferWrite => L::TRANSFER_DST_OPTIMAL,
        }
    }

    fn writes(self) -> bool {
        matches!(
            self,
            Access::ColorAttachmentWrite
                | Access::DepthAttachmentWrite
                | Access::ComputeStorageWrite
                | Access::ComputeStorageReadWrite
                | Access::FragmentStorageReadWrite
                | Access::TransferWrite
        )
    }
}

/// What a barrier after `prev` makes available: its writes. A read followed by a write needs
/// only an execution dependency: no memory to make available, so the source access mask
/// stays empty.
fn made_available(prev: Access) -> vk::AccessFlags2 {
    if prev.writes() {
        prev.access()
    } else {
        vk::AccessFlags2::NONE
    }
}

/// An image barrier from `prev` to `next`. With `discard`, the old contents are not kept
/// (old layout UNDEFINED): the barrier then only orders `next` after `prev` (write-after-read
/// or write-after-write) and transitions the layout.
pub fn image(
    image: vk::Image,
    range: vk::ImageSubresourceRange,
    prev: Access,
    next: Access,
    discard: bool,
) -> vk::ImageMemoryBarrier2<'static> {
    let src_access = made_available(prev);
    vk::ImageMemoryBarrier2::default()
        .src_stage_mask(prev.stage())
        .src_access_mask(src_access)
        .dst_stage_mask(next.stage())
        .dst_access_mask(next.access())
        .old_layout(if discard {
            vk::ImageLayout::UNDEFINED
        } else {
            prev.layout()
        })
        .new_layout(next.layout())
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(range)
}

/// A buffer barrier from `prev` to `next` over the whole buffer.
pub fn buffer(buffer: vk::Buffer, prev: Access, next: Access) -> vk::BufferMemoryBarrier2<'static> {
    let src_access = made_available(prev);
    vk::BufferMemoryBarrier2::default()
        .src_stage_mask(prev.stage())
        .src_access_mask(src_access)
        .dst_stage_mask(next.stage())
        .dst_access_mask(next.access())
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .buffer(buffer)
        .offset(0)
        .size(vk::WHOLE_SIZE)
}

/// A global memory barrier from `prev` to `next`: for resources another owner keeps in their
/// layout (the host's images), whose writes an earlier barrier made available.
pub fn memory(prev: Access, next: Access) -> vk::MemoryBarrier2<'static> {
    let src_access = made_available(prev);
    vk::MemoryBarrier2::default()
        .src_stage_mask(prev.stage())
        .src_access_mask(src_access)
        .dst_stage_mask(next.stage())
        .dst_access_mask(next.access())
}

/// Records one `vkCmdPipelineBarrier2` with the given barriers.
pub fn record(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    images: &[vk::ImageMemoryBarrier2],
    buffers: &[vk::BufferMemoryBarrier2],
) {
    record_with_memory(device, cmd, &[], images, buffers);
}

/// Like [`record`], with global memory barriers too.
pub fn record_with_memory(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    memory: &[vk::MemoryBarrier2],
    images: &[vk::ImageMemoryBarrier2],
    buffers: &[vk::BufferMemoryBarrier2],
) {
    if memory.is_empty() && images.is_empty() && buffers.is_empty() {
        return;
    }
    let dep = vk::DependencyInfo::default()
        .memory_barriers(memory)
        .image_memory_barriers(images)
        .buffer_memory_barriers(buffers);
    unsafe { device.cmd_pipeline_barrier2(cmd, &dep) };
}
