//! Images and buffers that own their memory and views and free them on drop.

use super::barrier::{self, Access};
use super::Context;
use crate::error::{Error, Result, VkContext};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

fn allocate(
    ctx: &Context,
    name: &str,
    requirements: vk::MemoryRequirements,
    location: MemoryLocation,
    linear: bool,
) -> Result<Allocation> {
    if ctx.allocation_fails() {
        return Err(Error::Memory(format!(
            "{name}: out of device memory (an injected failure)"
        )));
    }
    let allocation = ctx
        .allocator()
        .allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        })
        .map_err(|e| Error::Memory(format!("{name}: {e}")))?;
    ctx.count_allocation(allocation.size(), true);
    Ok(allocation)
}

/// Frees what [`allocate`] made.
fn free(ctx: &Context, allocation: Allocation) {
    ctx.count_allocation(allocation.size(), false);
    // A free can only fail for an allocation this allocator does not own.
    let _ = ctx.allocator().free(allocation);
}

/// A 2D image (or 2D array) with one view of the whole image and, for arrays used as
/// attachments, one view per layer.
///
/// Its handles are read through accessors: the image owns them and destroys them on drop, so
/// none can be replaced from outside.
pub struct Image {
    ctx: Arc<Context>,
    image: vk::Image,
    format: vk::Format,
    extent: vk::Extent2D,
    layers: u32,
    usage: vk::ImageUsageFlags,
    /// DEPTH for D32_SFLOAT and D16_UNORM, COLOR otherwise.
    aspect: vk::ImageAspectFlags,
    /// The whole image: `TYPE_2D_ARRAY` when created with `array`, else `TYPE_2D`.
    view: vk::ImageView,
    /// One `TYPE_2D` view per layer, when `layer_views` was asked for.
    layer_views: Vec<vk::ImageView>,
    allocation: Option<Allocation>,
}

/// How to create an [`Image`]: one mip level, one sample, optimal tiling, exclusive sharing,
/// initial layout UNDEFINED, device-local memory.
pub struct ImageDesc<'a> {
    /// Debug name of the image, its memory and its views.
    pub name: &'a str,
    /// Texel format.
    pub format: vk::Format,
    /// Size in pixels.
    pub extent: vk::Extent2D,
    /// Array layers (at least 1).
    pub layers: u32,
    /// Usage flags.
    pub usage: vk::ImageUsageFlags,
    /// View the image as a 2D array even with one layer (shaders declare `*2DArray`).
    pub array: bool,
    /// Also create one 2D view per layer (the voxelizer binds each as a colour attachment).
    pub layer_views: bool,
}

impl<'a> ImageDesc<'a> {
    /// One layer viewed as a plain 2D image: a render target or a sampled input.
    pub fn single(
        name: &'a str,
        format: vk::Format,
        extent: vk::Extent2D,
        usage: vk::ImageUsageFlags,
    ) -> Self {
        Self {
            name,
            format,
            extent,
            layers: 1,
            usage,
            array: false,
            layer_views: false,
        }
    }
}

