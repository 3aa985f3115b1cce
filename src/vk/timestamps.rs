//! GPU timestamps around each pass, read back as milliseconds.

use super::Context;
use crate::error::{Result, VkContext};
use ash::vk;
use std::sync::Arc;

/// A query pool with a begin and an end timestamp for each of `passes` passes.
pub struct TimestampPool {
    ctx: Arc<Context>,
    pool: vk::QueryPool,
    passes: u32,
    period_ns: f64,
    valid_mask: u64,
}

impl TimestampPool {
    /// Creates the pool with `2 * passes` queries, reset on the host (so it reads "not available"
    /// until written).
    ///
    /// # Errors
    /// [`Error::Vulkan`](crate::Error::Vulkan) when creating the pool fails.
    pub fn new(ctx: &Arc<Context>, name: &str, passes: u32) -> Result<Self> {
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(passes * 2);
        let pool = unsafe { ctx.device.create_query_pool(&info, None) }.vk("vkCreateQueryPool")?;
        ctx.name(pool, name);
        let families = unsafe {
            ctx.instance
                .get_physical_device_queue_family_properties(ctx.physical_device)
        };
        let bits = families[ctx.queue_family as usize].timestamp_valid_bits;
        let valid_mask = if bits >= 64 {
            u64::MAX
        } else {
            (1u64 << bits) - 1
        };
        // Reset on the host now, so that a pool that was never written reads "not ready"
        // rather than being invalid to query.
        unsafe { ctx.device.reset_query_pool(pool, 0, passes * 2) };
        Ok(Self {
            ctx: ctx.clone(),
            pool,
            passes,
            period_ns: ctx.limits().timestamp_period as f64,
            valid_mask,
        })
    }

    /// Resets every query; record before the first `begin` of a frame (outside rendering).
    pub fn reset(&self, cmd: vk::CommandBuffer) {
        unsafe {
            self.ctx
                .device
                .cmd_reset_query_pool(cmd, self.pool, 0, self.passes * 2)
        };
    }

    /// Marks the start of pass `index`: the timestamp is taken once every earlier command has
    /// started (top of pipe).
    pub fn begin(&self, cmd: vk::CommandBuffer, index: u32) {
        unsafe {
            self.ctx.device.cmd_write_timestamp2(
                cmd,
                vk::PipelineStageFlags2::TOP_OF_PIPE,
                self.pool,
                index * 2,
            )
        };
    }

    /// Marks the end of pass `index`: taken once every earlier command has completed.
    pub fn end(&self, cmd: vk::CommandBuffer, index: u32) {
        unsafe {
            self.ctx.device.cmd_write_timestamp2(
                cmd,
                vk::PipelineStageFlags2::BOTTOM_OF_PIPE,
                self.pool,
                index * 2 + 1,
            )
        };
    }

    /// Raw ticks (begin, end) per pass; `None` for a pass whose queries are not available (not
    /// recorded since the last reset, or still executing). Never waits.
    pub fn ticks(&self) -> Result<Vec<Option<(u64, u64)>>> {
        let mut data = vec![[0u64; 2]; (self.passes * 2) as usize];
        let r = unsafe {
            self.ctx.device.get_query_pool_results(
                self.pool,
                0,
                &mut data,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WITH_AVAILABILITY,
            )
        };
        match r {
            Ok(()) | Err(vk::Result::NOT_READY) => {}
            Err(e) => return Err(e).vk("vkGetQueryPoolResults"),
        }
        let m = self.valid_mask;
        Ok(data
            .chunks(2)
            .map(|c| (c[0][1] != 0 && c[1][1] != 0).then_some((c[0][0] & m, c[1][0] & m)))
            .collect())
    }

    /// Converts ticks to milliseconds.
    pub fn millis(&self, (begin, end): (u64, u64)) -> f64 {
        end.wrapping_sub(begin) as f64 * self.period_ns * 1e-6
    }
}

impl Drop for TimestampPool {
    fn drop(&mut self) {
        unsafe { self.ctx.device.destroy_query_pool(self.pool, None) };
    }
}
