//! glTF 2.0 import (`.gltf` JSON and `.glb` binary) into a plain [`Scene`].
//!
//! Every byte read from the file is bounds-checked here; malformed input yields a
//! [`SceneError`], never a panic.

use super::{
    AlphaMode, Assets, Filter, LightKind, Material, MaterialId, MeshData, MeshId, Sampler, Scene,
    SceneCamera, SceneInstance, SceneLight, SceneNode, TextureData, TextureId, TextureRef,
    UvTransform, Wrap, default_range,
};
use glam::{Mat4, Quat, Vec3, Vec4};
use gltf::json;
use json::accessor::{ComponentType, Type};
use json::validation::Checked;
use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Extensions this importer implements; any other name in `extensionsRequired` is
/// rejected, and any other in `extensionsUsed` is a warning.
const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_emissive_strength",
    "KHR_materials_unlit",
    "KHR_texture_transform",
];

/// Largest image width or height accepted (larger is an [`SceneError::Image`]).
const MAX_IMAGE_SIZE: u32 = 16384;

/// Bound on decoded bytes per encoded byte of an image (deflate's limit is about 1032).
const MAX_IMAGE_EXPANSION: u64 = 1100;

/// Largest size in bytes accepted for an accessor without a buffer view (zeros plus
/// sparse values): such an accessor's count is backed by no data at all.
const MAX_VIEWLESS_BYTES: u64 = 64 << 20;

/// Why a glTF file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Malformed or truncated JSON or GLB container.
    #[error("malformed glTF: {0}")]
    Parse(String),
    #[error("unsupported glTF version {0} (only 2.x is supported)")]
    UnsupportedVersion(String),
    #[error("required extension {0} is not supported")]
    UnsupportedRequiredExtension(String),
    /// An index in the document points past the end of the array it refers to.
    #[error("{from} refers to {kind} {index}, which does not exist")]
    MissingReference {
        from: String,
        kind: &'static str,
        index: usize,
    },
    #[error("buffer {index} ({uri}) is missing: {reason}")]
    MissingBuffer {
        index: usize,
        uri: String,
        reason: String,
    },
    #[error("invalid data URI in {what}: {reason}")]
    InvalidDataUri { what: String, reason: String },
    /// A buffer, buffer view or accessor reaches past the bytes that back it.
    #[error("buffer too short: {what} needs {needed} bytes but only {available} are available")]
    BufferTooShort {
        what: String,
        needed: u64,
        available: u64,
    },
    #[error("invalid accessor {accessor}: {reason}")]
    InvalidAccessor { accessor: usize, reason: String },
    #[error("mesh {mesh} primitive {primitive} has no POSITION attribute")]
    MissingPositions { mesh: usize, primitive: usize },
    #[error(
        "mesh {mesh} primitive {primitive}: vertex index {index} is out of range for {vertex_count} vertices"
    )]
    IndexOutOfRange {
        mesh: usize,
        primitive: usize,
        index: u32,
        vertex_count: usize,
    },
    #[error("mesh {mesh} primitive {primitive}: position of vertex {vertex} is not finite")]
    NonFinitePosition {
        mesh: usize,
        primitive: usize,
        vertex: usize,
    },
    #[error(
        "mesh {mesh} primitive {primitive}: primitive mode {mode} is not supported (only TRIANGLES)"
    )]
    UnsupportedPrimitiveMode {
        mesh: usize,
        primitive: usize,
        mode: String,
    },
    #[error("node {node} has a non-finite transform")]
    NonFiniteTransform { node: usize },
    #[error("image {index} cannot be loaded: {reason}")]
    Image { index: usize, reason: String },
    /// A material's texture reads `TEXCOORD_{set}`, which a primitive drawn with it lacks.
    #[error(
        "mesh {mesh} primitive {primitive}: material {material} samples a texture through TEXCOORD_{set}, which the primitive does not have"
    )]
    MissingTexCoord {
        mesh: usize,
        primitive: usize,
        material: usize,
        set: u32,
    },
    #[error("too many materials: {count} needed, the limit is {limit}")]
    TooManyMaterials { count: usize, limit: usize },
}

impl SceneError {
    /// The variant's name, e.g. `"BufferTooShort"`: a stable key for counting errors.
    pub fn kind(&self) -> &'static str {
        match self {
            SceneError::Io { .. } => "Io",
            SceneError::Parse(_) => "Parse",
            SceneError::UnsupportedVersion(_) => "UnsupportedVersion",
            SceneError::UnsupportedRequiredExtension(_) => "UnsupportedRequiredExtension",
            SceneError::MissingReference { .. } => "MissingReference",
            SceneError::MissingBuffer { .. } => "MissingBuffer",
            SceneError::InvalidDataUri { .. } => "InvalidDataUri",
            SceneError::BufferTooShort { .. } => "BufferTooShort",
            SceneError::InvalidAccessor { .. } => "InvalidAccessor",
            SceneError::MissingPositions { .. } => "MissingPositions",
            SceneError::IndexOutOfRange { .. } => "IndexOutOfRange",
            SceneError::NonFinitePosition { .. } => "NonFinitePosition",
            SceneError::UnsupportedPrimitiveMode { .. } => "UnsupportedPrimitiveMode",
            SceneError::NonFiniteTransform { .. } => "NonFiniteTransform",
            SceneError::Image { .. } => "Image",
            SceneError::MissingTexCoord { .. } => "MissingTexCoord",
            SceneError::TooManyMaterials { .. } => "TooManyMaterials",
        }
    }
}

/// Loads a `.gltf` or `.glb` file; external buffers and images resolve against its directory.
pub fn load_gltf(path: &Path) -> Result<Scene, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_owned(),
        source,
    })?;
    load_gltf_slice(&bytes, Some(path.parent().unwrap_or(Path::new(""))))
}

/// Loads a glTF document from memory (JSON or GLB). Relative URIs resolve against
/// `base_dir`; without one, only data URIs and the GLB binary chunk are available.
///
/// Mesh primitives become meshes in file order; glTF material `i` becomes
/// [`MaterialId`]`(i)`, and a default material is appended when a primitive has none.
/// [`Scene::nodes`] lists the nodes of the default scene (else scene 0, else every
/// root node) in depth-first order. A point or spot light without `range` gets
/// [`default_range`] of its intensity. Orthographic cameras are skipped with a warning.
///
/// Materials carry every core metallic-roughness slot (base colour, metallic-roughness,
/// normal with `scale`, occlusion with `strength`, emissive), each texture with its UV
/// set, `KHR_texture_transform` (whose `texCoord` overrides the textureInfo's) and
/// sampler (none: trilinear repeat), plus `alphaMode`/`alphaCutoff`, `doubleSided`,
/// `KHR_materials_unlit` and `KHR_materials_emissive_strength`. Policies:
///
/// - a texture reading `TEXCOORD_2` or higher falls back to `TEXCOORD_0` with a
///   warning; one reading `TEXCOORD_1` on a primitive without it is
///   [`SceneError::MissingTexCoord`];
/// - a mesh drawn with a normal-mapped material gets tangents: its `TANGENT`
///   (validated: finite, non-zero, `w` = +-1) or MikkTSpace's in the normal map's
///   (transformed) UV space; other meshes have none;
/// - images decode to RGBA8 (16-bit and grey PNGs, JPEG) up to 16384 x 16384; an image
///   file outside the scene's folder (`..`, absolute path) loads with a warning;
/// - a name in `extensionsUsed` that is not implemented (and not required) is one
///   warning; an unimplemented required one is an error.
pub fn load_gltf_slice(bytes: &[u8], base_dir: Option<&Path>) -> Result<Scene, SceneError> {
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        split_glb(bytes)?
    } else {
        (bytes, None)
    };
    let json_bytes = json_bytes
        .strip_prefix(b"\xEF\xBB\xBF")
        .unwrap_or(json_bytes);
    if json_bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(SceneError::Parse("the file is empty".into()));
    }
    let raw: serde_json::Value =
        serde_json::from_slice(json_bytes).map_err(|e| SceneError::Parse(e.to_string()))?;
    check_required_extensions(&raw)?;
    let root: json::Root =
        serde_json::from_slice(json_bytes).map_err(|e| SceneError::Parse(e.to_string()))?;
    if root.asset.version.split('.').next() != Some("2") {
        return Err(SceneError::UnsupportedVersion(root.asset.version.clone()));
    }
    let buffers = root
        .buffers
        .iter()
        .enumerate()
        .map(|(i, b)| load_buffer(i, b, bin, base_dir))
        .collect::<Result<Vec<_>, _>>()?;
    let doc = Doc {
        root: &root,
        raw: &raw,
        buffers,
        base_dir,
    };
    Importer {
        doc: &doc,
        scene: Scene::default(),
        images: HashMap::new(),
    }
    .run()
}