impl Image {
    /// Creates the image in device-local memory from the context's allocator, with its views.
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creating the image or a view fails;
    /// [`Error::Memory`] when allocation fails.
    pub fn new(ctx: &Arc<Context>, desc: &ImageDesc) -> Result<Self> {
        let aspect = match desc.format {
            vk::Format::D32_SFLOAT | vk::Format::D16_UNORM => vk::ImageAspectFlags::DEPTH,
            _ => vk::ImageAspectFlags::COLOR,
        };
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(desc.format)
            .extent(vk::Extent3D {
                width: desc.extent.width,
                height: desc.extent.height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(desc.layers)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(desc.usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        let d = &ctx.device;
        let image = unsafe { d.create_image(&info, None) }.vk("vkCreateImage")?;
        // From here the struct owns what exists, so an early return frees it in Drop.
        let mut this = Self {
            ctx: ctx.clone(),
            image,
            format: desc.format,
            extent: desc.extent,
            layers: desc.layers,
            usage: desc.usage,
            aspect,
            view: vk::ImageView::null(),
            layer_views: Vec::new(),
            allocation: None,
        };
        ctx.name(image, desc.name);
        let req = unsafe { d.get_image_memory_requirements(image) };
        let allocation = allocate(ctx, desc.name, req, MemoryLocation::GpuOnly, false)?;
        unsafe { d.bind_image_memory(image, allocation.memory(), allocation.offset()) }
            .vk("vkBindImageMemory")?;
        this.allocation = Some(allocation);

        let view_type = if desc.array {
            vk::ImageViewType::TYPE_2D_ARRAY
        } else {
            vk::ImageViewType::TYPE_2D
        };
        this.view = this.create_view(view_type, 0, desc.layers)?;
        ctx.name(this.view, &format!("{} view", desc.name));
        if desc.layer_views {
            for layer in 0..desc.layers {
                let v = this.create_view(vk::ImageViewType::TYPE_2D, layer, 1)?;
                ctx.name(v, &format!("{} layer {layer}", desc.name));
                this.layer_views.push(v);
            }
        }
        Ok(this)
    }

    fn create_view(
        &self,
        view_type: vk::ImageViewType,
        base_layer: u32,
        layers: u32,
    ) -> Result<vk::ImageView> {
        let info = vk::ImageViewCreateInfo::default()
            .image(self.image)
            .view_type(view_type)
            .format(self.format)
            .subresource_range(self.range_of(base_layer, layers));
        unsafe { self.ctx.device.create_image_view(&info, None) }.vk("vkCreateImageView")
    }

    /// The image handle (owned: destroyed with `self`).
    pub fn handle(&self) -> vk::Image {
        self.image
    }

    /// The view of the whole image: `TYPE_2D_ARRAY` when created with `array`, else `TYPE_2D`.
    pub fn view(&self) -> vk::ImageView {
        self.view
    }

    /// One `TYPE_2D` view per layer, when created with `layer_views` (else empty).
    pub fn layer_views(&self) -> &[vk::ImageView] {
        &self.layer_views
    }

    /// Format of the image and of its views.
    pub fn format(&self) -> vk::Format {
        self.format
    }

    /// Size in pixels.
    pub fn extent(&self) -> vk::Extent2D {
        self.extent
    }

    /// Array layers.
    pub fn layers(&self) -> u32 {
        self.layers
    }

    /// The usage the image was created with.
    pub fn usage(&self) -> vk::ImageUsageFlags {
        self.usage
    }

    /// DEPTH for D32_SFLOAT and D16_UNORM, COLOR otherwise.
    pub fn aspect(&self) -> vk::ImageAspectFlags {
        self.aspect
    }

    /// Bytes of every layer tightly packed (what [`Self::record_copy_to_buffer`] writes).
    pub fn byte_size(&self) -> vk::DeviceSize {
        self.texel_bytes()
            * self.extent.width as u64
            * self.extent.height as u64
            * self.layers as u64
    }

    /// Bytes of one texel.
    pub fn texel_bytes(&self) -> vk::DeviceSize {
        match self.format {
            vk::Format::R8_UNORM | vk::Format::R8_UINT => 1,
            vk::Format::R16_UNORM | vk::Format::D16_UNORM | vk::Format::R16_SFLOAT => 2,
            vk::Format::R32_SFLOAT | vk::Format::D32_SFLOAT | vk::Format::R32_UINT => 4,
            vk::Format::R8G8B8A8_UNORM | vk::Format::R16G16_SNORM | vk::Format::R16G16_SFLOAT => 4,
            vk::Format::R16G16B16A16_SFLOAT => 8,
            _ => 16,
        }
    }

    /// Every layer of the only mip level.
    pub fn range(&self) -> vk::ImageSubresourceRange {
        self.range_of(0, self.layers)
    }

    fn range_of(&self, base_layer: u32, layers: u32) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange::default()
            .aspect_mask(self.aspect)
            .base_mip_level(0)
            .level_count(1)
            .base_array_layer(base_layer)
            .layer_count(layers)
    }
}

impl Image {
    /// Records a copy of every layer into `buffer` from byte `offset` on (tightly packed,
    /// layer after layer: [`Self::byte_size`] bytes), with the barriers around it; `prev` is
    /// the image's last access. Returns the image's new last access. The buffer's contents are
    /// visible to the host once the submission completes.
    ///
    /// # Safety
    /// `cmd` is this device's and recording outside a render pass; `buffer` is this device's,
    /// has TRANSFER_DST usage and holds [`Self::byte_size`] bytes from `offset`, a multiple of
    /// the texel size; both live until the submission completes.
    pub unsafe fn record_copy_to_buffer(
        &self,
        cmd: vk::CommandBuffer,
        prev: Access,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
    ) -> Access {
        let d = &self.ctx.device;
        // The image's last writes complete before the copy reads it.
        barrier::record(
            d,
            cmd,
            &[barrier::image(
                self.image,
                self.range(),
                prev,
                Access::TransferRead,
                false,
            )],
            &[],
        );
        let region = vk::BufferImageCopy::default()
            .buffer_offset(offset)
            .image_subresource(vk::ImageSubresourceLayers {
                aspect_mask: self.aspect,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: self.layers,
            })
            .image_extent(vk::Extent3D {
                width: self.extent.width,
                height: self.extent.height,
                depth: 1,
            });
        unsafe {
            d.cmd_copy_image_to_buffer(
                cmd,
                self.image,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                buffer,
                &[region],
            )
        };
        // The copy's writes are made available to host reads.
        barrier::record(
            d,
            cmd,
            &[],
            &[barrier::buffer(
                buffer,
                Access::TransferWrite,
                Access::HostRead,
            )],
        );
        Access::TransferRead
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        let d = &self.ctx.device;
        unsafe {
            for v in self.layer_views.drain(..) {
                d.destroy_image_view(v, None);
            }
            if self.view != vk::ImageView::null() {
                d.destroy_image_view(self.view, None);
            }
            d.destroy_image(self.image, None);
        }
        if let Some(a) = self.allocation.take() {
            free(&self.ctx, a);
        }
    }
}

/// A buffer with its memory; host-visible ones are persistently mapped. Its handle is read
/// through [`Buffer::handle`]: the buffer owns it and destroys it on drop.
pub struct Buffer {
    ctx: Arc<Context>,
    buffer: vk::Buffer,
    /// Size in bytes as asked for (the buffer itself is at least 1 byte).
    size: vk::DeviceSize,
    usage: vk::BufferUsageFlags,
    allocation: Option<Allocation>,
    /// A view of the whole buffer as a texel buffer, made by [`Buffer::create_texel_view`].
    texel_view: vk::BufferView,
}

impl Buffer {
    /// Creates a buffer of `size` bytes in `location` (host-visible locations are mapped).
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creating the buffer fails;
    /// [`Error::Memory`] when allocation fails.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        size: vk::DeviceSize,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> Result<Self> {
        let info = vk::BufferCreateInfo::default()
            .size(size.max(1))
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        let d = &ctx.device;
        let buffer = unsafe { d.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        let mut this = Self {
            ctx: ctx.clone(),
            buffer,
            size,
            usage,
            allocation: None,
            texel_view: vk::BufferView::null(),
        };
        ctx.name(buffer, name);
        let req = unsafe { d.get_buffer_memory_requirements(buffer) };
        let allocation = allocate(ctx, name, req, location, true)?;
        unsafe { d.bind_buffer_memory(buffer, allocation.memory(), allocation.offset()) }
            .vk("vkBindBufferMemory")?;
        this.allocation = Some(allocation);
        Ok(this)
    }

    /// A host-visible buffer filled with `data`.
    pub fn with_data(
        ctx: &Arc<Context>,
        name: &str,
        data: &[u8],
        usage: vk::BufferUsageFlags,
    ) -> Result<Self> {
        let mut b = Self::new(
            ctx,
            name,
            data.len() as u64,
            usage,
            MemoryLocation::CpuToGpu,
        )?;
        b.mapped_mut()?[..data.len()].copy_from_slice(data);
        Ok(b)
    }

    /// The buffer handle (owned: destroyed with `self`).
    pub fn handle(&self) -> vk::Buffer {
        self.buffer
    }

    /// Makes the view of the whole buffer as texels of `format` ([`Self::texel_view`]), for a
    /// buffer created with a texel-buffer usage. Its size must be a whole number of texels, no
    /// more than the device's maxTexelBufferElements.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the buffer already has a view, or its size is not a
    /// whole number of texels or exceeds the device's limit; [`Error::Vulkan`] when creation
    /// fails.
    pub fn create_texel_view(&mut self, format: vk::Format, texel_bytes: u64) -> Result<()> {
        if self.texel_view != vk::BufferView::null() {
            return Err(Error::InvalidArgument(
                "buffer already has a texel view".into(),
            ));
        }
        let texels = self.size / texel_bytes.max(1);
        let limit = u64::from(self.ctx.limits().max_texel_buffer_elements);
        if self.size % texel_bytes.max(1) != 0 || texels > limit {
            return Err(Error::InvalidArgument(format!(
                "a texel buffer of {} bytes ({texels} texels of {texel_bytes} bytes) is not a \
                 whole number of texels or exceeds the device's maxTexelBufferElements ({limit})",
                self.size
            )));
        }
        let info = vk::BufferViewCreateInfo::default()
            .buffer(self.buffer)
            .format(format)
            .offset(0)
            .range(vk::WHOLE_SIZE);
        self.texel_view =
            unsafe { self.ctx.device.create_buffer_view(&info, None) }.vk("vkCreateBufferView")?;
        Ok(())
    }

    /// The texel view made by [`Self::create_texel_view`] (owned: destroyed with `self`), or
    /// null.
    pub fn texel_view(&self) -> vk::BufferView {
        self.texel_view
    }

    /// Size in bytes as asked for (the buffer itself is at least 1 byte).
    pub fn size(&self) -> vk::DeviceSize {
        self.size
    }

    /// The usage the buffer was created with.
    pub fn usage(&self) -> vk::BufferUsageFlags {
        self.usage
    }

    /// The buffer's `size` bytes, for a host-visible buffer. Read only what a completed submission
    /// wrote (and, for device writes, made available to the host).
    ///
    /// # Errors
    /// [`Error::Memory`] when the buffer is not host-visible.
    pub fn mapped(&self) -> Result<&[u8]> {
        self.allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
            .ok_or_else(|| Error::Memory("buffer is not host-visible".into()))
    }

    /// The buffer's `size` bytes for writing, for a host-visible buffer not in use by the device.
    ///
    /// # Errors
    /// [`Error::Memory`] when the buffer is not host-visible.
    pub fn mapped_mut(&mut self) -> Result<&mut [u8]> {
        let size = self.size as usize;
        self.allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .map(|s| &mut s[..size])
            .ok_or_else(|| Error::Memory("buffer is not host-visible".into()))
    }
}

impl Buffer {
    /// Records a copy of the whole buffer into `dst` from byte `offset` on, with the barriers
    /// around it; `prev` is this buffer's last access. Returns its new last access; `dst`'s
    /// contents are visible to the host once the submission completes.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `dst_size`, the bytes `dst` holds from `offset`, is
    /// smaller than this buffer.
    ///
    /// # Safety
    /// `cmd` is this device's and recording outside a render pass; `dst` is this device's,
    /// has TRANSFER_DST usage and holds `dst_size` bytes from `offset`; both live until the
    /// submission completes.
    pub unsafe fn record_copy_to(
        &self,
        cmd: vk::CommandBuffer,
        prev: Access,
        dst: vk::Buffer,
        offset: vk::DeviceSize,
        dst_size: vk::DeviceSize,
    ) -> Result<Access> {
        if dst_size < self.size {
            return Err(Error::InvalidArgument(format!(
                "copy of {} bytes into {dst_size} bytes of a buffer",
                self.size
            )));
        }
        let d = &self.ctx.device;
        // The buffer's last writes complete before the copy reads it.
        barrier::record(
            d,
            cmd,
            &[],
            &[barrier::buffer(self.buffer, prev, Access::TransferRead)],
        );
        let region = vk::BufferCopy {
            src_offset: 0,
            dst_offset: offset,
            size: self.size.max(1),
        };
        unsafe { d.cmd_copy_buffer(cmd, self.buffer, dst, &[region]) };
        // The copy's writes are made available to host reads.
        barrier::record(
            d,
            cmd,
            &[],
            &[barrier::buffer(
                dst,
                Access::TransferWrite,
                Access::HostRead,
            )],
        );
        Ok(Access::TransferRead)
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        unsafe {
            if self.texel_view != vk::BufferView::null() {
                self.ctx.device.destroy_buffer_view(self.texel_view, None);
            }
            self.ctx.device.destroy_buffer(self.buffer, None);
        }
        if let Some(a) = self.allocation.take() {
            free(&self.ctx, a);
        }
    }
}
