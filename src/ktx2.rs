//! KTX2 cube maps (Khronos KTX 2.0) as environment input: a parser for the two formats
//! issue #19 names — `E5B9G9R9_UFLOAT_PACK32` (RGB9E5) and `R16G16B16A16_SFLOAT` — with
//! six square faces, with or without mips, no supercompression; and the writer behind
//! `lamplight env-to-ktx2`.
//!
//! The environment pipeline is built on an equirectangular map (SH9 projection, GPU
//! prefilter, the reference's lookups and importance sampling), so a cube's mip 0 is
//! resampled to a 4n×2n equirect ([`equirect_from_cube`]) and then prefiltered like any
//! `.hdr`: the file's own mips are checked but not used, since the prefilter must make
//! the GGX mips (roughness → mip) anyway and box-filtered mips are not those.
//!
//! Faces are in KTX2 order (+X, −X, +Y, −Y, +Z, −Z), rows top first, and a face texel
//! maps to a direction as the Vulkan spec's cube-map face selection does (s across,
//! t down): the layout wgpu samples cube textures with.

use glam::Vec3;

/// `VK_FORMAT_R16G16B16A16_SFLOAT`.
pub const VK_FORMAT_RGBA16F: u32 = 97;
/// `VK_FORMAT_E5B9G9R9_UFLOAT_PACK32`.
pub const VK_FORMAT_RGB9E5: u32 = 123;
/// The largest face accepted: its 4n×2n equirect is at most the equirect limit.
pub const MAX_FACE: u32 = crate::environment::MAX_WIDTH / 4;

const MAGIC: [u8; 12] = [
    0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A,
];
const HEADER_BYTES: usize = 80;
const LEVEL_ENTRY_BYTES: usize = 24;

/// A cube map's texel format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CubeFormat {
    Rgb9e5,
    Rgba16f,
}

impl CubeFormat {
    pub fn vk_format(self) -> u32 {
        match self {
            CubeFormat::Rgb9e5 => VK_FORMAT_RGB9E5,
            CubeFormat::Rgba16f => VK_FORMAT_RGBA16F,
        }
    }

    pub fn bytes_per_texel(self) -> usize {
        match self {
            CubeFormat::Rgb9e5 => 4,
            CubeFormat::Rgba16f => 8,
        }
    }

    /// `rgb9e5` or `rgba16f`.
    pub fn parse(s: &str) -> Option<CubeFormat> {
        match s {
            "rgb9e5" => Some(CubeFormat::Rgb9e5),
            "rgba16f" => Some(CubeFormat::Rgba16f),
            _ => None,
        }
    }
}

/// What is wrong with a KTX2 file.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Ktx2Error {
    #[error("not a KTX2 file (the first 12 bytes are not the KTX 20 identifier)")]
    BadMagic,
    #[error("truncated: its {what} needs {needed} bytes, the file has {len}")]
    Truncated { what: String, needed: u64, len: u64 },
    #[error(
        "vkFormat {0} is not supported (use {VK_FORMAT_RGB9E5} E5B9G9R9_UFLOAT_PACK32 or {VK_FORMAT_RGBA16F} R16G16B16A16_SFLOAT)"
    )]
    UnsupportedFormat(u32),
    #[error("supercompression scheme {0} is not supported (only none, 0)")]
    Supercompressed(u32),
    #[error("not a cube map: faceCount is {0}, a cube has 6")]
    NotCube(u32),
    #[error("cube faces must be square, these are {width}x{height}")]
    NotSquare { width: u32, height: u32 },
    #[error("faces of {0}x{0} are outside 1..={MAX_FACE}")]
    BadFaceSize(u32),
    #[error(
        "an array or 3D texture (layerCount {layers}, pixelDepth {depth}); a cube map has neither"
    )]
    NotPlainCube { layers: u32, depth: u32 },
    #[error("{0}")]
    BadHeader(String),
}