fn check_required_extensions(raw: &serde_json::Value) -> Result<(), SceneError> {
    let Some(required) = raw.get("extensionsRequired") else {
        return Ok(());
    };
    let list = required
        .as_array()
        .ok_or_else(|| SceneError::Parse("extensionsRequired is not an array".into()))?;
    for name in list {
        let name = name
            .as_str()
            .ok_or_else(|| SceneError::Parse("extensionsRequired holds a non-string".into()))?;
        if !SUPPORTED_EXTENSIONS.contains(&name) {
            return Err(SceneError::UnsupportedRequiredExtension(name.to_owned()));
        }
    }
    Ok(())
}

/// Splits a GLB container into its JSON chunk and optional BIN chunk.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), SceneError> {
    let err = |m: String| SceneError::Parse(format!("GLB: {m}"));
    let u32_at = |b: &[u8], at: usize| {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
    };
    let (Some(version), Some(length)) = (u32_at(bytes, 4), u32_at(bytes, 8)) else {
        return Err(err(format!("truncated header ({} bytes)", bytes.len())));
    };
    if version != 2 {
        return Err(SceneError::UnsupportedVersion(format!(
            "GLB container version {version}"
        )));
    }
    if length > bytes.len() {
        return Err(err(format!(
            "truncated: the header declares {length} bytes but the file has {}",
            bytes.len()
        )));
    }
    let body = bytes.get(12..length).ok_or_else(|| {
        err(format!(
            "declared length {length} is shorter than the header"
        ))
    })?;
    let (mut at, mut json, mut bin) = (0usize, None, None);
    while at < body.len() {
        let (Some(len), Some(ty)) = (u32_at(body, at), body.get(at + 4..at + 8)) else {
            return Err(err(format!("truncated chunk header at byte {}", 12 + at)));
        };
        at += 8;
        let data = body
            .get(at..)
            .and_then(|rest| rest.get(..len))
            .ok_or_else(|| {
                err(format!(
                    "chunk at byte {} declares {len} bytes but only {} remain",
                    4 + at,
                    body.len() - at
                ))
            })?;
        at += len;
        match (json.is_none(), ty) {
            (true, b"JSON") => json = Some(data),
            (true, _) => return Err(err("the first chunk is not JSON".into())),
            (false, b"BIN\0") if bin.is_none() => bin = Some(data),
            _ => {} // unknown chunks are ignored, as the spec requires
        }
    }
    Ok((json.ok_or_else(|| err("no JSON chunk".into()))?, bin))
}

fn load_buffer<'a>(
    index: usize,
    buffer: &json::Buffer,
    bin: Option<&'a [u8]>,
    base_dir: Option<&Path>,
) -> Result<Cow<'a, [u8]>, SceneError> {
    let data: Cow<'a, [u8]> = match &buffer.uri {
        None => match bin {
            Some(bin) if index == 0 => Cow::Borrowed(bin),
            _ => {
                return Err(SceneError::MissingBuffer {
                    index,
                    uri: "GLB binary chunk".into(),
                    reason: "buffer has no uri and the file has no binary chunk for it".into(),
                });
            }
        },
        Some(uri) if uri.starts_with("data:") => Cow::Owned(
            decode_data_uri(uri)
                .map_err(|reason| SceneError::InvalidDataUri {
                    what: format!("buffer {index}"),
                    reason,
                })?
                .0,
        ),
        Some(uri) => {
            let missing = |reason: String| SceneError::MissingBuffer {
                index,
                uri: uri.clone(),
                reason,
            };
            let path = resolve_uri(uri, base_dir).map_err(missing)?;
            Cow::Owned(
                std::fs::read(&path)
                    .map_err(|e| missing(format!("cannot read {}: {e}", path.display())))?,
            )
        }
    };
    let declared = buffer.byte_length.0;
    if (data.len() as u64) < declared {
        return Err(SceneError::BufferTooShort {
            what: format!("buffer {index} (byteLength)"),
            needed: declared,
            available: data.len() as u64,
        });
    }
    // `declared <= data.len()`, so it fits in usize.
    Ok(match data {
        Cow::Borrowed(b) => Cow::Borrowed(&b[..declared as usize]),
        Cow::Owned(mut v) => {
            v.truncate(declared as usize);
            Cow::Owned(v)
        }
    })
}

/// The file path a relative URI names.
fn resolve_uri(uri: &str, base_dir: Option<&Path>) -> Result<PathBuf, String> {
    if uri.contains("://") {
        return Err("only data URIs and relative file paths are supported".into());
    }
    let base = base_dir.ok_or("no base directory to resolve a relative path against")?;
    Ok(base.join(percent_decode(uri)))
}

/// Whether a relative-file URI names a file outside the base folder: an absolute path,
/// or one whose `..` climb above it.
fn escapes_base(uri: &str) -> bool {
    use std::path::Component;
    let path = percent_decode(uri);
    let path = Path::new(&path);
    let mut depth = 0i32;
    for c in path.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => return true,
            Component::ParentDir => depth -= 1,
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
        }
        if depth < 0 {
            return true;
        }
    }
    false
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && let (Some(h), Some(l)) = (
                b.get(i + 1).and_then(|&c| hex(c)),
                b.get(i + 2).and_then(|&c| hex(c)),
            )
        {
            out.push((h * 16 + l) as u8);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Decodes `data:[<media type>][;base64],<data>`, returning the bytes and media type.
fn decode_data_uri(uri: &str) -> Result<(Vec<u8>, String), String> {
    let rest = uri.strip_prefix("data:").ok_or("not a data URI")?;
    let (header, data) = rest
        .split_once(',')
        .ok_or("no ',' separates the header from the data")?;
    match header.strip_suffix(";base64") {
        Some(mime) => Ok((base64_decode(data)?, mime.to_owned())),
        None => Ok((percent_decode(data).into_bytes(), header.to_owned())),
    }
}

/// Standard or URL-safe base64, padding optional, ASCII whitespace ignored.
fn base64_decode(s: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    let body = s.trim_end_matches(['=', ' ', '\n', '\r', '\t']);
    for (i, c) in body.bytes().enumerate() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => {
                return Err(format!(
                    "invalid base64 character {:?} at offset {i}",
                    c as char
                ));
            }
        };
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    if bits == 6 {
        return Err("base64 data ends in the middle of a byte".into());
    }
    Ok(out)
}

