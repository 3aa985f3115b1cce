//! The scene on the CPU: closed solids as triangle meshes in f64, loaded from OBJ or glTF or
//! built in.

use crate::bounds::{overlap_layers, Aabb};
use crate::error::{Error, Result};
use crate::grid::{LatticePlanes, SliceGrid};
use crate::passes::voxelize_surface::{voxelization, Voxelization};
use glam::DVec3;
use std::path::Path;

pub mod city;
pub(crate) mod closed;
pub mod gltf;
pub mod thickness;

/// One closed solid (or, for later issues, a surface), as an indexed triangle mesh.
#[derive(Debug, Clone)]
pub struct Object {
    /// Name from the OBJ file (`object N` when it has none) or of the built-in shape.
    pub name: String,
    /// Vertex positions, world units.
    pub positions: Vec<DVec3>,
    /// One normal per position, when the file has them.
    pub normals: Option<Vec<DVec3>>,
    /// Triangles as indices into `positions`, counter-clockwise seen from outside for built-in
    /// shapes (winding does not matter to the voxelizer or the G-buffer).
    pub triangles: Vec<[u32; 3]>,
}

impl Object {
    /// The box around every position (referenced or not).
    pub fn bounds(&self) -> Aabb {
        Aabb::from_points(&self.positions)
    }

    /// Corners of triangle `t`.
    pub fn triangle(&self, t: usize) -> [DVec3; 3] {
        self.triangles[t].map(|i| self.positions[i as usize])
    }

    /// Whether XOR parity fills this mesh correctly: every edge, welded by position and split
    /// at the vertices lying on it (T-junctions), is shared by an even number of triangles, and
    /// some face is not cancelled by a coincident copy. Parity needs even, not exactly two:
    /// non-manifold edges of touching solids fill right. An object that fails is voxelized as a
    /// surface (see `voxelize_surface`), never filled.
    pub fn is_closed(&self) -> bool {
        crate::tooling::scene::closed::is_closed(&self.positions, &self.triangles)
    }

    /// The solid's thickness: the area-weighted median inward distance of its faces (see
    /// [`thickness`]), or the mean thickness 2 |V| / A where no inward ray meets a face; zero
    /// for a mesh without volume. Signed like the volume: negative for a mesh wound clockwise
    /// seen from outside (a thin solid's mid-surface moves its faces inward by half of it).
    pub fn signed_thickness(&self) -> f64 {
        let c = self.bounds().centre();
        let (mut volume, mut area) = (0.0, 0.0);
        let corners: Vec<[DVec3; 3]> = (0..self.triangles.len())
            .map(|t| self.triangle(t))
            .collect();
        for [a, b, d] in corners.iter().map(|t| t.map(|p| p - c)) {
            volume += a.dot(b.cross(d)) / 6.0;
            area += (b - a).cross(d - a).length() / 2.0;
        }
        if volume == 0.0 || area == 0.0 {
            return 0.0;
        }
        thickness::median_inward_distance(&corners, volume > 0.0)
            .unwrap_or(2.0 * volume.abs() / area)
            .copysign(volume)
    }

    /// The object turned by `angle` radians about `axis` through its box centre.
    pub fn rotated(mut self, axis: DVec3, angle: f64) -> Self {
        let c = self.bounds().centre();
        let r = glam::DMat3::from_axis_angle(axis.normalize(), angle);
        self.positions
            .iter_mut()
            .for_each(|p| *p = c + r * (*p - c));
        if let Some(normals) = &mut self.normals {
            normals.iter_mut().for_each(|n| *n = r * *n);
        }
        self
    }

    fn translated(mut self, d: DVec3) -> Self {
        self.positions.iter_mut().for_each(|p| *p += d);
        self
    }
}

