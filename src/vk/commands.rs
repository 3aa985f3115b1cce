//! A command pool, one command buffer and a fence, for hosts that submit one frame and wait
//! (the CLI and the tests). Engines record into their own command buffers instead.

use super::Context;
use crate::error::{Result, VkContext};
use ash::vk;
use std::sync::Arc;

/// A reusable single command buffer: [`Self::begin`], record, [`Self::submit_and_wait`]. Both
/// take `&mut self`: the pool and the queue need external synchronisation, which the borrow
/// gives.
pub struct OneShot {
    ctx: Arc<Context>,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
}

impl OneShot {
    /// Creates the pool (of the context's queue family), the command buffer and the fence, named
    /// after `name`.
    ///
    /// # Errors
    /// [`Error::Vulkan`](crate::Error::Vulkan) when creating an object fails.
    pub fn new(ctx: &Arc<Context>, name: &str) -> Result<Self> {
        let d = &ctx.device;
        // No RESET_COMMAND_BUFFER flag: the whole pool is reset before each use.
        let info = vk::CommandPoolCreateInfo::default().queue_family_index(ctx.queue_family);
        let pool = unsafe { d.create_command_pool(&info, None) }.vk("vkCreateCommandPool")?;
        let mut this = Self {
            ctx: ctx.clone(),
            pool,
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
        };
        ctx.name(pool, &format!("{name} pool"));
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        this.cmd = unsafe { d.allocate_command_buffers(&alloc) }.vk("vkAllocateCommandBuffers")?[0];
        ctx.name(this.cmd, name);
        this.fence =
            unsafe { d.create_fence(&vk::FenceCreateInfo::default(), None) }.vk("vkCreateFence")?;
        ctx.name(this.fence, &format!("{name} fence"));
        Ok(this)
    }

    /// Resets the pool and begins the command buffer.
    pub fn begin(&mut self) -> Result<vk::CommandBuffer> {
        let d = &self.ctx.device;
        unsafe {
            d.reset_command_pool(self.pool, vk::CommandPoolResetFlags::empty())
                .vk("vkResetCommandPool")?;
            let info = vk::CommandBufferBeginInfo::default()
                .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
            d.begin_command_buffer(self.cmd, &info)
                .vk("vkBeginCommandBuffer")?;
        }
        Ok(self.cmd)
    }

    /// Ends the command buffer begun by [`Self::begin`], submits it and waits for completion.
    pub fn submit_and_wait(&mut self) -> Result<()> {
        self.submit()?;
        self.wait()
    }

    /// Ends the command buffer begun by [`Self::begin`] and submits it; [`Self::wait`] waits
    /// for it.
    pub fn submit(&mut self) -> Result<()> {
        let d = &self.ctx.device;
        unsafe {
            d.end_command_buffer(self.cmd).vk("vkEndCommandBuffer")?;
            let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(self.cmd)];
            let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
            d.queue_submit2(self.ctx.queue, &submit, self.fence)
                .vk("vkQueueSubmit2")
        }
    }

    /// Waits for the submission of [`Self::submit`] to complete.
    pub fn wait(&mut self) -> Result<()> {
        let d = &self.ctx.device;
        unsafe {
            d.wait_for_fences(&[self.fence], true, u64::MAX)
                .vk("vkWaitForFences")?;
            d.reset_fences(&[self.fence]).vk("vkResetFences")
        }
    }
}

impl Drop for OneShot {
    fn drop(&mut self) {
        let d = &self.ctx.device;
        unsafe {
            // A command buffer still executing must not be freed.
            let _ = d.device_wait_idle();
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.pool, None);
        }
    }
}