/// The parsed document and the bytes of its buffers.
struct Doc<'a> {
    root: &'a json::Root,
    raw: &'a serde_json::Value,
    buffers: Vec<Cow<'a, [u8]>>,
    base_dir: Option<&'a Path>,
}

/// An accessor's elements, densely packed (no stride) with sparse substitution applied.
struct Dense {
    bytes: Vec<u8>,
    component: ComponentType,
    normalized: bool,
}

fn missing(from: impl Into<String>, kind: &'static str, index: usize) -> SceneError {
    SceneError::MissingReference {
        from: from.into(),
        kind,
        index,
    }
}

impl Doc<'_> {
    /// The bytes of buffer view `index` and its stride.
    fn view(
        &self,
        index: usize,
        from: &dyn Fn() -> String,
    ) -> Result<(&[u8], Option<usize>), SceneError> {
        let view = self
            .root
            .buffer_views
            .get(index)
            .ok_or_else(|| missing(from(), "buffer view", index))?;
        let buffer = view.buffer.value();
        let data = self
            .buffers
            .get(buffer)
            .ok_or_else(|| missing(format!("buffer view {index}"), "buffer", buffer))?;
        let start = view.byte_offset.map_or(0, |o| o.0);
        let end = start.saturating_add(view.byte_length.0);
        if end > data.len() as u64 {
            return Err(SceneError::BufferTooShort {
                what: format!("buffer view {index} (buffer {buffer})"),
                needed: end,
                available: data.len() as u64,
            });
        }
        Ok((
            &data[start as usize..end as usize],
            view.byte_stride.map(|s| s.0),
        ))
    }

    fn dense(
        &self,
        index: usize,
        expect: Type,
        from: &dyn Fn() -> String,
    ) -> Result<Dense, SceneError> {
        let acc = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| missing(from(), "accessor", index))?;
        let invalid = |reason: String| SceneError::InvalidAccessor {
            accessor: index,
            reason,
        };
        let Checked::Valid(json::accessor::GenericComponentType(component)) = acc.component_type
        else {
            return Err(invalid("unknown componentType".into()));
        };
        match acc.type_ {
            Checked::Valid(ty) if ty == expect => {}
            Checked::Valid(ty) => {
                return Err(invalid(format!("type is {ty:?}, expected {expect:?}")));
            }
            Checked::Invalid => return Err(invalid("unknown type".into())),
        }
        let elem = (component.size() * expect.multiplicity()) as u64;
        let count = acc.count.0;
        let mut bytes = match acc.buffer_view {
            Some(view) => {
                let (data, stride) = self.view(view.value(), &|| format!("accessor {index}"))?;
                let stride = stride.map_or(elem, |s| s as u64);
                if stride < elem {
                    return Err(invalid(format!(
                        "byteStride {stride} is smaller than an element ({elem} bytes)"
                    )));
                }
                let offset = acc.byte_offset.map_or(0, |o| o.0);
                let needed = if count == 0 {
                    offset
                } else {
                    offset
                        .saturating_add(stride.saturating_mul(count - 1))
                        .saturating_add(elem)
                };
                if needed > data.len() as u64 {
                    return Err(SceneError::BufferTooShort {
                        what: format!("accessor {index} ({count} elements)"),
                        needed,
                        available: data.len() as u64,
                    });
                }
                // Every element lies within `data`, so all offsets below fit in usize.
                let (offset, stride, elem) = (offset as usize, stride as usize, elem as usize);
                let mut out = Vec::with_capacity(count as usize * elem);
                for i in 0..count as usize {
                    let start = offset + i * stride;
                    out.extend_from_slice(&data[start..start + elem]);
                }
                out
            }
            None if count.saturating_mul(elem) > MAX_VIEWLESS_BYTES => {
                return Err(invalid(format!(
                    "{count} elements without a buffer view (over {} MiB of zeros)",
                    MAX_VIEWLESS_BYTES >> 20
                )));
            }
            None => vec![0; (count * elem) as usize],
        };
        if let Some(sparse) = &acc.sparse {
            let n = sparse.count.0;
            if n > count {
                return Err(invalid(format!("{n} sparse values for {count} elements")));
            }
            let Checked::Valid(json::accessor::IndexComponentType(ic)) =
                sparse.indices.component_type
            else {
                return Err(invalid("unknown sparse index componentType".into()));
            };
            if !matches!(
                ic,
                ComponentType::U8 | ComponentType::U16 | ComponentType::U32
            ) {
                return Err(invalid(format!("sparse index componentType {ic:?}")));
            }
            let sparse_from = || format!("accessor {index} (sparse)");
            let (idata, _) = self.view(sparse.indices.buffer_view.value(), &sparse_from)?;
            let (vdata, _) = self.view(sparse.values.buffer_view.value(), &sparse_from)?;
            let ioff = sparse.indices.byte_offset.0;
            let voff = sparse.values.byte_offset.0;
            let ineeded = ioff.saturating_add(n.saturating_mul(ic.size() as u64));
            let vneeded = voff.saturating_add(n.saturating_mul(elem));
            if ineeded > idata.len() as u64 {
                return Err(SceneError::BufferTooShort {
                    what: format!("accessor {index} sparse indices"),
                    needed: ineeded,
                    available: idata.len() as u64,
                });
            }
            if vneeded > vdata.len() as u64 {
                return Err(SceneError::BufferTooShort {
                    what: format!("accessor {index} sparse values"),
                    needed: vneeded,
                    available: vdata.len() as u64,
                });
            }
            let (idata, vdata, elem) = (
                &idata[ioff as usize..],
                &vdata[voff as usize..],
                elem as usize,
            );
            for k in 0..n as usize {
                let target = read_uint(idata, ic, k) as u64;
                if target >= count {
                    return Err(invalid(format!(
                        "sparse index {target} is out of range for {count} elements"
                    )));
                }
                let t = target as usize * elem;
                bytes[t..t + elem].copy_from_slice(&vdata[k * elem..(k + 1) * elem]);
            }
        }
        Ok(Dense {
            bytes,
            component,
            normalized: acc.normalized,
        })
    }

    /// Float vectors of `N` components; integer components are accepted only when
    /// `allow_normalized` and the accessor is normalized.
    fn vectors<const N: usize>(
        &self,
        index: usize,
        allow_normalized: bool,
        from: &dyn Fn() -> String,
    ) -> Result<Vec<[f32; N]>, SceneError> {
        let ty = match N {
            2 => Type::Vec2,
            3 => Type::Vec3,
            _ => Type::Vec4,
        };
        let d = self.dense(index, ty, from)?;
        let c = d.component;
        let scalar: fn(&[u8], usize) -> f32 = match (c, d.normalized && allow_normalized) {
            (ComponentType::F32, _) => {
                |b, i| f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
            }
            (ComponentType::U8, true) => |b, i| b[i] as f32 / 255.0,
            (ComponentType::U16, true) => {
                |b, i| u16::from_le_bytes([b[2 * i], b[2 * i + 1]]) as f32 / 65535.0
            }
            (ComponentType::I8, true) => |b, i| (b[i] as i8 as f32 / 127.0).max(-1.0),
            (ComponentType::I16, true) => {
                |b, i| (i16::from_le_bytes([b[2 * i], b[2 * i + 1]]) as f32 / 32767.0).max(-1.0)
            }
            _ => {
                return Err(SceneError::InvalidAccessor {
                    accessor: index,
                    reason: format!("componentType {c:?} is not supported here"),
                });
            }
        };
        let count = d.bytes.len() / (c.size() * N);
        Ok((0..count)
            .map(|v| std::array::from_fn(|k| scalar(&d.bytes, v * N + k)))
            .collect())
    }

    fn indices(&self, index: usize, from: &dyn Fn() -> String) -> Result<Vec<u32>, SceneError> {
        let d = self.dense(index, Type::Scalar, from)?;
        let c = d.component;
        if !matches!(
            c,
            ComponentType::U8 | ComponentType::U16 | ComponentType::U32
        ) {
            return Err(SceneError::InvalidAccessor {
                accessor: index,
                reason: format!("index componentType {c:?} is not an unsigned integer"),
            });
        }
        Ok((0..d.bytes.len() / c.size())
            .map(|i| read_uint(&d.bytes, c, i))
            .collect())
    }

    /// Encoded image bytes and a media type hint.
    fn image_bytes(
        &self,
        index: usize,
        image: &json::Image,
    ) -> Result<(Cow<'_, [u8]>, Option<String>), SceneError> {
        let fail = |reason: String| SceneError::Image { index, reason };
        match (&image.uri, image.buffer_view) {
            (Some(uri), _) if uri.starts_with("data:") => {
                let (bytes, mime) =
                    decode_data_uri(uri).map_err(|reason| SceneError::InvalidDataUri {
                        what: format!("image {index}"),
                        reason,
                    })?;
                Ok((Cow::Owned(bytes), Some(mime)))
            }
            (Some(uri), _) => {
                let path =
                    resolve_uri(uri, self.base_dir).map_err(|e| fail(format!("{uri}: {e}")))?;
                let bytes = std::fs::read(&path)
                    .map_err(|e| fail(format!("cannot read {}: {e}", path.display())))?;
                Ok((Cow::Owned(bytes), None))
            }
            (None, Some(view)) => {
                let (bytes, _) = self.view(view.value(), &|| format!("image {index}"))?;
                Ok((
                    Cow::Borrowed(bytes),
                    image.mime_type.as_ref().map(|m| m.0.clone()),
                ))
            }
            (None, None) => Err(fail("it has neither a uri nor a bufferView".into())),
        }
    }

    fn decode_image(
        &self,
        index: usize,
        from: &dyn Fn() -> String,
    ) -> Result<TextureData, SceneError> {
        let json_image = self
            .root
            .images
            .get(index)
            .ok_or_else(|| missing(from(), "image", index))?;
        let fail = |reason: String| SceneError::Image { index, reason };
        let (bytes, mime) = self.image_bytes(index, json_image)?;
        let mut reader = image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
            .with_guessed_format()
            .map_err(|e| fail(e.to_string()))?;
        if reader.format().is_none() {
            match mime.as_deref() {
                Some("image/png") => reader.set_format(image::ImageFormat::Png),
                Some("image/jpeg") => reader.set_format(image::ImageFormat::Jpeg),
                _ => {
                    return Err(fail(
                        "unrecognised image format (PNG and JPEG are supported)".into(),
                    ));
                }
            }
        }
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_IMAGE_SIZE);
        limits.max_image_height = Some(MAX_IMAGE_SIZE);
        // A 16384 x 16384 16-bit RGBA image decodes to 2 GiB before it becomes RGBA8.
        limits.max_alloc = Some(MAX_IMAGE_SIZE as u64 * MAX_IMAGE_SIZE as u64 * 8);
        reader.limits(limits);
        use image::ImageDecoder;
        let decoder = reader.into_decoder().map_err(|e| fail(e.to_string()))?;
        // A header can declare any size; the pixels must come from the data that follows,
        // and neither deflate nor baseline JPEG expands more than ~1032:1, so a larger
        // claim is a truncated or forged file: refused before its buffer is allocated.
        let (w, h) = decoder.dimensions();
        let pixels = w as u64 * h as u64;
        let decoded = pixels * (decoder.color_type().bytes_per_pixel() as u64).max(4);
        let possible = bytes.len() as u64 * MAX_IMAGE_EXPANSION + (1 << 20);
        if decoded > possible {
            return Err(fail(format!(
                "the header declares {w} x {h} pixels ({} MiB decoded), more than its {} bytes \
                 of data can hold",
                decoded >> 20,
                bytes.len()
            )));
        }
        // `into_rgba8` moves an RGBA8 image's pixels instead of copying them.
        let rgba = image::DynamicImage::from_decoder(decoder)
            .map_err(|e| fail(e.to_string()))?
            .into_rgba8();
        let name = json_image
            .name
            .clone()
            .or_else(|| json_image.uri.clone().filter(|u| !u.starts_with("data:")))
            .unwrap_or_else(|| format!("image{index}"));
        Ok(TextureData {
            name,
            width: rgba.width(),
            height: rgba.height(),
            rgba8: rgba.into_raw(),
        })
    }
}

