//! glTF 2.0 scenes (`.gltf` with external or embedded buffers, `.glb`) through the `gltf`
//! crate: every triangle primitive of the default scene's node hierarchy is one object, its
//! vertices put in the world by the node's transform composed in f64. Materials, textures,
//! cameras, skins and morph targets are ignored: the AO needs the geometry only.

use crate::error::{Error, Result};
use crate::tooling::scene::{Object, Scene};
use glam::{DMat3, DMat4, DVec3};
use gltf::buffer::Source;
use gltf::mesh::Mode;
use std::path::Path;

/// Loads a glTF file: see the module's documentation. Closed or surface is decided per object
/// on load, as for OBJ.
pub fn load(path: &Path) -> Result<Scene> {
    let io = |message: String| Error::Io {
        path: path.display().to_string(),
        message,
    };
    if !path.is_file() {
        return Err(io("no such file".into()));
    }
    let bytes = std::fs::read(path).map_err(|e| io(format!("cannot read ({e})")))?;
    check_position_indices(&bytes).map_err(io)?;
    let gltf = gltf::Gltf::from_slice(&bytes)
        .map_err(|e| io(format!("not a readable glTF file ({e})")))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf
        .document
        .buffers()
        .map(|b| buffer_data(&b, base, gltf.blob.as_deref()))
        .collect::<std::result::Result<Vec<_>, String>>()
        .map_err(io)?;
    let scene = gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next())
        .ok_or_else(|| io("the file has no scene".into()))?;
    let mut objects = Vec::new();
    let mut path_nodes = Vec::new();
    for node in scene.nodes() {
        visit(
            &node,
            DMat4::IDENTITY,
            &buffers,
            &mut path_nodes,
            &mut objects,
        )
        .map_err(io)?;
    }
    if objects.is_empty() {
        return Err(io("the default scene has no triangle primitives".into()));
    }
    Scene::new(objects).map_err(|e| match e {
        Error::Scene(m) => io(m),
        e => e,
    })
}

