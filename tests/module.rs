//! The engine-facing module: static caching, host mesh layouts, partial recording.

mod common;

use ash::vk;
use common::validated;
use glam::{DMat4, DVec3};
use gpu_allocator::MemoryLocation;
use slicemap_ao::tooling::gpu::Buffer;
use slicemap_ao::tooling::gpu::OneShot;
use slicemap_ao::tooling::scene::Scene;
use slicemap_ao::tooling::Voxelization;
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::{AoModule, ModuleDesc, Motion, ObjectDesc, Pass};
use slicemap_ao::{IndexRef, MeshRef};

fn settings(s: &Scene) -> Settings {
    Settings {
        radius: s.defaults.radius,
        voxels_per_radius: 4.0,
        width: 32,
        height: 32,
    }
}

fn camera(s: &Scene) -> Camera {
    let d = s.defaults;
    d.camera()
}

#[test]
fn cached_statics_give_the_same_slicemap_and_ao_as_voxelizing_everything() {
    let scene = Scene::builtin("default").unwrap();
    validated(|ctx| {
        let mut all = SlicemapAo::new(ctx, &scene, settings(&scene)).unwrap();
        // Every other object static, the sphere (index 1, overlapping the floor) dynamic.
        let mut cached = SlicemapAo::with_motion(ctx, &scene, settings(&scene), |i| {
            if i % 2 == 1 {
                Motion::Dynamic
            } else {
                Motion::Static
            }
        })
        .unwrap();
        for step in 0..3 {
            let offset = DVec3::new(0.3 * step as f64, 0.0, -0.2 * step as f64);
            for r in [&mut all, &mut cached] {
                r.move_object(1, offset).unwrap();
                r.move_object(2, -offset).unwrap(); // a static one moves too: the cache is rebuilt
            }
            let a = all.voxelize_and_read().unwrap();
            let c = cached.voxelize_and_read().unwrap();
            assert!(a.bytes.iter().any(|b| *b != 0));
            assert!(a.bytes == c.bytes, "step {step}: slicemaps differ");
            let (ao_a, _) = all.render(&camera(&scene)).unwrap();
            let (ao_c, _) = cached.render(&camera(&scene)).unwrap();
            assert_eq!(ao_a, ao_c, "step {step}: AO differs");
        }
    });
}

/// The scene's meshes as a host engine might keep them: indexed (`index_type`), positions as
/// RGBA32F with 32-byte vertices (position then 16 bytes of other attributes), each object
/// voxelized as the scene's rule says on `grid` (open meshes and thin solids as surfaces, read
/// through the index buffer bound as storage).
fn host_mesh_buffers(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    scene: &Scene,
    grid: &slicemap_ao::SliceGrid,
    index_type: vk::IndexType,
) -> (Buffer, Buffer, Vec<ObjectDesc>) {
    let (mut vertices, mut indices, mut descs) = (Vec::<f32>::new(), Vec::<u32>::new(), Vec::new());
    for (i, o) in scene.objects.iter().enumerate() {
        let origin = o.bounds().centre();
        let base = (vertices.len() / 8) as i32;
        let first = indices.len() as u32;
        for p in &o.positions {
            let l = *p - origin;
            vertices
                .extend_from_slice(&[l.x as f32, l.y as f32, l.z as f32, 1.0, 9.0, 9.0, 9.0, 9.0]);
        }
        indices.extend(o.triangles.iter().flatten());
        let b = o.bounds();
        let (surface, thin_solid_thickness) = match scene.voxelization(i, grid) {
            Voxelization::Solid => (false, None),
            Voxelization::Surface => (true, None),
            Voxelization::ThinSolid { thickness } => (true, Some(thickness)),
        };
        descs.push(ObjectDesc {
            name: o.name.clone(),
            mesh: MeshRef {
                vertex_buffer: vk::Buffer::null(),
                vertex_offset: 0,
                vertex_stride: 32,
                position_format: vk::Format::R32G32B32A32_SFLOAT,
                indices: None,
                first,
                count: (indices.len() as u32) - first,
                base_vertex: base,
            },
            world_from_object: DMat4::from_translation(origin),
            bounds: slicemap_ao::Aabb {
                min: b.min - origin,
                max: b.max - origin,
            },
            motion: Motion::Static,
            surface,
            thin_solid_thickness,
            mean_thickness: None,
        });
    }
    let index_bytes: Vec<u8> = match index_type {
        vk::IndexType::UINT16 => indices
            .iter()
            .flat_map(|i| u16::try_from(*i).expect("16-bit indices").to_ne_bytes())
            .collect(),
        _ => bytemuck_u32(&indices).to_vec(),
    };
    let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let vb = Buffer::with_data(
        ctx,
        "host vertices",
        bytemuck_f32(&vertices),
        vk::BufferUsageFlags::VERTEX_BUFFER | storage,
    )
    .unwrap();
    let ib = Buffer::with_data(
        ctx,
        "host indices",
        &index_bytes,
        vk::BufferUsageFlags::INDEX_BUFFER | storage,
    )
    .unwrap();
    for d in &mut descs {
        d.mesh.vertex_buffer = vb.handle();
        d.mesh.indices = Some(IndexRef {
            buffer: ib.handle(),
            offset: 0,
            index_type,
        });
    }
    (vb, ib, descs)
}