fn read_uint(b: &[u8], c: ComponentType, i: usize) -> u32 {
    match c {
        ComponentType::U8 | ComponentType::I8 => b[i] as u32,
        ComponentType::U16 | ComponentType::I16 => {
            u16::from_le_bytes([b[2 * i], b[2 * i + 1]]) as u32
        }
        ComponentType::U32 | ComponentType::F32 => {
            u32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
        }
    }
}

/// Whether a glTF `extras` object holds `key: true`.
fn extras_flag(extras: Option<&serde_json::value::RawValue>, key: &str) -> bool {
    extras
        .and_then(|e| serde_json::from_str::<serde_json::Value>(e.get()).ok())
        .and_then(|v| v.get(key)?.as_bool())
        .unwrap_or(false)
}

/// `lamplight_shadows` in extras: `true` (the default resolution), a resolution, or
/// `false`/absent (`None`); anything else is `Err` with the value, for a warning.
fn shadow_extras(extras: Option<&serde_json::value::RawValue>) -> Option<Result<u32, String>> {
    let v = extras
        .and_then(|e| serde_json::from_str::<serde_json::Value>(e.get()).ok())?
        .get("lamplight_shadows")?
        .clone();
    match &v {
        serde_json::Value::Bool(false) => None,
        serde_json::Value::Bool(true) => Some(Ok(crate::scene::DEFAULT_SHADOW_RESOLUTION)),
        serde_json::Value::Number(n) => match n.as_u64() {
            Some(r @ 16..=16384) => Some(Ok(r as u32)),
            _ => Some(Err(v.to_string())),
        },
        _ => Some(Err(v.to_string())),
    }
}

/// `lamplight_exposure` in a camera's (or its node's) extras: an EV100 number or
/// `"auto"`; absent is `None`, anything else `Err` with the value, for a warning.
fn exposure_extras(
    extras: Option<&serde_json::value::RawValue>,
) -> Option<Result<crate::frame::Exposure, String>> {
    let v = extras
        .and_then(|e| serde_json::from_str::<serde_json::Value>(e.get()).ok())?
        .get("lamplight_exposure")?
        .clone();
    match &v {
        serde_json::Value::String(s) if s == "auto" => Some(Ok(crate::frame::Exposure::AUTO)),
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(ev) if ev.is_finite() && ev.abs() < 64.0 => {
                Some(Ok(crate::frame::Exposure::Ev100(ev as f32)))
            }
            _ => Some(Err(v.to_string())),
        },
        _ => Some(Err(v.to_string())),
    }
}

fn mode_name(mode: &Checked<json::mesh::Mode>) -> String {
    use json::mesh::Mode::*;
    match mode {
        Checked::Valid(Points) => "POINTS",
        Checked::Valid(Lines) => "LINES",
        Checked::Valid(LineLoop) => "LINE_LOOP",
        Checked::Valid(LineStrip) => "LINE_STRIP",
        Checked::Valid(Triangles) => "TRIANGLES",
        Checked::Valid(TriangleStrip) => "TRIANGLE_STRIP",
        Checked::Valid(TriangleFan) => "TRIANGLE_FAN",
        Checked::Invalid => "(unknown)",
    }
    .to_owned()
}