/// That every primitive's POSITION names an accessor the file has: gltf-json's validation
/// indexes the accessors by it unchecked (and panics on a file that lacks it).
fn check_position_indices(bytes: &[u8]) -> std::result::Result<(), String> {
    let json = if bytes.starts_with(b"glTF") {
        match gltf::Glb::from_slice(bytes) {
            Ok(glb) => glb.json.into_owned(),
            // Left to the full parse, which says why.
            Err(_) => return Ok(()),
        }
    } else {
        bytes.to_vec()
    };
    let Ok(root) = gltf::json::deserialize::from_slice::<gltf::json::Root>(&json) else {
        return Ok(());
    };
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            let position = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
            if let Some(index) = primitive.attributes.get(&position) {
                if index.value() >= root.accessors.len() {
                    return Err(format!(
                        "mesh {m} primitive {p}: POSITION is accessor {}, of {} accessors",
                        index.value(),
                        root.accessors.len()
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Adds the objects of `node` and its descendants; `parent` is the parent's world transform,
/// `path_nodes` the indices of the nodes above (a node met again is a cycle).
fn visit(
    node: &gltf::Node,
    parent: DMat4,
    buffers: &[Vec<u8>],
    path_nodes: &mut Vec<usize>,
    objects: &mut Vec<Object>,
) -> std::result::Result<(), String> {
    if path_nodes.contains(&node.index()) {
        return Err(format!("node {} is its own ancestor", node.index()));
    }
    let local = node.transform().matrix().map(|c| c.map(f64::from));
    let world = parent * DMat4::from_cols_array_2d(&local);
    if let Some(mesh) = node.mesh() {
        for primitive in mesh.primitives() {
            let name = match (node.name(), mesh.name()) {
                (Some(n), _) | (None, Some(n)) => format!("{n} #{}", primitive.index()),
                (None, None) => format!("node {} #{}", node.index(), primitive.index()),
            };
            objects.push(object(&primitive, world, buffers, name)?);
        }
    }
    path_nodes.push(node.index());
    for child in node.children() {
        visit(&child, world, buffers, path_nodes, objects)?;
    }
    path_nodes.pop();
    Ok(())
}

/// One primitive as an object in world coordinates.
fn object(
    primitive: &gltf::Primitive,
    world: DMat4,
    buffers: &[Vec<u8>],
    name: String,
) -> std::result::Result<Object, String> {
    // The reader trusts the accessors it reads (an index accessor of floats, a view past its
    // buffer): each is checked first.
    use gltf::accessor::{DataType, Dimensions};
    if let Some(a) = primitive.get(&gltf::Semantic::Positions) {
        check_accessor(&a, buffers, &[DataType::F32], Dimensions::Vec3, &name)?;
    }
    if let Some(a) = primitive.get(&gltf::Semantic::Normals) {
        check_accessor(&a, buffers, &[DataType::F32], Dimensions::Vec3, &name)?;
    }
    if let Some(a) = primitive.indices() {
        let types = [DataType::U8, DataType::U16, DataType::U32];
        check_accessor(&a, buffers, &types, Dimensions::Scalar, &name)?;
    }
    let reader = primitive.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
    let positions: Vec<DVec3> = reader
        .read_positions()
        .ok_or_else(|| format!("'{name}' has no POSITION attribute"))?
        .map(|p| world.transform_point3(DVec3::from(p.map(f64::from))))
        .collect();
    // Normals go by the inverse transpose: non-uniform scales keep them perpendicular.
    let normal_from_local = DMat3::from_mat4(world).inverse().transpose();
    let normals = reader.read_normals().map(|n| {
        n.map(|n| (normal_from_local * DVec3::from(n.map(f64::from))).normalize_or_zero())
            .collect::<Vec<_>>()
    });
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    let triangles = match primitive.mode() {
        Mode::Triangles => indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
        Mode::TriangleStrip => indices.windows(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Mode::TriangleFan => indices
            .iter()
            .skip(1)
            .zip(indices.iter().skip(2))
            .map(|(b, c)| [indices[0], *b, *c])
            .collect(),
        mode => {
            return Err(format!(
                "'{name}' draws {mode:?}: only triangle primitives are supported"
            ))
        }
    };
    let normals = normals.filter(|n| n.len() == positions.len());
    Ok(Object {
        name,
        positions,
        normals,
        triangles,
    })
}

/// That `accessor` (of primitive `name`) has one of `types` in `dimensions`, no sparse part, and
/// every element inside its view and its view inside its buffer's bytes.
fn check_accessor(
    accessor: &gltf::Accessor,
    buffers: &[Vec<u8>],
    types: &[gltf::accessor::DataType],
    dimensions: gltf::accessor::Dimensions,
    name: &str,
) -> std::result::Result<(), String> {
    let what = format!("'{name}': accessor {}", accessor.index());
    if !types.contains(&accessor.data_type()) || accessor.dimensions() != dimensions {
        return Err(format!(
            "{what} is {:?} {:?}, not one of {types:?} {dimensions:?}",
            accessor.data_type(),
            accessor.dimensions()
        ));
    }
    if accessor.sparse().is_some() {
        return Err(format!("{what} is sparse: not supported"));
    }
    let view = accessor
        .view()
        .ok_or_else(|| format!("{what} has no buffer view"))?;
    let buffer_len = buffers.get(view.buffer().index()).map_or(0, Vec::len) as u64;
    let view_end = view.offset() as u64 + view.length() as u64;
    if view_end > buffer_len {
        return Err(format!(
            "{what}: its view ends at byte {view_end}, past its buffer's {buffer_len}"
        ));
    }
    let size = accessor.size() as u64;
    let stride = view.stride().map_or(size, |s| s as u64);
    let count = accessor.count() as u64;
    let end = match count {
        0 => 0,
        n => accessor.offset() as u64 + stride * (n - 1) + size,
    };
    if end > view.length() as u64 {
        return Err(format!(
            "{what}: {count} elements end at byte {end} of a view of {}",
            view.length()
        ));
    }
    Ok(())
}

/// The bytes of one buffer: the GLB's binary chunk, a file beside the glTF, or a base64 data
/// URI; at least as many as the buffer declares (the reader slices by the declared views).
fn buffer_data(
    buffer: &gltf::Buffer,
    base: &Path,
    blob: Option<&[u8]>,
) -> std::result::Result<Vec<u8>, String> {
    let data = match buffer.source() {
        Source::Bin => blob
            .ok_or_else(|| {
                format!(
                    "buffer {} is a GLB binary chunk the file lacks",
                    buffer.index()
                )
            })?
            .to_vec(),
        Source::Uri(uri) if uri.starts_with("data:") => {
            let (_, payload) = uri.split_once(";base64,").ok_or_else(|| {
                format!("buffer {}: a data URI that is not base64", buffer.index())
            })?;
            base64_decode(payload)
                .ok_or_else(|| format!("buffer {}: invalid base64 data", buffer.index()))?
        }
        Source::Uri(uri) => {
            let file = base.join(percent_decode(uri));
            std::fs::read(&file)
                .map_err(|e| format!("external buffer '{}' cannot be read ({e})", file.display()))?
        }
    };
    if data.len() < buffer.length() {
        return Err(format!(
            "buffer {} holds {} bytes, {} declared",
            buffer.index(),
            data.len(),
            buffer.length()
        ));
    }
    Ok(data)
}

/// A URI's %XX escapes decoded (glTF's relative URIs are percent-encoded).
fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match (bytes[i], hex) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (b, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Standard base64 (padding optional); `None` on any other character.
fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let text = text.trim_end_matches('=').as_bytes();
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for &c in text {
        acc = (acc << 6) | value(c)? as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_percent_decoding() {
        assert_eq!(base64_decode("TWFu").unwrap(), b"Man");
        assert_eq!(base64_decode("TWE=").unwrap(), b"Ma");
        assert_eq!(base64_decode("TQ==").unwrap(), b"M");
        assert!(base64_decode("T*==").is_none());
        assert_eq!(percent_decode("a%20b.bin"), "a b.bin");
        assert_eq!(percent_decode("50%.bin"), "50%.bin");
    }
}