/// A cube map's mip 0, linear RGB, faces in KTX2 order.
#[derive(Clone, Debug, PartialEq)]
pub struct Cube {
    pub size: u32,
    pub faces: [Vec<[f32; 3]>; 6],
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Parses a KTX2 cube map: the header, the level index (every level must lie inside
/// the file and have its size), then mip 0 decoded with its alpha. Returns the cube and
/// the file's level count. Never panics; every problem is a [`Ktx2Error`].
pub fn parse_rgba(bytes: &[u8]) -> Result<(CubeRgba, u32, CubeFormat), Ktx2Error> {
    let len = bytes.len() as u64;
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        return Err(Ktx2Error::BadMagic);
    }
    if bytes.len() < HEADER_BYTES {
        return Err(Ktx2Error::Truncated {
            what: "header".into(),
            needed: HEADER_BYTES as u64,
            len,
        });
    }
    let vk_format = u32_at(bytes, 12);
    let type_size = u32_at(bytes, 16);
    let (width, height, depth) = (u32_at(bytes, 20), u32_at(bytes, 24), u32_at(bytes, 28));
    let (layers, faces, level_count) = (u32_at(bytes, 32), u32_at(bytes, 36), u32_at(bytes, 40));
    let scheme = u32_at(bytes, 44);
    let format = match vk_format {
        VK_FORMAT_RGB9E5 => CubeFormat::Rgb9e5,
        VK_FORMAT_RGBA16F => CubeFormat::Rgba16f,
        f => return Err(Ktx2Error::UnsupportedFormat(f)),
    };
    let expected_type_size = match format {
        CubeFormat::Rgb9e5 => 4,
        CubeFormat::Rgba16f => 2,
    };
    if type_size != expected_type_size {
        return Err(Ktx2Error::BadHeader(format!(
            "typeSize {type_size} does not match vkFormat {vk_format} (expected {expected_type_size})"
        )));
    }
    if scheme != 0 {
        return Err(Ktx2Error::Supercompressed(scheme));
    }
    if faces != 6 {
        return Err(Ktx2Error::NotCube(faces));
    }
    if layers > 1 || depth != 0 {
        return Err(Ktx2Error::NotPlainCube { layers, depth });
    }
    if width != height {
        return Err(Ktx2Error::NotSquare { width, height });
    }
    if width == 0 || width > MAX_FACE {
        return Err(Ktx2Error::BadFaceSize(width));
    }
    let max_levels = 32 - width.leading_zeros();
    if level_count > max_levels {
        return Err(Ktx2Error::BadHeader(format!(
            "levelCount {level_count} exceeds the {max_levels} mips of a {width}x{width} face"
        )));
    }
    let levels = level_count.max(1);
    let index_end = HEADER_BYTES + levels as usize * LEVEL_ENTRY_BYTES;
    if bytes.len() < index_end {
        return Err(Ktx2Error::Truncated {
            what: "level index".into(),
            needed: index_end as u64,
            len,
        });
    }
    let texel = format.bytes_per_texel() as u64;
    for level in 0..levels {
        let at = HEADER_BYTES + level as usize * LEVEL_ENTRY_BYTES;
        let (offset, length) = (u64_at(bytes, at), u64_at(bytes, at + 8));
        let side = (width >> level).max(1) as u64;
        let expected = side * side * 6 * texel;
        if length != expected {
            return Err(Ktx2Error::BadHeader(format!(
                "level {level} holds {length} bytes, six {side}x{side} faces need {expected}"
            )));
        }
        let end = offset.checked_add(length).unwrap_or(u64::MAX);
        if end > len {
            return Err(Ktx2Error::Truncated {
                what: format!("level {level}"),
                needed: end,
                len,
            });
        }
    }
    let offset = u64_at(bytes, HEADER_BYTES) as usize;
    let face_texels = (width * width) as usize;
    let data = &bytes[offset..offset + face_texels * 6 * texel as usize];
    let faces: [Vec<[f32; 4]>; 6] = std::array::from_fn(|f| {
        let face = &data[f * face_texels * texel as usize..(f + 1) * face_texels * texel as usize];
        face.chunks_exact(texel as usize)
            .map(|c| decode_texel(format, c))
            .collect()
    });
    Ok((CubeRgba { size: width, faces }, level_count, format))
}

/// Parses a KTX2 cube map (as [`parse`]) and returns its mip 0 as RGB.
pub fn parse(bytes: &[u8]) -> Result<(Cube, u32, CubeFormat), Ktx2Error> {
    let (c, levels, format) = parse_rgba(bytes)?;
    let faces = c
        .faces
        .map(|f| f.into_iter().map(|t| [t[0], t[1], t[2]]).collect());
    Ok((
        Cube {
            size: c.size,
            faces,
        },
        levels,
        format,
    ))
}

/// One texel of `format` as linear RGBA (RGB9E5 has alpha 1).
fn decode_texel(format: CubeFormat, chunk: &[u8]) -> [f32; 4] {
    match format {
        CubeFormat::Rgb9e5 => {
            let [r, g, b] = rgb9e5_to_f32(u32::from_le_bytes(chunk.try_into().expect("4")));
            [r, g, b, 1.0]
        }
        CubeFormat::Rgba16f => {
            let h = |i: usize| f16_to_f32(u16::from_le_bytes([chunk[2 * i], chunk[2 * i + 1]]));
            [h(0), h(1), h(2), h(3)]
        }
    }
}

/// A cube map's mip 0 with alpha (a baked reflection probe: radiance, and 1 where
/// the probe sees the sky), faces in KTX2 order.
#[derive(Clone, Debug, PartialEq)]
pub struct CubeRgba {
    pub size: u32,
    pub faces: [Vec<[f32; 4]>; 6],
}

/// The unit direction through point `(s, t)` in [0, 1]² of `face` (KTX2 order; s
/// across, t down): [`face_direction`] at any point of a texel.
pub fn face_point_direction(face: usize, s: f32, t: f32) -> Vec3 {
    let a = 2.0 * s - 1.0;
    let b = 2.0 * t - 1.0;
    match face {
        0 => Vec3::new(1.0, -b, -a),
        1 => Vec3::new(-1.0, -b, a),
        2 => Vec3::new(a, 1.0, b),
        3 => Vec3::new(a, -1.0, -b),
        4 => Vec3::new(a, -b, 1.0),
        _ => Vec3::new(-a, -b, -1.0),
    }
    .normalize()
}

/// `cube` as a KTX2 `R16G16B16A16_SFLOAT` file, mip 0 only, alpha kept (values are
/// rounded to f16; non-finite ones as [`crate::render::scene_gpu::f16_bits`] maps them).
pub fn encode_rgba16f(cube: &CubeRgba) -> Vec<u8> {
    let format = CubeFormat::Rgba16f;
    let dfd = dfd(format);
    let index_end = HEADER_BYTES + LEVEL_ENTRY_BYTES;
    let mut out = Vec::new();
    out.extend(MAGIC);
    for v in [format.vk_format(), 2, cube.size, cube.size, 0, 0, 6, 1, 0] {
        out.extend(v.to_le_bytes());
    }
    out.extend((index_end as u32).to_le_bytes());
    out.extend((dfd.len() as u32).to_le_bytes());
    out.extend([0u8; 8]); // no key/value data
    out.extend([0u8; 16]); // no supercompression global data
    let index_at = out.len();
    out.resize(index_end, 0);
    out.extend(&dfd);
    while out.len() % 8 != 0 {
        out.push(0);
    }
    let start = out.len() as u64;
    for face in &cube.faces {
        for t in face {
            for c in t {
                out.extend(crate::render::scene_gpu::f16_bits(*c).to_le_bytes());
            }
        }
    }
    let length = out.len() as u64 - start;
    out[index_at..index_at + 8].copy_from_slice(&start.to_le_bytes());
    out[index_at + 8..index_at + 16].copy_from_slice(&length.to_le_bytes());
    out[index_at + 16..index_at + 24].copy_from_slice(&length.to_le_bytes());
    out
}

/// An RGB9E5 texel as linear RGB.
pub fn rgb9e5_to_f32(v: u32) -> [f32; 3] {
    let scale = 2f32.powi((v >> 27) as i32 - 15 - 9);
    [v & 511, (v >> 9) & 511, (v >> 18) & 511].map(|m| m as f32 * scale)
}

/// Linear RGB as RGB9E5 (EXT_texture_shared_exponent's encoding: negatives and
/// non-finite values become 0, values above 65408 clamp to it).
pub fn f32_to_rgb9e5(c: [f32; 3]) -> u32 {
    const MAX: f32 = 65408.0;
    let c = c.map(|x| {
        if x.is_finite() {
            x.clamp(0.0, MAX)
        } else {
            0.0
        }
    });
    let max = c[0].max(c[1]).max(c[2]);
    let mut exp = (max.log2().floor().max(-16.0) as i32) + 1 + 15;
    let mut denom = 2f32.powi(exp - 15 - 9);
    if (max / denom + 0.5).floor() >= 512.0 {
        exp += 1;
        denom *= 2.0;
    }
    let exp = exp.clamp(0, 31) as u32;
    let m = c.map(|x| ((x / denom + 0.5).floor() as u32).min(511));
    m[0] | (m[1] << 9) | (m[2] << 18) | (exp << 27)
}

/// IEEE half-precision bits as f32 (infinities and NaN kept: loading clamps them).
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = ((h >> 10) & 31) as i32;
    let mant = (h & 1023) as f32;
    sign * match exp {
        0 => mant * 2f32.powi(-24),
        31 if mant == 0.0 => f32::INFINITY,
        31 => f32::NAN,
        e => (1.0 + mant / 1024.0) * 2f32.powi(e - 15),
    }
}