/// A node's local matrix, or `None` if it is not finite.
fn local_matrix(node: &json::Node) -> Option<Mat4> {
    let m = match node.matrix {
        Some(m) => Mat4::from_cols_array(&m),
        None => {
            let t = Vec3::from(node.translation.unwrap_or([0.0; 3]));
            let s = Vec3::from(node.scale.unwrap_or([1.0; 3]));
            let q = Vec4::from(node.rotation.map_or([0.0, 0.0, 0.0, 1.0], |r| r.0));
            if !q.is_finite() {
                return None;
            }
            let q = q.try_normalize().map_or(Quat::IDENTITY, Quat::from_vec4);
            Mat4::from_scale_rotation_translation(s, q, t)
        }
    };
    m.is_finite().then_some(m)
}

/// A `TANGENT` accessor checked: finite, a non-zero direction (normalised here) and
/// `w` of +-1 (within 1e-3; snapped).
fn validate_tangents(accessor: usize, t: Vec<[f32; 4]>) -> Result<Vec<[f32; 4]>, SceneError> {
    t.into_iter()
        .enumerate()
        .map(|(v, [x, y, z, w])| {
            let bad = |why: &str| SceneError::InvalidAccessor {
                accessor,
                reason: format!("TANGENT of vertex {v} {why}"),
            };
            if ![x, y, z, w].iter().all(|c| c.is_finite()) {
                return Err(bad("is not finite"));
            }
            let d = Vec3::new(x, y, z)
                .try_normalize()
                .ok_or_else(|| bad("has a zero direction"))?;
            if (w.abs() - 1.0).abs() > 1e-3 {
                return Err(bad(&format!("has w = {w}, not +1 or -1")));
            }
            Ok([d.x, d.y, d.z, w.signum()])
        })
        .collect()
}

/// MikkTSpace tangents for `mesh` in the UV space its normal map is sampled in (the
/// map's UV set through its `KHR_texture_transform`). glTF's V runs down the image
/// while MikkTSpace expects it up, so V is negated on the way in: with the tangent
/// along +U, `w = +1` then makes `B = cross(N, T) * w` point up the image, the
/// normal map's +Y. Vertices MikkTSpace leaves without a tangent (degenerate UVs or
/// triangles, unreferenced vertices) get a unit vector perpendicular to their
/// normal, `w = 1`.
fn generate_tangents(mesh: &MeshData, normal_map: &TextureRef) -> Vec<[f32; 4]> {
    struct Geo<'a> {
        mesh: &'a MeshData,
        uv: Vec<glam::Vec2>,
        out: Vec<Option<[f32; 4]>>,
    }
    impl Geo<'_> {
        fn vertex(&self, face: usize, vert: usize) -> usize {
            self.mesh.indices[face * 3 + vert] as usize
        }
    }
    impl bevy_mikktspace::Geometry for Geo<'_> {
        fn num_faces(&self) -> usize {
            self.mesh.indices.len() / 3
        }
        fn num_vertices_of_face(&self, _face: usize) -> usize {
            3
        }
        fn position(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.positions[self.vertex(face, vert)]
        }
        fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.normals[self.vertex(face, vert)]
        }
        fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
            let uv = self.uv[self.vertex(face, vert)];
            [uv.x, -uv.y]
        }
        fn set_tangent(
            &mut self,
            tangent_space: Option<bevy_mikktspace::TangentSpace>,
            face: usize,
            vert: usize,
        ) {
            let v = self.vertex(face, vert);
            if let Some(t) = tangent_space.map(|t| t.tangent_encoded())
                && t.iter().all(|c| c.is_finite())
                && Vec3::new(t[0], t[1], t[2]).length_squared() > 0.5
            {
                self.out[v] = Some(t);
            }
        }
    }
    let uvs = match normal_map.tex_coord {
        1 => mesh.uv1.as_deref().unwrap_or(&mesh.uvs),
        _ => &mesh.uvs,
    };
    let m = normal_map.transform.matrix();
    let mut geo = Geo {
        mesh,
        uv: uvs
            .iter()
            .map(|&uv| (m * glam::Vec2::from(uv).extend(1.0)).truncate())
            .collect(),
        out: vec![None; mesh.positions.len()],
    };
    // The error type has no values.
    let _ = bevy_mikktspace::generate_tangents(&mut geo);
    geo.out
        .iter()
        .zip(&mesh.normals)
        .map(|(t, n)| {
            t.unwrap_or_else(|| {
                let n = Vec3::from(*n).try_normalize().unwrap_or(Vec3::Y);
                n.any_orthonormal_vector().extend(1.0).to_array()
            })
        })
        .collect()
}

/// A glTF sampler as lamplight's; undefined filters are trilinear, and an unknown
/// enum value reads as its default.
fn sampler(s: &json::texture::Sampler) -> Sampler {
    use json::texture::{MagFilter, MinFilter, WrappingMode};
    let wrap = |w: &Checked<WrappingMode>| match w {
        Checked::Valid(WrappingMode::ClampToEdge) => Wrap::ClampToEdge,
        Checked::Valid(WrappingMode::MirroredRepeat) => Wrap::MirroredRepeat,
        _ => Wrap::Repeat,
    };
    let mut out = Sampler {
        wrap_u: wrap(&s.wrap_s),
        wrap_v: wrap(&s.wrap_t),
        ..Sampler::default()
    };
    if let Some(Checked::Valid(MagFilter::Nearest)) = s.mag_filter {
        out.mag_filter = Filter::Nearest;
    }
    let (n, l) = (Filter::Nearest, Filter::Linear);
    let (min, mip) = match s.min_filter {
        Some(Checked::Valid(MinFilter::Nearest)) => (n, None),
        Some(Checked::Valid(MinFilter::Linear)) => (l, None),
        Some(Checked::Valid(MinFilter::NearestMipmapNearest)) => (n, Some(n)),
        Some(Checked::Valid(MinFilter::LinearMipmapNearest)) => (l, Some(n)),
        Some(Checked::Valid(MinFilter::NearestMipmapLinear)) => (n, Some(l)),
        _ => (l, Some(l)),
    };
    out.min_filter = min;
    out.mipmaps = mip.is_some();
    out.mip_filter = mip.unwrap_or(Filter::Linear);
    out
}

/// Builds the scene from a parsed document.
struct Importer<'d, 'a> {
    doc: &'d Doc<'a>,
    scene: Scene,
    /// glTF image index to imported texture, so materials share textures.
    images: HashMap<usize, TextureId>,
}

impl Importer<'_, '_> {
    fn run(mut self) -> Result<Scene, SceneError> {
        let root = self.doc.root;
        // Required ones were checked before parsing; these are merely used.
        for (k, name) in root.extensions_used.iter().enumerate() {
            if !SUPPORTED_EXTENSIONS.contains(&name.as_str())
                && !root.extensions_used[..k].contains(name)
            {
                self.scene.warnings.push(format!(
                    "optional extension {name} is not implemented; ignored"
                ));
            }
        }
        let order = self.nodes()?;
        let needs_default = root
            .meshes
            .iter()
            .flat_map(|m| &m.primitives)
            .any(|p| p.material.is_none());
        let count = root.materials.len() + needs_default as usize;
        if count > Assets::MAX_MATERIALS {
            return Err(SceneError::TooManyMaterials {
                count,
                limit: Assets::MAX_MATERIALS,
            });
        }
        for i in 0..root.materials.len() {
            let material = self.material(i)?;
            self.scene.assets.add_material(material);
        }
        let default_material =
            needs_default.then(|| self.scene.assets.add_material(Material::default()));
        let mut meshes = Vec::with_capacity(root.meshes.len());
        for mi in 0..root.meshes.len() {
            meshes.push(self.mesh(mi, default_material)?);
        }
        for (si, gi) in order.into_iter().enumerate() {
            self.attach(si, gi, &meshes)?;
        }
        Ok(self.scene)
    }

