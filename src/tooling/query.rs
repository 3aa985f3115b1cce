//! The host-shader queries (`glsl/include/slicemap_ao.glsl`) at a list of world points, run by
//! a compute shader of this host's (`glsl/tooling/query_points.comp`) after a frame's AO:
//! what `render --query-points` writes, and what the tests compare with the AO pass.

use crate::error::{Error, Result};
use crate::shaders;
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::{Descriptor, Pipeline, PushDescriptorLayout, Specialization};
use crate::vk::resources::Buffer;
use crate::vk::Context;
use crate::{AoModule, QueryBindings};
use ash::vk;
use glam::DVec3;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Invocations of a workgroup (`glsl/tooling/query_points.comp`).
const GROUP: u32 = 64;

/// One query: a world point, and the surface normal there (`None`: `slicemap_ao_point`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueryPoint {
    /// World space.
    pub position: DVec3,
    /// World space, any length but zero.
    pub normal: Option<DVec3>,
    /// With a normal: the cosine estimator's directions of phase `.0` of `.1` (1 to 16;
    /// `(0, 1)`: all, `slicemap_ao`), as `slicemap_ao_directions` takes them.
    pub phase: (u32, u32),
}

impl QueryPoint {
    /// `slicemap_ao(position, normal)`.
    pub fn surface(position: DVec3, normal: DVec3) -> Self {
        Self {
            position,
            normal: Some(normal),
            phase: (0, 1),
        }
    }

    /// `slicemap_ao_point(position)`.
    pub fn point(position: DVec3) -> Self {
        Self {
            position,
            normal: None,
            phase: (0, 1),
        }
    }
}

/// What the queries gave at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueryValue {
    /// `slicemap_ao` (or `slicemap_ao_directions`), or `slicemap_ao_point` without a normal.
    pub ao: f32,
    /// `slicemap_bent_normal` (world space, unit); zero for a point query and for a subset of
    /// the directions (`phase.1` above 1).
    pub bent_normal: [f32; 3],
}

/// The compute pipeline (the module's query set at set 1, its own buffers pushed at set 0) and
/// its host-visible point and result buffers, grown to the largest list asked for.
pub struct QueryProbe {
    // The buffers are used by submitted frames: dropped only after the host waited for them.
    points: Option<Buffer>,
    results: Option<Buffer>,
    pipeline: Pipeline,
    _descriptors: PushDescriptorLayout,
    ctx: Arc<Context>,
}

impl QueryProbe {
    /// The probe for `module`'s query set layout.
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creating the pipeline fails.
    pub fn new(ctx: &Arc<Context>, module: &AoModule) -> Result<Self> {
        let descriptors = PushDescriptorLayout::new(
            ctx,
            "query points",
            vk::ShaderStageFlags::COMPUTE,
            &[vk::DescriptorType::STORAGE_BUFFER; 2],
        )?;
        let pipeline = Pipeline::compute_cached(
            ctx,
            "query points",
            shaders::QUERY_POINTS_COMP,
            &[descriptors.layout(), module.query_set_layout()],
            4,
            &Specialization::none(),
            vk::PipelineCache::null(),
        )?;
        Ok(Self {
            points: None,
            results: None,
            pipeline,
            _descriptors: descriptors,
            ctx: ctx.clone(),
        })
    }

    /// Records the queries at `points` through `bindings` (the open frame's, from
    /// [`AoModule::query_bindings`]), and the barrier that makes the results readable by the
    /// host once the frame completed ([`Self::read`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for more than 2^24 points, or a point or normal that is not
    /// finite; [`Error::Vulkan`] or [`Error::Memory`] when a buffer cannot be made.
    ///
    /// # Safety
    /// `cmd` is recording, outside a render pass instance, in the frame `bindings` came from;
    /// the host waits for it before the next [`Self::record`] or [`Self::read`].
    pub unsafe fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        bindings: &QueryBindings,
        points: &[QueryPoint],
    ) -> Result<()> {
        if points.len() > 1 << 24 {
            return Err(Error::InvalidArgument(format!(
                "{} query points: at most 2^24",
                points.len()
            )));
        }
        let mut data: Vec<f32> = Vec::with_capacity(points.len() * 8);
        for (i, p) in points.iter().enumerate() {
            let finite = p.position.is_finite() && p.normal.is_none_or(|n| n.is_finite());
            if !finite || !(1..=16).contains(&p.phase.1) || p.phase.0 >= p.phase.1 {
                return Err(Error::InvalidArgument(format!(
                    "query point {i}: coordinates must be finite, the phases 1 to 16"
                )));
            }
            let n = p.normal.unwrap_or(DVec3::ZERO).as_vec3();
            let phases = if p.normal.is_some() { p.phase.1 } else { 0 };
            let q = p.position.as_vec3();
            data.extend_from_slice(&[q.x, q.y, q.z, p.phase.0 as f32]);
            data.extend_from_slice(&[n.x, n.y, n.z, phases as f32]);
        }
        let count = points.len().max(1) as u64;
        let bytes = count * 32;
        let ctx = &self.ctx;
        let grow = |slot: &mut Option<Buffer>, name: &str, size: u64, location| -> Result<()> {
            if slot.as_ref().is_none_or(|b| b.size() < size) {
                let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
                *slot = Some(Buffer::new(ctx, name, size, usage, location)?);
            }
            Ok(())
        };
        grow(
            &mut self.points,
            "query points",
            bytes,
            MemoryLocation::CpuToGpu,
        )?;
        grow(
            &mut self.results,
            "query results",
            count * 16,
            MemoryLocation::GpuToCpu,
        )?;
        let (Some(point_buffer), Some(results)) = (&mut self.points, &self.results) else {
            return Err(Error::InvalidArgument("query buffers missing".into()));
        };
        let raw: &[u8] = bytemuck::cast_slice(&data);
        point_buffer.mapped_mut()?[..raw.len()].copy_from_slice(raw);
        let pipeline = &self.pipeline;
        pipeline.bind(cmd, &[]);
        pipeline.push_descriptors(
            cmd,
            &[
                Descriptor::StorageBuffer(point_buffer.handle()),
                Descriptor::StorageBuffer(results.handle()),
            ],
        );
        pipeline.bind_sets_at(cmd, 1, &[bindings.set]);
        pipeline.push(cmd, &(points.len() as u32));
        let d = &self.ctx.device;
        unsafe { d.cmd_dispatch(cmd, (points.len() as u32).div_ceil(GROUP), 1, 1) };
        // The results are written before the host reads them.
        let b = barrier::buffer(
            results.handle(),
            Access::ComputeStorageWrite,
            Access::HostRead,
        );
        barrier::record(d, cmd, &[], &[b]);
        Ok(())
    }

    /// The values of the last recorded `count` queries, once their frame completed.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when fewer were recorded.
    pub fn read(&self, count: usize) -> Result<Vec<QueryValue>> {
        let results = self
            .results
            .as_ref()
            .filter(|b| b.size() >= count as u64 * 16)
            .ok_or_else(|| Error::InvalidArgument("no queries recorded".into()))?;
        let data: &[u8] = &results.mapped()?[..count * 16];
        Ok(data
            .chunks_exact(16)
            .map(|c| {
                let f = |i: usize| f32::from_ne_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                QueryValue {
                    ao: f(0),
                    bent_normal: [f(4), f(8), f(12)],
                }
            })
            .collect())
    }
}