/// The unit direction through texel centre `(x, y)` of `face` (KTX2 order) of a cube
/// of side `size`.
pub fn face_direction(face: usize, x: u32, y: u32, size: u32) -> Vec3 {
    let centre = |i: u32| (i as f32 + 0.5) / size as f32;
    face_point_direction(face, centre(x), centre(y))
}

/// The face (KTX2 order) and its `(s, t)` in [0, 1]² that direction `d` hits.
pub fn direction_to_face(d: Vec3) -> (usize, f32, f32) {
    let a = d.abs();
    let (face, sc, tc, ma) = if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 {
            (0, -d.z, -d.y, a.x)
        } else {
            (1, d.z, -d.y, a.x)
        }
    } else if a.y >= a.z {
        if d.y >= 0.0 {
            (2, d.x, d.z, a.y)
        } else {
            (3, d.x, -d.z, a.y)
        }
    } else if d.z >= 0.0 {
        (4, d.x, -d.y, a.z)
    } else {
        (5, -d.x, -d.y, a.z)
    };
    let ma = ma.max(1e-20);
    (face, 0.5 * (sc / ma + 1.0), 0.5 * (tc / ma + 1.0))
}

impl Cube {
    /// Bilinearly filtered radiance along `d` (clamped at face edges).
    pub fn sample(&self, d: Vec3) -> Vec3 {
        let (face, s, t) = direction_to_face(d);
        let n = self.size as f32;
        let fx = (s * n - 0.5).clamp(0.0, n - 1.0);
        let fy = (t * n - 0.5).clamp(0.0, n - 1.0);
        let (x0, y0) = (fx.floor() as u32, fy.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(self.size - 1), (y0 + 1).min(self.size - 1));
        let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
        let f = &self.faces[face];
        let px = |x: u32, y: u32| Vec3::from(f[(y * self.size + x) as usize]);
        px(x0, y0)
            .lerp(px(x1, y0), tx)
            .lerp(px(x0, y1).lerp(px(x1, y1), tx), ty)
    }