    /// Fills `scene.nodes` depth-first from the active scene's roots; returns the glTF
    /// index of each entry.
    fn nodes(&mut self) -> Result<Vec<usize>, SceneError> {
        let root = self.doc.root;
        let n = root.nodes.len();
        let roots: Vec<usize> = if root.scenes.is_empty() {
            let mut is_child = vec![false; n];
            for c in root
                .nodes
                .iter()
                .filter_map(|node| node.children.as_ref())
                .flatten()
            {
                if let Some(flag) = is_child.get_mut(c.value()) {
                    *flag = true;
                }
            }
            (0..n).filter(|&i| !is_child[i]).collect()
        } else {
            let si = root.scene.map_or(0, |s| s.value());
            let scene = root
                .scenes
                .get(si)
                .ok_or_else(|| missing("the document's `scene`", "scene", si))?;
            scene.nodes.iter().map(|r| r.value()).collect()
        };
        let mut visited = vec![false; n];
        let mut order = Vec::new();
        // (glTF node, parent's index in scene.nodes, parent's glTF index)
        let mut stack: Vec<(usize, Option<usize>, Option<usize>)> =
            roots.into_iter().rev().map(|i| (i, None, None)).collect();
        while let Some((gi, parent, referrer)) = stack.pop() {
            let node = root.nodes.get(gi).ok_or_else(|| {
                let from = referrer.map_or("the scene".to_owned(), |r| format!("node {r}"));
                missing(from, "node", gi)
            })?;
            if visited[gi] {
                self.scene.warnings.push(format!("node {gi} is reachable more than once (the hierarchy must be a tree); later references are ignored"));
                continue;
            }
            visited[gi] = true;
            let local = local_matrix(node).ok_or(SceneError::NonFiniteTransform { node: gi })?;
            let world = parent.map_or(local, |p| self.scene.nodes[p].world * local);
            if !world.is_finite() {
                return Err(SceneError::NonFiniteTransform { node: gi });
            }
            let si = self.scene.nodes.len();
            self.scene.nodes.push(SceneNode {
                name: node.name.clone().unwrap_or_else(|| format!("node{gi}")),
                parent,
                local,
                world,
            });
            order.push(gi);
            for c in node.children.iter().flatten().rev() {
                stack.push((c.value(), Some(si), Some(gi)));
            }
        }
        Ok(order)
    }

    fn material(&mut self, i: usize) -> Result<Material, SceneError> {
        let doc = self.doc;
        let m = &doc.root.materials[i];
        let pbr = &m.pbr_metallic_roughness;
        let at = format!("/materials/{i}");
        // Each slot's JSON path (for its KHR_texture_transform), image and UV set.
        let slots = [
            (
                "pbrMetallicRoughness/baseColorTexture",
                pbr.base_color_texture
                    .as_ref()
                    .map(|t| (t.index.value(), t.tex_coord)),
            ),
            (
                "pbrMetallicRoughness/metallicRoughnessTexture",
                pbr.metallic_roughness_texture
                    .as_ref()
                    .map(|t| (t.index.value(), t.tex_coord)),
            ),
            (
                "normalTexture",
                m.normal_texture
                    .as_ref()
                    .map(|t| (t.index.value(), t.tex_coord)),
            ),
            (
                "occlusionTexture",
                m.occlusion_texture
                    .as_ref()
                    .map(|t| (t.index.value(), t.tex_coord)),
            ),
            (
                "emissiveTexture",
                m.emissive_texture
                    .as_ref()
                    .map(|t| (t.index.value(), t.tex_coord)),
            ),
        ];
        let mut refs = [None; 5];
        for (r, (path, slot)) in refs.iter_mut().zip(slots) {
            if let Some((index, tex_coord)) = slot {
                *r = Some(self.texture_ref(i, &format!("{at}/{path}"), index, tex_coord)?);
            }
        }
        let [
            base_color_texture,
            metallic_roughness_texture,
            normal_texture,
            occlusion_texture,
            emissive_texture,
        ] = refs;
        let raw = self.doc.raw;
        let strength = raw
            .pointer(&format!(
                "{at}/extensions/KHR_materials_emissive_strength/emissiveStrength"
            ))
            .and_then(|v| v.as_f64())
            .filter(|s| *s >= 0.0)
            .unwrap_or(1.0) as f32;
        let unlit = raw
            .pointer(&format!("{at}/extensions/KHR_materials_unlit"))
            .is_some_and(|v| v.is_object());
        let alpha_mode = match m.alpha_mode {
            Checked::Valid(json::material::AlphaMode::Opaque) => AlphaMode::Opaque,
            Checked::Valid(json::material::AlphaMode::Mask) => AlphaMode::Mask {
                cutoff: m.alpha_cutoff.map_or(0.5, |c| c.0.max(0.0)),
            },
            Checked::Valid(json::material::AlphaMode::Blend) => AlphaMode::Blend,
            Checked::Invalid => {
                self.scene
                    .warnings
                    .push(format!("material {i}: unknown alphaMode; drawn OPAQUE"));
                AlphaMode::Opaque
            }
        };
        Ok(Material {
            name: m.name.clone().unwrap_or_else(|| format!("material{i}")),
            base_color: pbr.base_color_factor.0,
            base_color_texture,
            metallic: pbr.metallic_factor.0.clamp(0.0, 1.0),
            roughness: pbr.roughness_factor.0.clamp(0.0, 1.0),
            metallic_roughness_texture,
            normal_texture,
            normal_scale: m.normal_texture.as_ref().map_or(1.0, |t| t.scale),
            occlusion_texture,
            occlusion_strength: m
                .occlusion_texture
                .as_ref()
                .map_or(1.0, |t| t.strength.0.clamp(0.0, 1.0)),
            emissive: m.emissive_factor.0.map(|c| c * strength),
            emissive_texture,
            alpha_mode,
            double_sided: m.double_sided,
            unlit,
        })
    }