/// Camera and radius a scene suggests when the command line gives none.
#[derive(Debug, Clone, Copy)]
pub struct SceneDefaults {
    /// Camera position.
    pub eye: DVec3,
    /// Point the camera looks at.
    pub target: DVec3,
    /// Camera up direction.
    pub up: DVec3,
    /// Vertical field of view, degrees.
    pub fovy_degrees: f64,
    /// Tangent-sphere radius R, world units.
    pub radius: f64,
}

impl SceneDefaults {
    /// The default camera.
    pub fn camera(&self) -> crate::tooling::camera::Camera {
        crate::tooling::camera::Camera {
            eye: self.eye,
            target: self.target,
            up: self.up,
            fovy_degrees: self.fovy_degrees,
            ortho_height: None,
        }
    }
}

/// A scene: the objects (each with at least one triangle) and its suggested camera and radius.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The solids, in file (or built-in) order; object indices elsewhere refer to this order.
    pub objects: Vec<Object>,
    /// Camera and radius to use when none is given.
    pub defaults: SceneDefaults,
    /// How solids thinner than a voxel are voxelized: the product's rule unless a measurement
    /// asks for another.
    pub thin_rule: ThinRule,
}

/// How the tooling (host and CPU reference alike) voxelizes closed solids thinner than a
/// voxel: the product's rule, or one of the rules it is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThinRule {
    /// The mid-surface thickened and sampled at jittered voxel centres
    /// ([`Voxelization::ThinSolid`]): the product.
    #[default]
    JitteredCentres,
    /// Parity fill alone, as for thick solids: the paper's voxel-centre rule.
    VoxelCentres,
    /// Every voxel the solid's faces meet, no fill, as an open mesh.
    Faces,
}

impl ThinRule {
    /// `rule` as this one turns it for a thin solid; thick solids and open meshes unchanged.
    pub fn apply(self, rule: Voxelization) -> Voxelization {
        match (self, rule) {
            (ThinRule::VoxelCentres, Voxelization::ThinSolid { .. }) => Voxelization::Solid,
            (ThinRule::Faces, Voxelization::ThinSolid { .. }) => Voxelization::Surface,
            _ => rule,
        }
    }
}

/// The largest vertex coordinate a scene may have, in magnitude: f32 holds it, and the
/// squared extents of boxes around such vertices (the BVH's surface areas) too.
pub const MAX_COORDINATE: f64 = 1e15;

/// `builtin:many1k`'s, `many10k`'s and `many50k`'s objects: a floor and a `side` x `side` grid
/// of small boxes on it, a unit apart, box k (object k + 1) moved by `offset(k)`.
pub fn many_boxes(side: usize, offset: impl Fn(usize) -> DVec3) -> Vec<Object> {
    let half = side as f64 / 2.0;
    let mut objects = vec![cuboid(
        "floor",
        DVec3::new(-half - 1.0, -0.5, -half - 1.0),
        DVec3::new(half + 1.0, 0.0, half + 1.0),
    )];
    for i in 0..side {
        for j in 0..side {
            let c = DVec3::new(0.5 - half + i as f64, 0.0, 0.5 - half + j as f64)
                + offset(i * side + j);
            objects.push(cuboid(
                &format!("box {i},{j}"),
                c + DVec3::new(-0.25, 0.0, -0.25),
                c + DVec3::new(0.25, 0.6, 0.25),
            ));
        }
    }
    objects
}

/// Names accepted by `builtin:NAME`.
pub const BUILTIN_SCENES: &[&str] = &[
    "default", "plane", "wall", "many", "many1k", "many10k", "many50k", "city2km",
];