    /// The cube an environment's equirect resamples to (intensity not applied).
    pub fn from_environment(env: &crate::environment::Environment, size: u32) -> Cube {
        Cube {
            size,
            faces: std::array::from_fn(|f| {
                let mut out = Vec::with_capacity((size * size) as usize);
                for y in 0..size {
                    for x in 0..size {
                        out.push(env.texel_radiance(face_direction(f, x, y, size)).to_array());
                    }
                }
                out
            }),
        }
    }

    /// Half-size faces by a 2×2 box filter.
    fn downsampled(&self) -> Cube {
        let n = (self.size / 2).max(1);
        let src = self.size;
        Cube {
            size: n,
            faces: std::array::from_fn(|f| {
                let face = &self.faces[f];
                let mut out = Vec::with_capacity((n * n) as usize);
                for y in 0..n {
                    for x in 0..n {
                        let mut s = Vec3::ZERO;
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            let (px, py) = ((2 * x + dx).min(src - 1), (2 * y + dy).min(src - 1));
                            s += Vec3::from(face[(py * src + px) as usize]);
                        }
                        out.push((s / 4.0).to_array());
                    }
                }
                out
            }),
        }
    }
}

/// The equirect (4n×2n for faces of n) that `cube` resamples to, by bilinear lookups.
pub fn equirect_from_cube(cube: &Cube) -> (u32, u32, Vec<[f32; 3]>) {
    let (w, h) = (4 * cube.size, 2 * cube.size);
    let mut texels = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let d = crate::environment::texel_direction(x, y, w, h);
            texels.push(cube.sample(d).to_array());
        }
    }
    (w, h, texels)
}

