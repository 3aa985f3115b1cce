//! Occlusion queries from the host's own shaders: the descriptor set that
//! `glsl/include/slicemap_ao.glsl` reads (a uniform block describing the levels, and every
//! level's latest repacked slicemap), one per frame slot (docs/queries.md).

use super::frame::level_views;
use super::AoModule;
use crate::cascade::Cascade;
use crate::desc::{Estimator, SlicemapLayout, MAX_LEVELS};
use crate::error::{Error, Result};
use crate::passes::ao::{AoPassDesc, CascadeLevelBlock, CascadeLevelView};
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::DescriptorSet;
use crate::vk::resources::Buffer;
use crate::vk::Context;
use ash::vk;
use glam::{DMat3, Mat4};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// The folder of the GLSL a host's shaders include to query the AO (`slicemap_ao.glsl` and the
/// two files it includes), for a build script's include path (`glslc -I`, shaderc's include
/// callback).
pub const GLSL_INCLUDE_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/glsl/include");

/// The shader stages that may read the query set ([`QueryBindings::stages`]); the module's
/// barriers make the slicemap visible to all of them.
pub const QUERY_STAGES: vk::ShaderStageFlags = vk::ShaderStageFlags::from_raw(
    vk::ShaderStageFlags::VERTEX.as_raw()
        | vk::ShaderStageFlags::FRAGMENT.as_raw()
        | vk::ShaderStageFlags::COMPUTE.as_raw(),
);

/// What a host binds to query the AO from its own shaders ([`AoModule::query_bindings`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueryBindings {
    /// The set's layout (the module's, alive as long as it is): put it in the host's pipeline
    /// layout at the index its shaders define as `SLICEMAP_AO_SET`.
    pub set_layout: vk::DescriptorSetLayout,
    /// The frame slot's set, describing the latest slicemap: bind it in that slot's frame only.
    pub set: vk::DescriptorSet,
    /// The stages the set is visible to ([`QUERY_STAGES`]).
    pub stages: vk::ShaderStageFlags,
}

/// One level of the uniform block: the AO pass's cascade block, then its storage size.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct QueryLevel {
    cascade: CascadeLevelBlock,
    /// Bricks along u and v, window layers, the cosine march's steps.
    size: [i32; 4],
}

/// `SlicemapAoQuery` of `glsl/include/slicemap_ao.glsl` (std140: every member a multiple of
/// 16 bytes).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct QueryBlock {
    voxel_from_world: [f32; 16],
    grid_from_world: [f32; 16],
    brick: [i32; 4],
    config: [i32; 4],
    shading: [f32; 4],
    levels: [QueryLevel; MAX_LEVELS as usize],
}

// std140 as the include declares it: two mat4, three vec4, six levels of four vec4.
const _: () = assert!(std::mem::size_of::<QueryBlock>() == 2 * 64 + 3 * 16 + 6 * 64);

/// The query sets, one per frame slot, and the uniform block each points at.
pub(super) struct QuerySets {
    sets: DescriptorSet,
    blocks: Vec<Buffer>,
}

/// The uniform block, then one uniform texel buffer per level (levels past the module's read
/// level 0's slicemap).
fn binding_types() -> Vec<vk::DescriptorType> {
    std::iter::once(vk::DescriptorType::UNIFORM_BUFFER)
        .chain(std::iter::repeat_n(
            vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
            MAX_LEVELS as usize,
        ))
        .collect()
}