    /// One textureInfo (at JSON `pointer`) of material `material`: its texture, UV set,
    /// `KHR_texture_transform` and sampler. A UV set other than 0 or 1 falls back to
    /// `TEXCOORD_0` with a warning.
    fn texture_ref(
        &mut self,
        material: usize,
        pointer: &str,
        index: usize,
        tex_coord: u32,
    ) -> Result<TextureRef, SceneError> {
        let slot = pointer.rsplit('/').next().unwrap_or(pointer);
        let mut transform = UvTransform::default();
        let mut tex_coord = tex_coord;
        if let Some(ext) = self
            .doc
            .raw
            .pointer(&format!("{pointer}/extensions/KHR_texture_transform"))
        {
            let bad = |what: &str| {
                SceneError::Parse(format!(
                    "material {material} {slot}: KHR_texture_transform {what}"
                ))
            };
            let pair = |key: &str, default: [f32; 2]| match ext.get(key) {
                None => Ok(default),
                Some(v) => match v.as_array().map(|a| a.as_slice()) {
                    Some([x, y]) => match (x.as_f64(), y.as_f64()) {
                        (Some(x), Some(y)) => Ok([x as f32, y as f32]),
                        _ => Err(bad(&format!("{key} is not two numbers"))),
                    },
                    _ => Err(bad(&format!("{key} is not two numbers"))),
                },
            };
            transform.offset = pair("offset", [0.0; 2])?;
            transform.scale = pair("scale", [1.0; 2])?;
            transform.rotation = match ext.get("rotation") {
                None => 0.0,
                Some(v) => v.as_f64().ok_or_else(|| bad("rotation is not a number"))? as f32,
            };
            if let Some(v) = ext.get("texCoord") {
                tex_coord = v
                    .as_u64()
                    .and_then(|t| u32::try_from(t).ok())
                    .ok_or_else(|| bad("texCoord is not an unsigned integer"))?;
            }
            if !transform.matrix().is_finite() {
                return Err(bad("is not finite"));
            }
        }
        if tex_coord > 1 {
            self.scene.warnings.push(format!(
                "material {material} {slot}: TEXCOORD_{tex_coord} is not supported \
                 (only TEXCOORD_0 and TEXCOORD_1); using TEXCOORD_0 instead"
            ));
            tex_coord = 0;
        }
        let texture = self
            .doc
            .root
            .textures
            .get(index)
            .ok_or_else(|| missing(format!("material {material}"), "texture", index))?;
        let sampler =
            match texture.sampler {
                None => Sampler::default(),
                Some(s) => {
                    let s =
                        self.doc.root.samplers.get(s.value()).ok_or_else(|| {
                            missing(format!("texture {index}"), "sampler", s.value())
                        })?;
                    sampler(s)
                }
            };
        Ok(TextureRef {
            texture: self.texture(index, material)?,
            tex_coord,
            transform,
            sampler,
        })
    }

    fn texture(&mut self, index: usize, material: usize) -> Result<TextureId, SceneError> {
        let texture = self
            .doc
            .root
            .textures
            .get(index)
            .ok_or_else(|| missing(format!("material {material}"), "texture", index))?;
        let image = texture.source.value();
        if let Some(&id) = self.images.get(&image) {
            return Ok(id);
        }
        if let Some(uri) = self.doc.root.images.get(image).and_then(|i| i.uri.as_ref())
            && !uri.starts_with("data:")
            && escapes_base(uri)
        {
            self.scene.warnings.push(format!(
                "image {image} ({uri}) lies outside the scene file's folder; loaded anyway"
            ));
        }
        let data = self
            .doc
            .decode_image(image, &|| format!("texture {index}"))?;
        let id = self.scene.assets.add_texture(data);
        self.images.insert(image, id);
        Ok(id)
    }