/// The data format descriptor of `format` (Khronos Data Format, basic block, linear
/// BT.709).
fn dfd(format: CubeFormat) -> Vec<u8> {
    // (bit offset, bit length, channel type, lower, upper)
    let samples: Vec<(u16, u8, u8, u32, u32)> = match format {
        CubeFormat::Rgba16f => [0u8, 1, 2, 15]
            .iter()
            .enumerate()
            .map(|(i, &ch)| (16 * i as u16, 15, ch | 0xC0, 0xBF80_0000, 0x3F80_0000))
            .collect(),
        CubeFormat::Rgb9e5 => (0..3u8)
            .flat_map(|ch| [(9 * ch as u16, 8, ch, 0, 8448), (27, 4, ch | 0x20, 15, 31)])
            .collect(),
    };
    let block = 24 + 16 * samples.len();
    let mut out = Vec::new();
    out.extend(((4 + block) as u32).to_le_bytes());
    out.extend(0u32.to_le_bytes()); // vendor 0 (Khronos), descriptor type 0 (basic)
    out.extend(2u16.to_le_bytes()); // version 1.3
    out.extend((block as u16).to_le_bytes());
    out.extend([1, 1, 1, 0]); // RGBSDA, BT.709, linear, alpha straight
    out.extend([0, 0, 0, 0]); // texel block 1x1x1x1
    out.extend([format.bytes_per_texel() as u8, 0, 0, 0, 0, 0, 0, 0]);
    for (offset, length, channel, lower, upper) in samples {
        out.extend(offset.to_le_bytes());
        out.extend([length, channel, 0, 0, 0, 0]);
        out.extend(lower.to_le_bytes());
        out.extend(upper.to_le_bytes());
    }
    out
}

