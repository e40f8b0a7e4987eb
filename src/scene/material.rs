//! glTF 2.0 metallic-roughness materials as plain data: factors, texture references
//! (image, UV set, `KHR_texture_transform`, sampler), alpha mode and sidedness.
//!
//! The conventions here are the renderer's, the reference's and the baker's alike:
//!
//! - base colour and emissive texels are sRGB-encoded; metallic-roughness (B metallic,
//!   G roughness), normal (RGB tangent-space, `* 2 - 1`) and occlusion (R) texels are
//!   linear;
//! - UV (0, 0) is the image's top-left texel corner; a transform maps the mesh's UV to
//!   the texture's as `offset + rotate(rotation) * (scale * uv)` (the extension's
//!   `T * R * S`, rotation counter-clockwise in UV space as the extension defines it);
//! - tangents are MikkTSpace with `w` the bitangent sign: `B = cross(N, T.xyz) * w`;
//!   the mapped normal is `normalize(T * x + B * y + N * z)` with
//!   `(x, y) *= normal_scale`;
//! - on the back face of a double-sided material N, T and B are all negated (as the
//!   Khronos sample viewer does), so the mapped normal faces the viewer;
//! - occlusion scales only ambient and baked (indirect) light:
//!   `1 + strength * (texel - 1)`.

use super::TextureId;
use glam::{Mat3, Vec2};

/// How a texture coordinate outside [0, 1] is addressed (glTF sampler `wrapS`/`wrapT`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Wrap {
    #[default]
    Repeat,
    MirroredRepeat,
    ClampToEdge,
}

/// Texel filter (glTF sampler `magFilter`, and `minFilter`'s texel part).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Filter {
    Nearest,
    #[default]
    Linear,
}

/// A glTF sampler. Undefined filters default to trilinear; `mipmaps` is false only for
/// a `minFilter` of plain `NEAREST` or `LINEAR`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Sampler {
    pub wrap_u: Wrap,
    pub wrap_v: Wrap,
    pub mag_filter: Filter,
    pub min_filter: Filter,
    /// Whether minification reads the mip chain at all.
    pub mipmaps: bool,
    /// Filter between mip levels when `mipmaps`.
    pub mip_filter: Filter,
}

impl Default for Sampler {
    fn default() -> Self {
        Sampler {
            wrap_u: Wrap::Repeat,
            wrap_v: Wrap::Repeat,
            mag_filter: Filter::Linear,
            min_filter: Filter::Linear,
            mipmaps: true,
            mip_filter: Filter::Linear,
        }
    }
}

/// `KHR_texture_transform`: `uv' = offset + R(rotation) * (scale * uv)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform {
    pub offset: [f32; 2],
    /// Radians, counter-clockwise in UV space.
    pub rotation: f32,
    pub scale: [f32; 2],
}

impl Default for UvTransform {
    fn default() -> Self {
        UvTransform {
            offset: [0.0; 2],
            rotation: 0.0,
            scale: [1.0; 2],
        }
    }
}

impl UvTransform {
    pub fn is_identity(&self) -> bool {
        *self == UvTransform::default()
    }

    /// The 3x3 matrix of the extension's specification (`T * R * S`), applied to
    /// `(u, v, 1)`.
    pub fn matrix(&self) -> Mat3 {
        let (s, c) = self.rotation.sin_cos();
        let t = Mat3::from_cols(
            glam::Vec3::X,
            glam::Vec3::Y,
            glam::Vec3::new(self.offset[0], self.offset[1], 1.0),
        );
        // The extension's rotation matrix: [c, s; -s, c] (columns (c, -s) and (s, c)).
        let r = Mat3::from_cols(
            glam::Vec3::new(c, -s, 0.0),
            glam::Vec3::new(s, c, 0.0),
            glam::Vec3::Z,
        );
        let sc = Mat3::from_diagonal(glam::Vec3::new(self.scale[0], self.scale[1], 1.0));
        t * r * sc
    }

    pub fn apply(&self, uv: Vec2) -> Vec2 {
        let m = self.matrix();
        (m * uv.extend(1.0)).truncate()
    }
}

/// One texture slot of a material: which image, through which UV set, transform and
/// sampler.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    pub texture: TextureId,
    /// `TEXCOORD_n`: 0 or 1 (the importer rejects or warns about others).
    pub tex_coord: u32,
    pub transform: UvTransform,
    pub sampler: Sampler,
}