fn bytemuck_f32(v: &[f32]) -> &[u8] {
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, v.len() * 4) }
}

fn bytemuck_u32(v: &[u32]) -> &[u8] {
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, v.len() * 4) }
}

#[test]
fn host_meshes_indexed_with_any_stride_voxelize_like_the_scene() {
    // Solids, open quads, thin solids (surfaces through the index buffer), 16- and 32-bit.
    let cases = [
        ("default", vk::IndexType::UINT32),
        ("open quads", vk::IndexType::UINT16),
        ("thin-plates", vk::IndexType::UINT32),
        ("thin-plates", vk::IndexType::UINT16),
    ];
    for (name, index_type) in cases {
        let scene = match name {
            // Two open quads (one tilted) and a block: surfaces beside a solid.
            "open quads" => common::scene(
                vec![
                    common::open_quad(
                        "floor",
                        [
                            DVec3::new(-2.0, 0.0, -2.0),
                            DVec3::new(2.0, 0.0, -2.0),
                            DVec3::new(2.0, 0.0, 2.0),
                            DVec3::new(-2.0, 0.0, 2.0),
                        ],
                    ),
                    common::open_quad(
                        "ramp",
                        [
                            DVec3::new(-1.0, 0.2, -1.0),
                            DVec3::new(1.0, 0.9, -1.0),
                            DVec3::new(1.0, 0.9, 1.0),
                            DVec3::new(-1.0, 0.2, 1.0),
                        ],
                    ),
                    slicemap_ao::tooling::scene::cuboid(
                        "block",
                        DVec3::new(0.5, 0.0, 0.5),
                        DVec3::new(1.5, 0.8, 1.5),
                    ),
                ],
                0.5,
            ),
            name => Scene::builtin(name).unwrap(),
        };
        validated(|ctx| {
            let mut reference = SlicemapAo::new(ctx, &scene, settings(&scene)).unwrap();
            let expected = reference.voxelize_and_read().unwrap();
            let s = settings(&scene);
            let desc = ModuleDesc {
                voxels_per_radius: s.voxels_per_radius,
                frames_in_flight: 1,
                estimator: slicemap_ao::Estimator::Sphere,
                // The renderer's lattice planes, so that both fit the same grid.
                lattice_planes: reference.module().desc().lattice_planes,
                ..ModuleDesc::new(scene.bounds(), s.radius, s.width, s.height)
            };
            let mut module = AoModule::new(ctx, &desc).unwrap();
            let (_vb, _ib, descs) = host_mesh_buffers(ctx, &scene, &reference.grid, index_type);
            assert!(
                name == "default" || descs.iter().any(|d| d.surface),
                "{name} has surfaces"
            );
            for d in descs {
                // SAFETY: the buffers (`_vb`, `_ib`) outlive the module's frames.
                unsafe { module.add_object(d).unwrap() };
            }
            let readback = Buffer::new(
                ctx,
                "bytes",
                expected.bytes.len() as u64,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )
            .unwrap();
            let mut submit = OneShot::new(ctx, "module test").unwrap();
            let cmd = submit.begin().unwrap();
            // SAFETY: `cmd` was just begun; submitted and waited for below.
            unsafe {
                module.begin_frame(cmd, 0).unwrap();
                module.record_voxelize(cmd, 0).unwrap();
                module.record_repack(cmd, 0).unwrap();
                module
                    .record_slicemap_readback(cmd, readback.handle(), 0, readback.size())
                    .unwrap();
            }
            submit.submit_and_wait().unwrap();
            module.frame_submitted(0).unwrap();
            assert!(
                readback.mapped().unwrap() == &expected.bytes[..],
                "{name}, {index_type:?}: host-layout meshes voxelize differently"
            );
            // Only voxelize and repack were recorded: the AO pass reads as not recorded.
            let t = module.timings(0).unwrap();
            assert!(t.get(Pass::Voxelize).is_some() && t.get(Pass::Repack).is_some());
            assert!(t.get(Pass::Ao).is_none() && t.get(Pass::GBuffer).is_none());
            drop(submit);
        });
    }
}