/// `cube` as a KTX2 file of `format`, with its full box-filtered mip chain when `mips`
/// (levels stored smallest first, as the spec recommends).
pub fn encode(cube: &Cube, format: CubeFormat, mips: bool) -> Vec<u8> {
    let mut levels = vec![cube.clone()];
    while mips && levels.last().expect("level 0").size > 1 {
        let next = levels.last().expect("level 0").downsampled();
        levels.push(next);
    }
    let dfd = dfd(format);
    let index_end = HEADER_BYTES + levels.len() * LEVEL_ENTRY_BYTES;
    let mut out = Vec::new();
    out.extend(MAGIC);
    let type_size = if format == CubeFormat::Rgb9e5 { 4 } else { 2 };
    let level_count = if mips { levels.len() as u32 } else { 1 };
    for v in [
        format.vk_format(),
        type_size,
        cube.size,
        cube.size,
        0,
        0,
        6,
        level_count,
        0,
    ] {
        out.extend(v.to_le_bytes());
    }
    out.extend((index_end as u32).to_le_bytes());
    out.extend((dfd.len() as u32).to_le_bytes());
    out.extend([0u8; 8]); // no key/value data
    out.extend([0u8; 16]); // no supercompression global data
    let index_at = out.len();
    out.resize(index_end, 0);
    out.extend(&dfd);
    let align = if format == CubeFormat::Rgb9e5 { 4 } else { 8 };
    for (i, level) in levels.iter().enumerate().rev() {
        while out.len() % align != 0 {
            out.push(0);
        }
        let start = out.len() as u64;
        for face in &level.faces {
            for t in face {
                match format {
                    CubeFormat::Rgb9e5 => out.extend(f32_to_rgb9e5(*t).to_le_bytes()),
                    CubeFormat::Rgba16f => {
                        for c in [t[0], t[1], t[2], 1.0] {
                            out.extend(crate::render::scene_gpu::f16_bits(c).to_le_bytes());
                        }
                    }
                }
            }
        }
        let length = out.len() as u64 - start;
        let at = index_at + i * LEVEL_ENTRY_BYTES;
        out[at..at + 8].copy_from_slice(&start.to_le_bytes());
        out[at + 8..at + 16].copy_from_slice(&length.to_le_bytes());
        out[at + 16..at + 24].copy_from_slice(&length.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb9e5_and_f16_round_trip() {
        for c in [
            [0.0, 0.0, 0.0],
            [1.0, 0.5, 0.25],
            [6.0, 5.4, 4.5],
            [0.001, 100.0, 3.0],
        ] {
            let back = rgb9e5_to_f32(f32_to_rgb9e5(c));
            let max = c.iter().cloned().fold(0.0f32, f32::max);
            for i in 0..3 {
                assert!(
                    (back[i] - c[i]).abs() <= max / 256.0 + 1e-9,
                    "{c:?} {back:?}"
                );
            }
        }
        assert_eq!(
            rgb9e5_to_f32(f32_to_rgb9e5([f32::NAN, -1.0, 2.0]))[..2],
            [0.0, 0.0]
        );
        for x in [0.0f32, 1.0, -2.5, 0.333, 65504.0, 1e-6] {
            let y = f16_to_f32(crate::render::scene_gpu::f16_bits(x));
            assert!((y - x).abs() <= x.abs() / 1024.0 + 1e-7, "{x} {y}");
        }
        assert!(f16_to_f32(0x7c00).is_infinite() && f16_to_f32(0x7e00).is_nan());
    }

    #[test]
    fn face_mapping_round_trips() {
        let n = 8;
        for f in 0..6 {
            for (x, y) in [(0, 0), (3, 5), (7, 7)] {
                let d = face_direction(f, x, y, n);
                let (g, s, t) = direction_to_face(d);
                assert_eq!(g, f);
                assert!((s * n as f32 - (x as f32 + 0.5)).abs() < 1e-3);
                assert!((t * n as f32 - (y as f32 + 0.5)).abs() < 1e-3);
            }
        }
        // +Y is up: the top face's centre looks up.
        assert!(face_direction(2, 3, 3, 8).y > 0.9);
    }
}
