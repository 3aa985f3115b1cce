//! The sparse exact reference against the dense one, and on the 2 km city.
//!
//! The timing of the city at 512 x 512 from both views is an ignored test:
//! `cargo test --release --test open_world_reference -- --ignored --nocapture`.

use slicemap_ao::tooling::reference::ao::{references, ColumnLattice, ReferenceOptions, Tracer};
use slicemap_ao::tooling::reference::sparse::{
    open_world_error, open_world_error_against, ray_traced_view, sparse_exact, sparse_exact_with,
    ColumnAxis, SparseOptions, SparseReference,
};
use slicemap_ao::tooling::scene::{city, SceneDefaults};
use slicemap_ao::tooling::{Camera, Scene};
use std::time::Instant;

const SIZE: u32 = 64;

fn dense(scene: &Scene, columns_per_radius: f64) -> Vec<f64> {
    let options = ReferenceOptions {
        columns_per_radius,
        rays: 1,
        ..Default::default()
    };
    let camera = Camera::of_scene(scene);
    references(scene, &camera, SIZE, SIZE, scene.defaults.radius, &options)
        .unwrap()
        .exact
}

fn sparse(scene: &Scene, columns_per_radius: f64, axis: ColumnAxis) -> SparseReference {
    let options = SparseOptions {
        columns_per_radius,
        axis,
        progress: false,
    };
    let camera = Camera::of_scene(scene);
    sparse_exact_with(scene, &camera, SIZE, SIZE, scene.defaults.radius, &options).unwrap()
}

#[test]
fn on_the_dense_lattice_the_sparse_reference_is_the_dense_one() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let r = scene.defaults.radius;
    let options = ReferenceOptions {
        columns_per_radius: 8.0,
        rays: 1,
        ..Default::default()
    };
    let want = references(&scene, &camera, SIZE, SIZE, r, &options).unwrap();
    let got = sparse(&scene, 8.0, ColumnAxis::FewestColumns);
    assert_eq!(got.silhouette, want.silhouette);
    let mut seen = 0;
    for (index, (a, b)) in got.exact.iter().zip(&want.exact).enumerate() {
        assert!((a - b).abs() <= 1e-12, "pixel {index}: {a} against {b}");
        seen += usize::from(*b < 1.0);
    }
    assert!(
        seen > 100,
        "only {seen} occluded pixels: the check checks little"
    );
    // And it traced only what the balls cross.
    let [n0, n1] = got.lattice.dims();
    assert!(
        got.columns_traced < n0 * n1,
        "{} of {}",
        got.columns_traced,
        n0 * n1
    );
}

/// The ray-traced view's values are the ones `render --score` traces, bit for bit.
#[test]
fn the_ray_traced_view_is_what_render_score_traces() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let r = scene.defaults.radius;
    let options = ReferenceOptions {
        columns_per_radius: 1.0,
        rays: 64,
        ..Default::default()
    };
    let want = references(&scene, &camera, SIZE, SIZE, r, &options).unwrap();
    let got = ray_traced_view(&scene, &camera, SIZE, SIZE, r, 64, false).unwrap();
    assert_eq!(got.silhouette, want.silhouette);
    assert_eq!(got.ray_traced, want.ray_traced);
    let occluded = got.ray_traced.iter().filter(|v| **v < 1.0).count();
    assert!(occluded > 100, "only {occluded} occluded pixels");
    // Scored against itself, E is 0; reading every pixel unoccluded, 1.
    let own: Vec<f32> = got.ray_traced.iter().map(|v| *v as f32).collect();
    let e = open_world_error_against(
        &own,
        &got.surface,
        &got.silhouette,
        &got.ray_traced,
        camera.eye,
        r,
    );
    assert!(e.e_image.abs() < 1e-6, "{e:?}");
    let blind = vec![1.0f32; own.len()];
    let e = open_world_error_against(
        &blind,
        &got.surface,
        &got.silhouette,
        &got.ray_traced,
        camera.eye,
        r,
    );
    assert!((e.e_image - 1.0).abs() < 1e-9, "{e:?}");
    assert!(ray_traced_view(&scene, &camera, SIZE, SIZE, r, 0, false).is_err());
}

fn differences(a: &[f64], b: &[f64], mask: &[bool]) -> (f64, f64) {
    let d: Vec<f64> = (0..a.len())
        .filter(|&i| !mask[i])
        .map(|i| (a[i] - b[i]).abs())
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (mean, d.iter().copied().fold(0.0, f64::max))
}

#[test]
fn along_the_thinnest_axis_it_differs_by_quadrature_error_only() {
    // builtin:default's thinnest axis is y, the dense field's x: two quadratures of one
    // integral over lattices R / cpr apart. Their difference must shrink as the columns get
    // denser (a wrong column, or a ball integrated off its centre, would not) and stay small
    // (measured: mean 5e-4, max 0.03 at 8 columns per R; 1.5e-4 and 0.013 at 16).
    let scene = Scene::builtin("default").unwrap();
    let mut last = (f64::INFINITY, f64::INFINITY);
    for cpr in [8.0, 16.0] {
        let thin = sparse(&scene, cpr, ColumnAxis::Thinnest);
        assert_eq!(thin.lattice.axis(), 1);
        let (mean, max) = differences(&thin.exact, &dense(&scene, cpr), &thin.silhouette);
        eprintln!("{cpr} columns per R: y against x lattice, mean {mean:.2e}, max {max:.2e}");
        assert!(mean < 1e-3 && max < 0.05, "mean {mean}, max {max}");
        assert!(mean < last.0 && max < last.1);
        last = (mean, max);
    }
}