    /// Imports every primitive of mesh `mi`, returning its meshes and materials.
    fn mesh(
        &mut self,
        mi: usize,
        default_material: Option<MaterialId>,
    ) -> Result<Vec<(MeshId, MaterialId)>, SceneError> {
        let doc = self.doc;
        let mesh = &doc.root.meshes[mi];
        let mut out = Vec::with_capacity(mesh.primitives.len());
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            if prim.mode != Checked::Valid(json::mesh::Mode::Triangles) {
                return Err(SceneError::UnsupportedPrimitiveMode {
                    mesh: mi,
                    primitive: pi,
                    mode: mode_name(&prim.mode),
                });
            }
            let from = || format!("mesh {mi} primitive {pi}");
            let attr = |s: json::mesh::Semantic| {
                prim.attributes.get(&Checked::Valid(s)).map(|a| a.value())
            };
            let pos_acc =
                attr(json::mesh::Semantic::Positions).ok_or(SceneError::MissingPositions {
                    mesh: mi,
                    primitive: pi,
                })?;
            let positions = doc.vectors::<3>(pos_acc, false, &from)?;
            if let Some(vertex) = positions
                .iter()
                .position(|p| !p.iter().all(|c| c.is_finite()))
            {
                return Err(SceneError::NonFinitePosition {
                    mesh: mi,
                    primitive: pi,
                    vertex,
                });
            }
            let vertex_count = positions.len();
            let same_count = |accessor: usize, len: usize| {
                if len == vertex_count {
                    Ok(())
                } else {
                    Err(SceneError::InvalidAccessor {
                        accessor,
                        reason: format!("{len} elements, but POSITION has {vertex_count}"),
                    })
                }
            };
            let normals = match attr(json::mesh::Semantic::Normals) {
                Some(a) => {
                    let n = doc.vectors::<3>(a, false, &from)?;
                    same_count(a, n.len())?;
                    Some(n)
                }
                None => None,
            };
            let uvs = match attr(json::mesh::Semantic::TexCoords(0)) {
                Some(a) => {
                    let uv = doc.vectors::<2>(a, true, &from)?;
                    same_count(a, uv.len())?;
                    Some(uv)
                }
                None => None,
            };
            let uv1 = match attr(json::mesh::Semantic::TexCoords(1)) {
                Some(a) => {
                    let uv = doc.vectors::<2>(a, true, &from)?;
                    same_count(a, uv.len())?;
                    if let Some(vertex) = uv.iter().position(|t| !t.iter().all(|c| c.is_finite())) {
                        return Err(SceneError::InvalidAccessor {
                            accessor: a,
                            reason: format!("TEXCOORD_1 of vertex {vertex} is not finite"),
                        });
                    }
                    Some(uv)
                }
                None => None,
            };
            let indices = match prim.indices {
                Some(a) => {
                    let a = a.value();
                    let indices = doc.indices(a, &from)?;
                    if indices.len() % 3 != 0 {
                        return Err(SceneError::InvalidAccessor {
                            accessor: a,
                            reason: format!(
                                "{} indices do not make whole triangles",
                                indices.len()
                            ),
                        });
                    }
                    if let Some(&index) = indices.iter().find(|&&i| i as usize >= vertex_count) {
                        return Err(SceneError::IndexOutOfRange {
                            mesh: mi,
                            primitive: pi,
                            index,
                            vertex_count,
                        });
                    }
                    indices
                }
                None => {
                    if vertex_count % 3 != 0 || vertex_count > u32::MAX as usize {
                        return Err(SceneError::InvalidAccessor {
                            accessor: pos_acc,
                            reason: format!(
                                "{vertex_count} unindexed vertices do not make whole triangles"
                            ),
                        });
                    }
                    (0..vertex_count as u32).collect()
                }
            };
            let material = match prim.material {
                Some(m) if m.value() < doc.root.materials.len() => MaterialId(m.value() as u32),
                Some(m) => return Err(missing(from(), "material", m.value())),
                None => default_material.unwrap_or(MaterialId(0)), // always Some when a primitive lacks one
            };
            let mut name = mesh.name.clone().unwrap_or_else(|| format!("mesh{mi}"));
            if mesh.primitives.len() > 1 {
                name = format!("{name}#{pi}");
            }
            let tangent_acc = attr(json::mesh::Semantic::Tangents);
            let mut data = MeshData::new(name, positions, normals, uvs, indices);
            data.uv1 = uv1;
            let mat = self.scene.assets.materials.get(material.0 as usize);
            if mat.is_some_and(|m| m.textures().any(|(t, _)| t.tex_coord == 1))
                && data.uv1.is_none()
            {
                return Err(SceneError::MissingTexCoord {
                    mesh: mi,
                    primitive: pi,
                    material: material.0 as usize,
                    set: 1,
                });
            }
            if let Some(normal_map) = mat.and_then(|m| m.normal_texture) {
                data.tangents = Some(match tangent_acc {
                    Some(a) => {
                        let t = doc.vectors::<4>(a, false, &from)?;
                        same_count(a, t.len())?;
                        validate_tangents(a, t)?
                    }
                    None => generate_tangents(&data, &normal_map),
                });
            }
            // Levels of detail at load: the G-buffer draws the one a view needs.
            data.lods = super::lod::generate(&data);
            out.push((self.scene.assets.add_mesh(data), material));
        }
        Ok(out)
    }

    /// Adds the instances, light and camera of scene node `si` (glTF node `gi`).
    fn attach(
        &mut self,
        si: usize,
        gi: usize,
        meshes: &[Vec<(MeshId, MaterialId)>],
    ) -> Result<(), SceneError> {
        let root = self.doc.root;
        let node = &root.nodes[gi];
        let (name, world) = (
            self.scene.nodes[si].name.clone(),
            self.scene.nodes[si].world,
        );
        let probe_extras = node
            .extras
            .as_ref()
            .and_then(|e| serde_json::from_str::<serde_json::Value>(e.get()).ok())
            .and_then(|v| v.get("lamplight_probe").cloned());
        if let Some(v) = probe_extras {
            let position = world.w_axis.truncate();
            let probe_name = if name.is_empty() {
                format!("node {gi}")
            } else {
                name.clone()
            };
            match crate::probes::ReflectionProbe::from_extras(&probe_name, position, &v) {
                Ok(p) => self.scene.probes.push(p),
                Err(e) => self
                    .scene
                    .warnings
                    .push(format!("node {gi}: {e}; the probe is left out")),
            }
        }
        if let Some(m) = node.mesh {
            let prims = meshes
                .get(m.value())
                .ok_or_else(|| missing(format!("node {gi}"), "mesh", m.value()))?;
            let is_static = extras_flag(node.extras.as_deref(), "lamplight_static");
            for &(mesh, material) in prims {
                if is_static {
                    self.scene.static_instances.push(self.scene.instances.len());
                }
                self.scene.instances.push(SceneInstance {
                    name: name.clone(),
                    mesh,
                    material,
                    world,
                });
            }
        }
        if let Some(c) = node.camera {
            let camera = root
                .cameras
                .get(c.value())
                .ok_or_else(|| missing(format!("node {gi}"), "camera", c.value()))?;
            let cam_name = camera.name.clone().unwrap_or_else(|| name.clone());
            match (&camera.type_, &camera.perspective) {
                (Checked::Valid(json::camera::Type::Perspective), Some(p)) if p.yfov > 0.0 && p.yfov.is_finite() && p.znear > 0.0 && p.znear.is_finite() => {
                    let aspect = p.aspect_ratio.filter(|a| *a > 0.0 && a.is_finite());
                    // The camera's extras first, then its node's.
                    let exposure = match exposure_extras(camera.extras.as_deref()).or_else(|| exposure_extras(node.extras.as_deref())) {
                        Some(Ok(e)) => Some(e),
                        Some(Err(v)) => {
                            self.scene.warnings.push(format!("camera {} ({cam_name}): `lamplight_exposure` is {v}, not an EV100 number or \"auto\"; auto exposure", c.value()));
                            None
                        }
                        None => None,
                    };
                    self.scene.cameras.push(SceneCamera { name: cam_name, world, yfov: p.yfov, znear: p.znear, aspect, exposure });
                }
                (Checked::Valid(json::camera::Type::Orthographic), _) => {
                    self.scene.warnings.push(format!("camera {} ({cam_name}) on node {gi} is orthographic, which is not supported; skipped", c.value()));
                }
                _ => self.scene.warnings.push(format!("camera {} ({cam_name}) on node {gi} has no valid perspective projection; skipped", c.value())),
            }
        }
        if let Some(l) = node
            .extensions
            .as_ref()
            .and_then(|e| e.khr_lights_punctual.as_ref())
        {
            let index = l.light.value();
            let light = root
                .get(l.light)
                .ok_or_else(|| missing(format!("node {gi}"), "light", index))?;
            let light_name = light.name.clone().unwrap_or_else(|| name.clone());
            let (color, intensity) = (Vec3::from(light.color), light.intensity);
            let range = match light.range {
                Some(r) if r > 0.0 && r.is_finite() => r,
                Some(r) => {
                    self.scene.warnings.push(format!(
                        "light {index} has invalid range {r}; using the default"
                    ));
                    default_range(intensity)
                }
                None => default_range(intensity),
            };
            // lamplight reads an emitter radius for soft shadows from the light's extras.
            let radius = light
                .extras
                .as_ref()
                .and_then(|e| serde_json::from_str::<serde_json::Value>(e.get()).ok())
                .and_then(|v| v.get("radius")?.as_f64())
                .map(|r| r as f32)
                .filter(|r| r.is_finite() && *r >= 0.0)
                .unwrap_or(0.0);
            use json::extensions::scene::khr_lights_punctual::Type as T;
            let kind = match light.type_ {
                Checked::Valid(T::Point) => Some(LightKind::Point {
                    color,
                    intensity,
                    range,
                    radius,
                }),
                Checked::Valid(T::Spot) => {
                    let (inner_angle, outer_angle) = light
                        .spot
                        .as_ref()
                        .map_or((0.0, std::f32::consts::FRAC_PI_4), |s| {
                            (s.inner_cone_angle, s.outer_cone_angle)
                        });
                    Some(LightKind::Spot {
                        color,
                        intensity,
                        range,
                        inner_angle,
                        outer_angle,
                        radius,
                    })
                }
                Checked::Valid(T::Directional) => Some(LightKind::Directional {
                    color,
                    illuminance: intensity,
                }),
                Checked::Invalid => None,
            };
            let baked = extras_flag(light.extras.as_deref(), "lamplight_baked")
                || extras_flag(node.extras.as_deref(), "lamplight_baked");
            if baked && kind.is_some() {
                self.scene.baked_lights.push(self.scene.lights.len());
            }
            let shadows = shadow_extras(light.extras.as_deref())
                .or_else(|| shadow_extras(node.extras.as_deref()));
            match shadows {
                Some(Ok(res)) if kind.is_some() => {
                    self.scene
                        .shadow_lights
                        .push((self.scene.lights.len(), res));
                }
                Some(Err(v)) => self.scene.warnings.push(format!(
                    "light {index} ({light_name}): `lamplight_shadows` is {v}, not true, \
                     false or a resolution from 16 to 16384; no shadows"
                )),
                _ => {}
            }
            match kind {
                Some(kind) => self.scene.lights.push(SceneLight {
                    name: light_name,
                    kind,
                    world,
                }),
                None => self.scene.warnings.push(format!(
                    "light {index} ({light_name}) has an unknown type; skipped"
                )),
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_base64_decodes_with_and_without_padding() {
        assert_eq!(base64_decode("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64_decode("aGVsbG8").unwrap(), b"hello");
        assert_eq!(base64_decode("aGk=").unwrap(), b"hi");
        assert_eq!(base64_decode("").unwrap(), b"");
        assert!(base64_decode("a").is_err());
        assert!(base64_decode("a$==").is_err());
    }

    #[test]
    fn scene_percent_decode_keeps_stray_percent() {
        assert_eq!(percent_decode("a%20b%2"), "a b%2");
        assert_eq!(percent_decode("%zz"), "%zz");
    }

    #[test]
    fn scene_glb_split_rejects_bad_lengths() {
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(24u32.to_le_bytes());
        glb.extend(4u32.to_le_bytes());
        glb.extend(b"JSON{}  ");
        let (json, bin) = split_glb(&glb).unwrap();
        assert_eq!(json, b"{}  ");
        assert!(bin.is_none());
        for cut in 0..glb.len() {
            assert!(split_glb(&glb[..cut]).is_err(), "cut at {cut}");
        }
        let mut short = glb.clone();
        short[8..12].copy_from_slice(&3u32.to_le_bytes());
        assert!(split_glb(&short).is_err());
        let mut long_chunk = glb.clone();
        long_chunk[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(split_glb(&long_chunk).is_err());
    }
}