impl Scene {
    /// Builds a scene from objects, checks it, and derives defaults from its box.
    pub fn new(objects: Vec<Object>) -> Result<Self> {
        let objects: Vec<Object> = objects
            .into_iter()
            .filter(|o| !o.triangles.is_empty())
            .collect();
        if objects.is_empty() {
            return Err(Error::Scene("the scene has no triangles".into()));
        }
        for o in &objects {
            if let Some(p) = o.positions.iter().find(|p| !p.is_finite()) {
                return Err(Error::Scene(format!(
                    "object '{}' has a non-finite vertex position {p}",
                    o.name
                )));
            }
            if let Some(p) = o
                .positions
                .iter()
                .find(|p| p.abs().max_element() > MAX_COORDINATE)
            {
                return Err(Error::Scene(format!(
                    "object '{}' has a vertex at ({:e}, {:e}, {:e}), beyond the ±{MAX_COORDINATE:e} the f32 vertex buffers and ray tracer hold",
                    o.name, p.x, p.y, p.z
                )));
            }
            let n = o.positions.len() as u32;
            if let Some(t) = o.triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
                return Err(Error::Scene(format!(
                    "object '{}' has a face index out of range: {t:?} with {n} vertices",
                    o.name
                )));
            }
        }
        let b = objects
            .iter()
            .map(Object::bounds)
            .fold(Aabb::EMPTY, |a, b| a.union(&b));
        let d = b.diagonal().max(f64::MIN_POSITIVE);
        let defaults = SceneDefaults {
            eye: b.centre() + DVec3::new(0.55, 0.45, 0.7) * d,
            target: b.centre(),
            up: DVec3::Y,
            fovy_degrees: 45.0,
            radius: d / 20.0,
        };
        Ok(Self {
            objects,
            defaults,
            thin_rule: ThinRule::default(),
        })
    }

    /// The planes the finest voxels put faces on for this scene: per axis, the axis-aligned
    /// faces of its closed solids of most area ([`LatticePlanes::heaviest`]). Open surfaces are
    /// left out: they are voxelized as the voxels their faces meet, and one on a voxel face
    /// meets the voxels of both sides.
    pub fn lattice_planes(&self) -> LatticePlanes {
        let surfaces = self.surfaces();
        LatticePlanes::heaviest(
            self.objects
                .iter()
                .zip(surfaces)
                .filter(|(_, surface)| !surface)
                .flat_map(|(o, _)| (0..o.triangles.len()).map(move |t| o.triangle(t))),
        )
    }

    /// The box around every object.
    pub fn bounds(&self) -> Aabb {
        self.objects
            .iter()
            .map(Object::bounds)
            .fold(Aabb::EMPTY, |a, b| a.union(&b))
    }

    /// `builtin:NAME`, or a path to a glTF file (`.gltf` or `.glb`, any case) or else an OBJ
    /// file.
    pub fn from_arg(arg: &str) -> Result<Self> {
        let path = Path::new(arg);
        let extension = path.extension().map(|e| e.to_ascii_lowercase());
        match (arg.strip_prefix("builtin:"), extension) {
            (Some(name), _) => Self::builtin(name),
            (None, Some(e)) if e == "gltf" || e == "glb" => Self::load_gltf(path),
            (None, _) => Self::load_obj(path),
        }
    }

    /// Loads a glTF 2.0 file: each triangle primitive of the default scene's nodes is one
    /// object, in world coordinates (see [`gltf`]).
    pub fn load_gltf(path: &Path) -> Result<Self> {
        gltf::load(path)
    }

    /// Loads an OBJ file: each `o` (or `g`) is one object. Faces are triangulated; normals
    /// (`vn`) are kept when present.
    pub fn load_obj(path: &Path) -> Result<Self> {
        let io = |message: String| Error::Io {
            path: path.display().to_string(),
            message,
        };
        if !path.is_file() {
            return Err(io("no such file".into()));
        }
        let options = tobj::LoadOptions {
            single_index: true,
            triangulate: true,
            ignore_points: true,
            ignore_lines: true,
        };
        let (models, _) = tobj::load_obj(path, &options)
            .map_err(|e| io(format!("not a readable OBJ file ({e})")))?;
        if models.is_empty() {
            return Err(io("no faces found: not an OBJ file, or an empty one".into()));
        }
        let objects = models
            .into_iter()
            .enumerate()
            .map(|(i, m)| {
                let mesh = m.mesh;
                let v3 = |a: &[f64]| {
                    a.chunks_exact(3)
                        .map(|c| DVec3::new(c[0], c[1], c[2]))
                        .collect::<Vec<_>>()
                };
                let positions = v3(&mesh.positions);
                let normals = (!mesh.normals.is_empty()
                    && mesh.normals.len() == mesh.positions.len())
                .then(|| v3(&mesh.normals));
                let triangles = mesh
                    .indices
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect();
                let name = if m.name.is_empty() || m.name == "unnamed_object" {
                    format!("object {i}")
                } else {
                    m.name
                };
                Object {
                    name,
                    positions,
                    normals,
                    triangles,
                }
            })
            .collect();
        Self::new(objects).map_err(|e| match e {
            Error::Scene(m) => io(m),
            e => e,
        })
    }

    /// A built-in scene, by one of the names in [`BUILTIN_SCENES`].
    ///
    /// # Errors
    /// [`Error::Scene`] for an unknown name.
    pub fn builtin(name: &str) -> Result<Self> {
        let unknown = || {
            Error::Scene(format!(
                "unknown built-in scene '{name}' (known: {}, {})",
                BUILTIN_SCENES.join(", "),
                REPORT_SCENES.join(", ")
            ))
        };
        let floor = || {
            cuboid(
                "floor",
                DVec3::new(-4.0, -0.5, -4.0),
                DVec3::new(4.0, 0.0, 4.0),
            )
        };
        let (objects, defaults) = match name {
            "default" => (
                vec![
                    floor(),
                    // Sunk 0.1 into the floor: an interpenetration the union must fill.
                    uv_sphere("sphere", DVec3::new(-1.6, 0.9, 0.2), 1.0, 32, 16),
                    // Resting face to face on the floor.
                    cuboid(
                        "box",
                        DVec3::new(0.4, 0.0, -1.6),
                        DVec3::new(1.9, 1.5, -0.1),
                    ),
                    torus("torus", DVec3::new(0.6, 0.3, 1.8), 0.9, 0.3, 48, 16),
                    // A pillar sunk through the floor, and a block pushed into the box.
                    cylinder("pillar", DVec3::new(2.6, -0.4, 1.4), 0.35, 2.8, 32),
                    cuboid(
                        "wedge block",
                        DVec3::new(1.5, 0.0, -0.6),
                        DVec3::new(2.6, 0.8, 0.6),
                    ),
                ],
                SceneDefaults {
                    eye: DVec3::new(5.0, 4.5, 6.5),
                    target: DVec3::new(0.3, 0.4, 0.2),
                    up: DVec3::Y,
                    fovy_degrees: 45.0,
                    radius: 0.5,
                },
            ),
            "plane" => (
                vec![floor()],
                SceneDefaults {
                    eye: DVec3::new(0.0, 6.0, 0.01),
                    target: DVec3::ZERO,
                    up: DVec3::Y,
                    fovy_degrees: 50.0,
                    radius: 0.5,
                },
            ),
            "wall" => (
                vec![
                    floor(),
                    cuboid(
                        "wall",
                        DVec3::new(0.0, 0.0, -4.0),
                        DVec3::new(1.0, 2.0, 4.0),
                    ),
                ],
                SceneDefaults {
                    eye: DVec3::new(-1.0, 5.0, 0.0),
                    target: DVec3::new(-1.0, 0.0, 0.0),
                    up: DVec3::NEG_Z,
                    fovy_degrees: 40.0,
                    radius: 0.5,
                },
            ),
            // Many static objects and one that moves (the last): the static-caching benchmark
            // of `slicemap-ao animate`.
            "many" => {
                let mut objects = vec![cuboid(
                    "floor",
                    DVec3::new(-6.0, -0.5, -6.0),
                    DVec3::new(6.0, 0.0, 6.0),
                )];
                for i in 0..7 {
                    for j in 0..7 {
                        let c = DVec3::new(-4.5 + 1.5 * i as f64, 0.0, -4.5 + 1.5 * j as f64);
                        let name = format!("block {i},{j}");
                        objects.push(if (i + j) % 2 == 0 {
                            cuboid(
                                &name,
                                c + DVec3::new(-0.35, 0.0, -0.35),
                                c + DVec3::new(0.35, 0.9, 0.35),
                            )
                        } else {
                            uv_sphere(&name, c + DVec3::new(0.0, 0.4, 0.0), 0.4, 16, 8)
                        });
                    }
                }
                objects.push(uv_sphere(
                    "mover",
                    DVec3::new(0.75, 0.45, 0.75),
                    0.45,
                    24,
                    12,
                ));
                let defaults = SceneDefaults {
                    eye: DVec3::new(7.0, 7.5, 9.0),
                    target: DVec3::new(0.0, 0.0, 0.0),
                    up: DVec3::Y,
                    fovy_degrees: 45.0,
                    radius: 0.5,
                };
                (objects, defaults)
            }
            // A thousand, ten thousand, fifty thousand objects: a floor and a grid of small
            // boxes on it, for the cost of many objects (`animate --dynamic-share`).
            "many1k" | "many10k" | "many50k" => {
                let side = match name {
                    "many1k" => 32,
                    "many10k" => 100,
                    _ => 224,
                };
                let objects = many_boxes(side, |_| DVec3::ZERO);
                let defaults = SceneDefaults {
                    eye: DVec3::new(0.0, 12.0, 20.0),
                    target: DVec3::ZERO,
                    up: DVec3::Y,
                    fovy_degrees: 50.0,
                    radius: 0.5,
                };
                (objects, defaults)
            }
            // An open world: a 2 km x 2 km city at R = 0.5 (see [`city`]).
            "city2km" => (city::objects(), city::STREET_VIEW),
            _ => match report_scene(name) {
                Some(scene) => scene,
                None => return Err(unknown()),
            },
        };
        let mut scene = Self::new(objects)?;
        scene.defaults = defaults;
        Ok(scene)
    }

    /// How object `index` is voxelized on `grid` (see [`voxelization`]), under `thin_rule`.
    pub fn voxelization(&self, index: usize, grid: &SliceGrid) -> Voxelization {
        let o = &self.objects[index];
        self.thin_rule
            .apply(voxelization(!o.is_closed(), o.signed_thickness(), grid))
    }

    /// Names of the objects voxelized as surfaces on `grid` (open meshes, and solids thinner
    /// than a voxel as their thickened mid-surface), for the user.
    pub fn surface_names(&self, grid: &SliceGrid) -> Vec<&str> {
        (0..self.objects.len())
            .filter(|&i| self.voxelization(i, grid) != Voxelization::Solid)
            .map(|i| self.objects[i].name.as_str())
            .collect()
    }

    /// Per object, whether it is an open mesh (see `Object::is_closed`): voxelized as a surface.
    pub fn surfaces(&self) -> Vec<bool> {
        self.objects.iter().map(|o| !o.is_closed()).collect()
    }

    /// Each object's overlap layer (see docs/design.md). Surfaces are OR-ed, never XOR-ed:
    /// they stay in layer 0 and take no part in the colouring.
    pub fn overlap_layers(&self) -> Vec<u32> {
        let surface = self.surfaces();
        let solids: Vec<usize> = (0..self.objects.len()).filter(|&i| !surface[i]).collect();
        let boxes: Vec<Aabb> = solids.iter().map(|&i| self.objects[i].bounds()).collect();
        let mut layer = vec![0u32; self.objects.len()];
        for (i, l) in solids.into_iter().zip(overlap_layers(&boxes)) {
            layer[i] = l;
        }
        layer
    }

    /// The same scene moved by `offset` and scaled by `scale` about the origin (radius too).
    pub fn transformed(&self, offset: DVec3, scale: f64) -> Self {
        let objects = self
            .objects
            .iter()
            .map(|o| {
                let mut o = o.clone();
                o.positions
                    .iter_mut()
                    .for_each(|p| *p = *p * scale + offset);
                o
            })
            .collect();
        let d = self.defaults;
        Self {
            objects,
            defaults: SceneDefaults {
                eye: d.eye * scale + offset,
                target: d.target * scale + offset,
                radius: d.radius * scale,
                ..d
            },
            thin_rule: self.thin_rule,
        }
    }
}