#[test]
fn bad_arguments_are_errors() {
    let scene = Scene::builtin("plane").unwrap();
    let camera = Camera::of_scene(&scene);
    for (r, cpr, w) in [
        (0.0, 8.0, 8),
        (f64::NAN, 8.0, 8),
        (0.5, 0.5, 8),
        (0.5, f64::NAN, 8),
    ] {
        assert!(sparse_exact(&scene, &camera, w, 8, r, cpr, false).is_err());
    }
    assert!(sparse_exact(&scene, &camera, 0, 8, 0.5, 8.0, false).is_err());
    let bad_camera = Camera {
        target: camera.eye,
        ..camera
    };
    assert!(sparse_exact(&scene, &bad_camera, 8, 8, 0.5, 8.0, false).is_err());
    let options = SparseOptions {
        axis: ColumnAxis::World(3),
        ..Default::default()
    };
    assert!(sparse_exact_with(&scene, &camera, 8, 8, 0.5, &options).is_err());
}

fn city_view(view: &SceneDefaults, size: u32, cpr: f64) -> SparseReference {
    let scene = Scene::builtin("city2km").unwrap();
    sparse_exact(&scene, &view.camera(), size, size, view.radius, cpr, false).unwrap()
}

#[test]
fn the_city_street_view_is_sparse_and_has_creases_near_the_eye() {
    let view = city::STREET_VIEW;
    let reference = city_view(&view, SIZE, 8.0);
    let [n0, n1] = reference.lattice.dims();
    assert_eq!(reference.lattice.axis(), 1, "columns along y for a city");
    assert!(
        (reference.columns_traced as f64) < 1e-3 * (n0 * n1) as f64,
        "{} of {} columns",
        reference.columns_traced,
        n0 * n1
    );
    let eye = view.eye;
    let near_occluded = (0..reference.exact.len())
        .filter(|&i| !reference.silhouette[i] && reference.exact[i] < 1.0)
        .filter(|&i| {
            reference.surface[i].is_some_and(|s| (s.position - eye).length() <= 20.0 * view.radius)
        })
        .count();
    assert!(near_occluded > 0, "no creases within 20 R of the eye");
    // The reference against itself, and against an image that sees no occlusion at all.
    let own: Vec<f32> = reference.exact.iter().map(|&a| a as f32).collect();
    let e = open_world_error(&own, &reference, eye, view.radius);
    assert!(e.near_pixels > 0 && e.far_unoccluded_pixels > 0, "{e:?}");
    assert!(
        e.e_image < 1e-6 && e.e_near < 1e-6 && e.far_darkening < 1e-6,
        "{e:?}"
    );
    let blind = vec![1.0f32; own.len()];
    let e = open_world_error(&blind, &reference, eye, view.radius);
    assert!((e.e_image - 1.0).abs() < 1e-9 && (e.e_near - 1.0).abs() < 1e-9);
}

#[test]
fn from_forty_units_up_nothing_is_near() {
    let view = city::RAISED_VIEW;
    let reference = city_view(&view, SIZE, 8.0);
    let own: Vec<f32> = reference.exact.iter().map(|&a| a as f32).collect();
    let e = open_world_error(&own, &reference, view.eye, view.radius);
    assert!(e.pixels > 0 && e.far_unoccluded_pixels > 0, "{e:?}");
    assert!(e.near_pixels == 0 && e.e_near.is_nan(), "{e:?}");
}

#[test]
fn the_reference_sees_the_ground_along_its_triangles_shared_diagonal() {
    // The ground's top and bottom faces are two 2 km triangles each, meeting on the line x = z,
    // traced in f32: a column there must still cross the ground exactly once each way (a
    // crossing found twice or missed would flip the parity of everything above it).
    let scene = Scene::builtin("city2km").unwrap();
    let tracer = Tracer::new(&scene);
    let spacing = 0.5 / 8.0;
    let lattice = ColumnLattice::along(1, &scene.bounds(), 1.0 + spacing, spacing).unwrap();
    let [n0, n1] = lattice.dims();
    let mut checked = 0;
    for i in (0..n0).step_by(7) {
        for j in i.saturating_sub(2)..(i + 3).min(n1) {
            let start = lattice.column_start(i, j);
            if start.x.abs() > city::GROUND_HALF - 0.01 || start.z.abs() > city::GROUND_HALF - 0.01
            {
                continue;
            }
            let ground = [-city::GROUND_THICKNESS - start.y, -start.y];
            let intervals = lattice.trace(&tracer, i, j);
            assert!(
                intervals
                    .iter()
                    .any(|v| v[0] <= ground[0] + 1e-3 && v[1] >= ground[1] - 1e-3),
                "column at {start}: {intervals:?}"
            );
            checked += 1;
        }
    }
    assert!(checked > 10_000, "{checked}");
}

/// The timing: the 2 km city at 512 x 512 from both views.
#[test]
#[ignore = "timing: about 1 s a view at 8 columns per R on two cores, 10 to 15 s at 32"]
fn city2km_reference_time_at_512() {
    for cpr in [8.0, 16.0, 32.0] {
        for (name, view) in [("street", city::STREET_VIEW), ("raised", city::RAISED_VIEW)] {
            let t = Instant::now();
            let reference = city_view(&view, 512, cpr);
            let seconds = t.elapsed().as_secs_f64();
            let own: Vec<f32> = reference.exact.iter().map(|&a| a as f32).collect();
            let e = open_world_error(&own, &reference, view.eye, view.radius);
            eprintln!(
                "city2km {name} 512x512, {cpr} columns per R: {seconds:.2} s, {} columns traced, \
                 {} pixels ({} near, {} far unoccluded)",
                reference.columns_traced, e.pixels, e.near_pixels, e.far_unoccluded_pixels
            );
        }
    }
}