/// Adds an object whose buffers are never read: no frame is recorded while it is in the module.
fn add(module: &mut AoModule, desc: ObjectDesc) -> slicemap_ao::Result<slicemap_ao::ObjectId> {
    // SAFETY: every object added through here is removed (or refused) before any frame.
    unsafe { module.add_object(desc) }
}

#[test]
fn bad_host_input_is_an_error_not_a_panic() {
    let scene = Scene::builtin("plane").unwrap();
    validated(|ctx| {
        let s = settings(&scene);
        let mut desc = ModuleDesc {
            output_format: vk::Format::R16_UNORM,
            estimator: slicemap_ao::Estimator::Sphere,
            ..ModuleDesc::new(scene.bounds(), s.radius, 16, 16)
        };
        let mut module = AoModule::new(ctx, &desc).unwrap();
        let mesh = MeshRef {
            vertex_buffer: vk::Buffer::null(),
            vertex_offset: 0,
            vertex_stride: 12,
            position_format: vk::Format::R8G8B8A8_UNORM,
            indices: None,
            first: 0,
            count: 4,
            base_vertex: 0,
        };
        let object = ObjectDesc {
            name: "bad".into(),
            mesh,
            world_from_object: DMat4::IDENTITY,
            bounds: scene.bounds(),
            motion: Motion::Dynamic,
            surface: false,
            thin_solid_thickness: None,
            mean_thickness: None,
        };
        assert!(
            add(&mut module, object.clone()).is_err(),
            "4 vertices is not a triangle list"
        );
        let mut submit = OneShot::new(ctx, "bad input").unwrap();
        let cmd = submit.begin().unwrap();
        // SAFETY: `cmd` was just begun.
        assert!(
            unsafe { module.begin_frame(cmd, 2) }.is_err(),
            "slot out of range"
        );
        let bad_format = ObjectDesc {
            mesh: MeshRef { count: 3, ..mesh },
            ..object.clone()
        };
        assert!(
            add(&mut module, bad_format).is_err(),
            "unsupported position format"
        );
        let mesh = MeshRef {
            count: 3,
            position_format: vk::Format::R32G32B32_SFLOAT,
            ..mesh
        };
        let nan = ObjectDesc {
            mesh,
            world_from_object: DMat4::from_translation(DVec3::NAN),
            ..object.clone()
        };
        assert!(add(&mut module, nan).is_err(), "non-finite transform");
        let thin = |surface, thickness| ObjectDesc {
            mesh,
            surface,
            thin_solid_thickness: Some(thickness),
            mean_thickness: None,
            ..object.clone()
        };
        assert!(
            add(&mut module, thin(false, 0.01)).is_err(),
            "a thin-solid thickness without surface"
        );
        assert!(
            add(&mut module, thin(true, f64::NAN)).is_err(),
            "a non-finite thin-solid thickness"
        );
        let id = add(&mut module, ObjectDesc { mesh, ..object }).unwrap();
        assert!(module
            .set_transform(id, DMat4::from_scale(DVec3::splat(f64::INFINITY)))
            .is_err());
        module.remove_object(id).unwrap();
        assert!(module.remove_object(id).is_err());
        submit.submit_and_wait().unwrap();
        drop(submit);
        desc.output_format = vk::Format::R8G8B8A8_UNORM;
        assert!(
            AoModule::new(ctx, &desc).is_err(),
            "AO output must be R8 or R16 UNORM"
        );
        desc.output_format = vk::Format::R8_UNORM;
        desc.frames_in_flight = 0;
        assert!(AoModule::new(ctx, &desc).is_err());
    });
}