// ---- Built-in scenes of the error-against-time report ----------------------------------------
// Each shows a case where screen-space AO is known to fail; all use R = 0.5 on an 8 x 8 floor.

/// Names accepted by `builtin:NAME` besides `BUILTIN_SCENES`: the report's scenes.
pub const REPORT_SCENES: &[&str] = &[
    "offscreen",
    "floating-plate",
    "thin-walls",
    "thin-plates",
    "room",
];

fn report_scene(name: &str) -> Option<(Vec<Object>, SceneDefaults)> {
    let floor = cuboid(
        "floor",
        DVec3::new(-4.0, -0.5, -4.0),
        DVec3::new(4.0, 0.0, 4.0),
    );
    let looking_down = |eye: DVec3, target: DVec3| SceneDefaults {
        eye,
        target,
        up: DVec3::Y,
        fovy_degrees: 45.0,
        radius: 0.5,
    };
    Some(match name {
        // Straight down at the floor; a wall stands just beyond the image's right edge, within
        // R of the floor pixels there. The view narrows towards the camera, so no part of the
        // wall is on screen.
        "offscreen" => (
            vec![
                floor,
                cuboid(
                    "wall beyond the edge",
                    DVec3::new(1.85, 0.0, -4.0),
                    DVec3::new(2.6, 1.5, 4.0),
                ),
            ],
            SceneDefaults {
                eye: DVec3::new(0.0, 5.0, 0.0),
                target: DVec3::ZERO,
                up: DVec3::NEG_Z,
                fovy_degrees: 40.0,
                radius: 0.5,
            },
        ),
        // A plate 1.1 above the floor, beyond both references' reach (the tangent sphere's top
        // at 2R = 1, the rays' 2R): nothing occludes the floor below it, but in the depth
        // buffer the plate's edge is a cliff in front of the floor.
        "floating-plate" => (
            vec![
                floor,
                cuboid(
                    "plate",
                    DVec3::new(-1.2, 1.1, -1.2),
                    DVec3::new(1.2, 1.25, 1.2),
                ),
            ],
            looking_down(DVec3::new(3.5, 5.0, 5.5), DVec3::new(0.0, 0.6, 0.0)),
        ),
        // Walls thinner than R / 4 (one voxel at K = 4 or less): the depth buffer takes each
        // for a solid as deep as the scene behind it.
        "thin-walls" => {
            let mut objects = vec![floor];
            for (k, x) in [-1.5f64, -0.6, 0.3, 1.2].iter().enumerate() {
                objects.push(cuboid(
                    &format!("thin wall {k}"),
                    DVec3::new(*x, 0.0, -2.5),
                    DVec3::new(x + 0.1, 1.4, 2.5),
                ));
            }
            (
                objects,
                looking_down(DVec3::new(4.5, 3.5, 3.0), DVec3::new(0.0, 0.5, 0.0)),
            )
        }
        // Thin solids, R = 0.4 (voxel 0.1 at K = 4): standing plates 1/8, 1/4,
        // 1/2, 1 and 2 voxels (of K = 4) thick, turned and tilted; floating plates, flat and
        // steep; a comb of fins 1/5 voxel thick. At K = 2 every plate is a voxel or less, at
        // K = 8 the two thinnest are.
        "thin-plates" => {
            let mut objects = vec![cuboid(
                "floor",
                DVec3::new(-2.4, -0.3, -2.4),
                DVec3::new(2.4, 0.0, 2.4),
            )];
            let thickness = [0.0125, 0.025, 0.05, 0.1, 0.2];
            let names = ["1/8", "1/4", "1/2", "1", "2"];
            for (i, (t, name)) in thickness.iter().zip(names).enumerate() {
                let x = -1.6 + 0.8 * i as f64;
                let plate = cuboid(
                    &format!("standing plate {name} voxel"),
                    DVec3::new(x - 0.35, 0.0, -0.4 - t / 2.0),
                    DVec3::new(x + 0.35, 0.6, -0.4 + t / 2.0),
                );
                let turn = (17.0 * i as f64).to_radians();
                let tilt = (7.0 * i as f64).to_radians();
                objects.push(plate.rotated(DVec3::Y, turn).rotated(DVec3::X, tilt));
            }
            for (i, (t, angle)) in [(0.0125, 4.0f64), (0.05, 11.0), (0.025, 40.0)]
                .iter()
                .enumerate()
            {
                let x = -1.2 + 1.1 * i as f64;
                let plate = cuboid(
                    &format!("floating plate {i}"),
                    DVec3::new(x - 0.4, 0.3 - t / 2.0, 0.7),
                    DVec3::new(x + 0.4, 0.3 + t / 2.0, 1.5),
                );
                objects.push(plate.rotated(DVec3::new(0.3, 0.0, 1.0), angle.to_radians()));
            }
            for i in 0..5 {
                let x = -0.9 + 0.15 * i as f64;
                objects.push(cuboid(
                    &format!("fin {i}"),
                    DVec3::new(x, 0.0, -1.9),
                    DVec3::new(x + 0.02, 0.5, -1.2),
                ));
            }
            (
                objects,
                SceneDefaults {
                    eye: DVec3::new(2.6, 2.6, 3.2),
                    target: DVec3::new(0.0, 0.2, -0.2),
                    up: DVec3::Y,
                    fovy_degrees: 45.0,
                    radius: 0.4,
                },
            )
        }
        // A closed room (floor, ceiling, four walls) seen from inside a corner.
        "room" => {
            let (inner, t) = (3.0, 0.2);
            let (lo, hi) = (-inner - t, inner + t);
            (
                vec![
                    cuboid("floor", DVec3::new(lo, -t, lo), DVec3::new(hi, 0.0, hi)),
                    cuboid(
                        "ceiling",
                        DVec3::new(lo, 3.0, lo),
                        DVec3::new(hi, 3.0 + t, hi),
                    ),
                    cuboid(
                        "wall -x",
                        DVec3::new(lo, 0.0, lo),
                        DVec3::new(-inner, 3.0, hi),
                    ),
                    cuboid(
                        "wall +x",
                        DVec3::new(inner, 0.0, lo),
                        DVec3::new(hi, 3.0, hi),
                    ),
                    cuboid(
                        "wall -z",
                        DVec3::new(-inner, 0.0, lo),
                        DVec3::new(inner, 3.0, -inner),
                    ),
                    cuboid(
                        "wall +z",
                        DVec3::new(-inner, 0.0, inner),
                        DVec3::new(inner, 3.0, hi),
                    ),
                    cuboid(
                        "block",
                        DVec3::new(-1.0, 0.0, -1.6),
                        DVec3::new(0.2, 0.9, -0.4),
                    ),
                ],
                SceneDefaults {
                    eye: DVec3::new(2.5, 2.3, 2.5),
                    target: DVec3::new(-1.5, 0.7, -1.5),
                    up: DVec3::Y,
                    fovy_degrees: 70.0,
                    radius: 0.5,
                },
            )
        }
        _ => return None,
    })
}

