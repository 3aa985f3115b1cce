//! The AO pass over the host conventions engines use: depth formats, reversed or standard Z,
//! normal encodings and spaces, R8 or R16 output, the host's own target. Each must give the
//! same AO as the reference host (D32 reversed Z, RGBA16F world normals, R16) within what its
//! quantization explains.

mod common;

use ash::vk;
use common::validated;
use slicemap_ao::tooling::host::gbuffer::GBufferLayout;
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::{Scene, Settings, SlicemapAo};
use slicemap_ao::AoScale;
use slicemap_ao::Motion;
use slicemap_ao::{NormalEncoding, NormalSpace};

fn render(options: HostOptions) -> Vec<f32> {
    let scene = Scene::builtin("default").unwrap();
    let d = scene.defaults;
    let camera = d.camera();
    let settings = Settings {
        radius: d.radius,
        voxels_per_radius: 4.0,
        width: 64,
        height: 64,
    };
    validated(|ctx| {
        let mut r =
            SlicemapAo::with_options(ctx, &scene, settings, |_| Motion::Dynamic, options).unwrap();
        r.render(&camera).unwrap().0
    })
}

/// (mean, 99th percentile, max) absolute difference. An R8 output is off by at most half a step
/// (1/510) from R16.
fn diff(a: &[f32], b: &[f32]) -> (f64, f64, f64) {
    let mut d: Vec<f64> = a.iter().zip(b).map(|(x, y)| (x - y).abs() as f64).collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (mean, d[d.len() * 99 / 100], d[d.len() - 1])
}

#[test]
fn host_conventions_give_the_reference_ao() {
    let reference = render(HostOptions::default());
    assert!(reference.iter().any(|a| *a < 0.8));
    let base = GBufferLayout::default();
    // (name, options, mean bound, p99 bound)
    let cases = [
        (
            "standard Z, D32",
            HostOptions {
                gbuffer: GBufferLayout {
                    reversed_z: false,
                    ..base
                },
                ..Default::default()
            },
            1e-4,
            1e-3,
        ),
        (
            "view-space octahedral RG16_SNORM",
            HostOptions {
                gbuffer: GBufferLayout {
                    normal_format: vk::Format::R16G16_SNORM,
                    normal_encoding: NormalEncoding::Octahedral,
                    normal_space: NormalSpace::View,
                    ..base
                },
                ..Default::default()
            },
            1e-4,
            1e-3,
        ),
        (
            "world normals in RGBA8_UNORM",
            HostOptions {
                gbuffer: GBufferLayout {
                    normal_format: vk::Format::R8G8B8A8_UNORM,
                    normal_encoding: NormalEncoding::XyzUnorm,
                    ..base
                },
                ..Default::default()
            },
            // 8-bit normals tilt the sphere by up to ~0.2 degrees (measured: p99 0.0031).
            1e-3,
            1e-2,
        ),
        (
            "R8 output into the host's image",
            HostOptions {
                output_format: vk::Format::R8_UNORM,
                host_target: true,
                ..Default::default()
            },
            2e-3,
            2e-3,
        ),
        (
            "D16 reversed Z",
            HostOptions {
                gbuffer: GBufferLayout {
                    depth_format: vk::Format::D16_UNORM,
                    ..base
                },
                ..Default::default()
            },
            // Reconstruction error stays inside the sphere's 1/256-voxel guard (measured: max 0.0008).
            1e-4,
            2e-3,
        ),
    ];
    for (name, options, mean_bound, p99_bound) in cases {
        let ao = render(options);
        let (mean, p99, max) = diff(&reference, &ao);
        eprintln!("{name}: mean {mean:.5}, p99 {p99:.5}, max {max:.5}");
        assert!(
            mean <= mean_bound && p99 <= p99_bound,
            "{name}: mean {mean}, p99 {p99}, max {max}"
        );
    }
}

/// At half resolution the upsample (a compute pass) writes the host's own target as a storage
/// image between two barriers of the module's: the same AO, bit for bit, as into the module's
/// own image, under synchronization validation.
#[test]
fn half_resolution_writes_the_hosts_target_like_its_own() {
    let half = HostOptions {
        ao_scale: AoScale::Half,
        ..Default::default()
    };
    let own = render(half);
    let host = render(HostOptions {
        host_target: true,
        ..half
    });
    assert!(own.iter().any(|a| *a < 0.8) && own.contains(&1.0));
    assert_eq!(own, host);
}