impl QuerySets {
    pub(super) fn new(ctx: &Arc<Context>, slots: usize) -> Result<Self> {
        let sets = DescriptorSet::with_count(
            ctx,
            "slicemap-ao query",
            QUERY_STAGES,
            &binding_types(),
            slots as u32,
        )?;
        let blocks = (0..slots)
            .map(|slot| {
                Buffer::new(
                    ctx,
                    &format!("slicemap-ao query block {slot}"),
                    std::mem::size_of::<QueryBlock>() as u64,
                    vk::BufferUsageFlags::UNIFORM_BUFFER,
                    MemoryLocation::CpuToGpu,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { sets, blocks })
    }

    pub(super) fn layout(&self) -> vk::DescriptorSetLayout {
        self.sets.layout()
    }

    /// Writes slot `slot`'s block and set for `levels` (the slot's previous frame completed:
    /// neither is in use).
    fn write(
        &mut self,
        slot: usize,
        levels: &[CascadeLevelView],
        ao: &AoPassDesc,
        band: f32,
    ) -> Result<()> {
        let block = query_block(levels, ao, band);
        let bytes = bytemuck::bytes_of(&block);
        let buffer = &mut self.blocks[slot];
        buffer.mapped_mut()?[..bytes.len()].copy_from_slice(bytes);
        let handle = buffer.handle();
        self.sets
            .write_uniform_buffer_at(slot, 0, handle, 0, bytes.len() as u64);
        for binding in 0..MAX_LEVELS as usize {
            let view = levels.get(binding).unwrap_or(&levels[0]).slicemap;
            self.sets
                .write_texel_buffer_at(slot, binding as u32 + 1, view);
        }
        Ok(())
    }
}

/// The uniform block for `levels` (finest first; one for a single grid) under the AO pass's
/// description `ao`.
fn query_block(levels: &[CascadeLevelView], ao: &AoPassDesc, band: f32) -> QueryBlock {
    let grid0 = &levels[0].grid;
    let voxel_from_world = grid0.voxel_from_world();
    let permutation = DMat3::from_mat4(voxel_from_world) * grid0.voxel;
    let storage = ao.layout.shape();
    let cascaded = ao.cascade_levels > 0;
    let mut block = QueryBlock {
        voxel_from_world: voxel_from_world.as_mat4().to_cols_array(),
        grid_from_world: Mat4::from_mat3(permutation.as_mat3()).to_cols_array(),
        brick: [
            storage.x as i32,
            storage.y as i32,
            storage.bits as i32,
            storage.stride as i32,
        ],
        config: [
            levels.len() as i32,
            ao.estimator.directions().unwrap_or(0) as i32,
            ao.direction_phases() as i32,
            ao.depth_axis as i32,
        ],
        shading: [
            ao.voxels_per_radius,
            0.0,
            ao.albedo.unwrap_or(-1.0),
            if ao.writes_samples() { 1.0 } else { 0.0 },
        ],
        levels: [bytemuck::Zeroable::zeroed(); MAX_LEVELS as usize],
    };
    for (l, view) in levels.iter().enumerate() {
        let mut cascade = CascadeLevelBlock::new(grid0, l as u32, view, band, ao.layout);
        if !cascaded {
            // A single grid holds the whole scene: every side open, no wrap.
            cascade.wrap[..3].copy_from_slice(&[0, 0, Cascade::ALL_SIDES_OPEN as i32]);
        }
        let (u, v, layers) = ao.layout.extent(&view.grid);
        let radius = ao.voxels_per_radius / (1u32 << l) as f32;
        block.levels[l] = QueryLevel {
            cascade,
            size: [
                u as i32,
                v as i32,
                layers as i32,
                Estimator::cosine_steps(radius) as i32,
            ],
        };
    }
    block
}

impl AoModule {
    /// The query set's layout, the same for the module's whole life (across
    /// [`Self::resize`] and [`Self::set_radius`]): a host's pipelines that query the AO put it
    /// in their layouts at the index their shaders define as `SLICEMAP_AO_SET`.
    pub fn query_set_layout(&self) -> vk::DescriptorSetLayout {
        self.queries.layout()
    }

    /// Makes the open frame's latest slicemap readable by the host's shaders through
    /// `glsl/include/slicemap_ao.glsl` ([`GLSL_INCLUDE_DIR`]), and returns the slot's set to
    /// bind. Records into `cmd` the barrier that makes the repack's writes visible to vertex,
    /// fragment and compute shader reads ([`QUERY_STAGES`]; none when the AO pass's barrier
    /// already did), and writes the slot's uniform block and set for every level's latest
    /// slicemap and placement.
    ///
    /// Call it after the frame's repack (and AO, if any), outside a render pass instance, and
    /// before recording the host's draws or dispatches that query; a later repack in the same
    /// frame orders itself after those reads. Called again in the same frame it returns the
    /// same set, unless another repack changed the latest slicemap (an error: the set may
    /// already be bound).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame of this slot and command buffer, before
    /// any repack, for the bytes layout (queries read brick layouts), or when the set was
    /// handed out this frame for another slicemap.
    ///
    /// # Safety
    /// As [`Self::record_voxelize`]; and the host binds the set only in command buffers of
    /// this slot's frames (the module rewrites it when the slot's next frame asks for it).
    pub unsafe fn query_bindings(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
    ) -> Result<QueryBindings> {
        self.check_open(cmd, Some(slot))?;
        if self.desc.layout == SlicemapLayout::Bytes {
            return Err(Error::InvalidArgument(
                "queries read a brick layout; the bytes layout has none".into(),
            ));
        }
        let source = self.live.latest_slicemap.ok_or_else(|| {
            Error::InvalidArgument(
                "query_bindings before any record_repack: no slicemap yet".into(),
            )
        })?;
        let bindings = QueryBindings {
            set_layout: self.queries.layout(),
            set: self.queries.sets.set_at(slot),
            stages: QUERY_STAGES,
        };
        match self.open.and_then(|o| o.queried) {
            Some(queried) if queried == source => return Ok(bindings),
            Some(_) => {
                return Err(Error::InvalidArgument(
                    "query_bindings after another repack in the same frame: the set handed out earlier may be bound; record the repacks first".into(),
                ))
            }
            None => {}
        }
        let g = &self.gpu;
        let buffers: Vec<_> = g
            .levels
            .iter()
            .zip(&self.live.levels)
            .filter(|(_, t)| t.slicemap[source] != Access::ShaderTexelRead)
            // Repack's writes complete before the host's shaders read them.
            .map(|(level, t)| {
                barrier::buffer(
                    level.slots[source].slicemap.handle(),
                    t.slicemap[source],
                    Access::ShaderTexelRead,
                )
            })
            .collect();
        let views = level_views(g, &self.live, source);
        let ao = *g.screen.ao.desc();
        let band = g.cascade.blend_band_voxels();
        self.queries.write(slot, &views, &ao, band)?;
        if !buffers.is_empty() {
            barrier::record(&self.ctx.device, cmd, &[], &buffers);
        }
        for t in &mut self.live.levels {
            t.slicemap[source] = Access::ShaderTexelRead;
        }
        if let Some(open) = &mut self.open {
            open.queried = Some(source);
        }
        Ok(bindings)
    }
}

#[cfg(test)]
mod tests {
    use super::GLSL_INCLUDE_DIR;
    use std::path::Path;

    #[test]
    fn the_include_folder_holds_the_query_include_and_what_it_includes() {
        let dir = Path::new(GLSL_INCLUDE_DIR);
        for file in [
            "slicemap_ao.glsl",
            "slicemap_ao_cascade.glsl",
            "slicemap_ao_directions.glsl",
            "slicemap_ao_multi_bounce.glsl",
        ] {
            assert!(dir.join(file).is_file(), "{file} in {GLSL_INCLUDE_DIR}");
        }
        let include = std::fs::read_to_string(dir.join("slicemap_ao.glsl")).unwrap();
        for name in [
            "float slicemap_ao(vec3 world_pos, vec3 world_normal)",
            "float slicemap_ao_point(vec3 world_pos)",
            "vec3 slicemap_bent_normal(vec3 world_pos, vec3 world_normal)",
        ] {
            assert!(include.contains(&format!("{name} {{")), "{name} is defined");
        }
    }
}