/// A closed box, outward-facing counter-clockwise triangles.
pub fn cuboid(name: &str, min: DVec3, max: DVec3) -> Object {
    let c = |i: u32| {
        DVec3::new(
            if i & 1 != 0 { max.x } else { min.x },
            if i & 2 != 0 { max.y } else { min.y },
            if i & 4 != 0 { max.z } else { min.z },
        )
    };
    let positions = (0..8).map(c).collect();
    #[rustfmt::skip]
    let quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Object {
        name: name.into(),
        positions,
        normals: None,
        triangles,
    }
}

/// A closed UV sphere.
pub fn uv_sphere(name: &str, centre: DVec3, r: f64, segments: u32, rings: u32) -> Object {
    let mut positions = vec![DVec3::new(0.0, -r, 0.0), DVec3::new(0.0, r, 0.0)];
    for ring in 1..rings {
        let phi = std::f64::consts::PI * ring as f64 / rings as f64;
        for s in 0..segments {
            let th = std::f64::consts::TAU * s as f64 / segments as f64;
            positions.push(DVec3::new(phi.sin() * th.cos(), -phi.cos(), phi.sin() * th.sin()) * r);
        }
    }
    let idx = |ring: u32, s: u32| 2 + (ring - 1) * segments + s % segments;
    let mut triangles = Vec::new();
    for s in 0..segments {
        triangles.push([0, idx(1, s), idx(1, s + 1)]);
        triangles.push([1, idx(rings - 1, s + 1), idx(rings - 1, s)]);
        for ring in 1..rings - 1 {
            let (a, b, c, d) = (
                idx(ring, s),
                idx(ring, s + 1),
                idx(ring + 1, s + 1),
                idx(ring + 1, s),
            );
            triangles.push([a, d, c]);
            triangles.push([a, c, b]);
        }
    }
    Object {
        name: name.into(),
        positions,
        normals: None,
        triangles,
    }
    .translated(centre)
}