impl TextureRef {
    /// Texture 0 through `TEXCOORD_0`, untransformed, default sampler.
    pub fn new(texture: TextureId) -> TextureRef {
        TextureRef {
            texture,
            tex_coord: 0,
            transform: UvTransform::default(),
            sampler: Sampler::default(),
        }
    }
}

/// glTF `alphaMode`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum AlphaMode {
    #[default]
    Opaque,
    /// Fragments whose alpha (factor times texture) is below `cutoff` are discarded.
    Mask { cutoff: f32 },
    /// Blended over what lies behind: the renderer draws these in its forward
    /// transparency pass (`render::passes::transparent`), the reference composites them
    /// along camera rays. They cast no shadows and let every other ray through.
    Blend,
}

/// Material parameters. The G-buffer stores albedo, occlusion, roughness, metallic and
/// the mapped normal per pixel; everything else is reached through the material ID.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGBA base colour factor.
    pub base_color: [f32; 4],
    /// Multiplies `base_color` (sRGB-decoded RGB, linear A).
    pub base_color_texture: Option<TextureRef>,
    pub metallic: f32,
    /// Perceptual roughness in [0, 1].
    pub roughness: f32,
    /// B multiplies `metallic`, G multiplies `roughness`.
    pub metallic_roughness_texture: Option<TextureRef>,
    pub normal_texture: Option<TextureRef>,
    /// Scales the tangent-space normal's X and Y.
    pub normal_scale: f32,
    /// R channel: ambient occlusion.
    pub occlusion_texture: Option<TextureRef>,
    pub occlusion_strength: f32,
    /// Linear emitted radiance (nits): `emissiveFactor * KHR_materials_emissive_strength`.
    pub emissive: [f32; 3],
    /// Multiplies `emissive` (sRGB-decoded).
    pub emissive_texture: Option<TextureRef>,
    pub alpha_mode: AlphaMode,
    /// Both faces drawn and lit (and, when emissive, emitting), the normal flipped on
    /// the back.
    pub double_sided: bool,
    /// `KHR_materials_unlit`: the base colour is the output radiance, no lighting.
    pub unlit: bool,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            base_color: [0.8, 0.8, 0.8, 1.0],
            base_color_texture: None,
            metallic: 0.0,
            roughness: 0.5,
            metallic_roughness_texture: None,
            normal_texture: None,
            normal_scale: 1.0,
            occlusion_texture: None,
            occlusion_strength: 1.0,
            emissive: [0.0; 3],
            emissive_texture: None,
            alpha_mode: AlphaMode::Opaque,
            double_sided: false,
            unlit: false,
        }
    }
}

impl Material {
    /// Every texture slot in use, with whether its texels are sRGB-encoded colour.
    pub fn textures(&self) -> impl Iterator<Item = (&TextureRef, bool)> {
        [
            (self.base_color_texture.as_ref(), true),
            (self.metallic_roughness_texture.as_ref(), false),
            (self.normal_texture.as_ref(), false),
            (self.occlusion_texture.as_ref(), false),
            (self.emissive_texture.as_ref(), true),
        ]
        .into_iter()
        .filter_map(|(t, srgb)| t.map(|t| (t, srgb)))
    }

    pub fn is_textured(&self) -> bool {
        self.textures().next().is_some()
    }

    /// The alpha cutoff fragments are tested against, if any (only `Mask` has one).
    pub fn alpha_cutoff(&self) -> Option<f32> {
        match self.alpha_mode {
            AlphaMode::Mask { cutoff } => Some(cutoff),
            AlphaMode::Opaque | AlphaMode::Blend => None,
        }
    }

    /// `alphaMode: BLEND`: drawn by the transparency pass, not into the G-buffer.
    pub fn is_blended(&self) -> bool {
        self.alpha_mode == AlphaMode::Blend
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transform_matches_the_extension_matrix() {
        let t = UvTransform {
            offset: [0.5, -0.25],
            rotation: std::f32::consts::FRAC_PI_2,
            scale: [2.0, 3.0],
        };
        // S: (1, 1) -> (2, 3); R(pi/2) per the extension: (x, y) -> (c x + s y, -s x + c y)
        // = (3, -2); T: + offset.
        let p = t.apply(Vec2::ONE);
        assert!((p - Vec2::new(3.5, -2.25)).length() < 1e-5, "{p}");
        assert_eq!(
            UvTransform::default().apply(Vec2::new(0.3, 0.7)),
            Vec2::new(0.3, 0.7)
        );
    }
}
