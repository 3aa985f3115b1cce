//! What the host-shader queries cost against the AO pass, on this machine: one frame of
//! `builtin:default` at 256 x 256, then the same frame with the queries at every G-buffer point
//! (`slicemap_ao`, a quarter of the directions, `slicemap_ao_point`), run by the standalone
//! host's compute probe; medians of 7 warm frames, for both estimators.
//!
//! `cargo run --release --example query_cost`

use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::{Camera, QueryPoint, Scene, Settings, SlicemapAo};
use slicemap_ao::{Context, ContextDesc, Estimator, Motion, Pass};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> slicemap_ao::Result<()> {
    let ctx = Context::new(&ContextDesc { validate: false })?;
    let scene = Scene::builtin("default")?;
    let camera = Camera::of_scene(&scene);
    println!("device: {}", ctx.device_name());
    for estimator in [Estimator::Sphere, Estimator::Cosine { directions: 8 }] {
        let settings = Settings {
            radius: 0.5,
            voxels_per_radius: 4.0,
            width: 256,
            height: 256,
        };
        let options = HostOptions {
            estimator,
            ..HostOptions::default()
        };
        let mut r = SlicemapAo::with_options(&ctx, &scene, settings, |_| Motion::Dynamic, options)?;
        let (_, surfaces) = r.render_surfaces(&camera)?;
        let surface: Vec<QueryPoint> = surfaces
            .iter()
            .filter_map(|s| s.map(|(p, n)| QueryPoint::surface(p, n)))
            .collect();
        let quarter: Vec<QueryPoint> = surface
            .iter()
            .enumerate()
            .map(|(i, p)| QueryPoint {
                phase: ((i % 4) as u32, 4),
                ..*p
            })
            .collect();
        let point: Vec<QueryPoint> = surface
            .iter()
            .map(|p| QueryPoint::point(p.position))
            .collect();
        let timed = |r: &mut SlicemapAo, points: &[QueryPoint]| -> slicemap_ao::Result<f64> {
            let t = Instant::now();
            if points.is_empty() {
                r.render(&camera)?;
            } else {
                r.render_and_query(&camera, points)?;
            }
            Ok(t.elapsed().as_secs_f64() * 1e3)
        };
        let lists: [(&str, &[QueryPoint]); 4] = [
            ("frame", &[]),
            ("slicemap_ao", &surface),
            ("a quarter of the directions", &quarter),
            ("slicemap_ao_point", &point),
        ];
        for (_, points) in &lists {
            timed(&mut r, points)?;
        }
        let mut ao_pass = Vec::new();
        let mut times = vec![Vec::new(); lists.len()];
        for _ in 0..7 {
            for (k, (_, points)) in lists.iter().enumerate() {
                times[k].push(timed(&mut r, points)?);
                if k == 0 {
                    let t = r.timings()?;
                    ao_pass.push(t.ms(Pass::Ao) + t.ms(Pass::Upsample));
                }
            }
        }
        let frame = median(times[0].clone());
        println!(
            "{} estimator, {} surface points: frame {frame:.1} ms wall, its AO pass {:.2} ms",
            estimator.name(),
            surface.len(),
            median(ao_pass)
        );
        for (k, (name, _)) in lists.iter().enumerate().skip(1) {
            let extra = median(times[k].clone()) - frame;
            println!(
                "  {name}: {extra:.1} ms more, {:.2} us a query",
                extra * 1e3 / surface.len() as f64
            );
        }
    }
    Ok(())
}