/// A closed torus around the y axis.
pub fn torus(
    name: &str,
    centre: DVec3,
    major: f64,
    minor: f64,
    segments: u32,
    sides: u32,
) -> Object {
    let mut positions = Vec::new();
    for s in 0..segments {
        let th = std::f64::consts::TAU * s as f64 / segments as f64;
        for k in 0..sides {
            let ph = std::f64::consts::TAU * k as f64 / sides as f64;
            let rr = major + minor * ph.cos();
            positions.push(DVec3::new(rr * th.cos(), minor * ph.sin(), rr * th.sin()));
        }
    }
    let idx = |s: u32, k: u32| (s % segments) * sides + k % sides;
    let mut triangles = Vec::new();
    for s in 0..segments {
        for k in 0..sides {
            let (a, b, c, d) = (idx(s, k), idx(s + 1, k), idx(s + 1, k + 1), idx(s, k + 1));
            triangles.push([a, c, b]);
            triangles.push([a, d, c]);
        }
    }
    Object {
        name: name.into(),
        positions,
        normals: None,
        triangles,
    }
    .translated(centre)
}

/// A closed cylinder standing on `base` along +y.
pub fn cylinder(name: &str, base: DVec3, r: f64, height: f64, segments: u32) -> Object {
    let mut positions = vec![DVec3::ZERO, DVec3::new(0.0, height, 0.0)];
    for s in 0..segments {
        let th = std::f64::consts::TAU * s as f64 / segments as f64;
        positions.push(DVec3::new(r * th.cos(), 0.0, r * th.sin()));
        positions.push(DVec3::new(r * th.cos(), height, r * th.sin()));
    }
    let lo = |s: u32| 2 + 2 * (s % segments);
    let hi = |s: u32| 3 + 2 * (s % segments);
    let mut triangles = Vec::new();
    for s in 0..segments {
        triangles.push([0, lo(s), lo(s + 1)]);
        triangles.push([1, hi(s + 1), hi(s)]);
        triangles.push([lo(s), hi(s), hi(s + 1)]);
        triangles.push([lo(s), hi(s + 1), lo(s + 1)]);
    }
    Object {
        name: name.into(),
        positions,
        normals: None,
        triangles,
    }
    .translated(base)
}
