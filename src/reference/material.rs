//! The material table as the reference and the baker shade with it: every material
//! evaluated at a hit through [`crate::scene::texture::evaluate`], and the any-hit
//! filters of their rays (alpha cut-outs; camera rays also skip single-sided back
//! faces, which the GPU culls). Blended surfaces let every ray through except a
//! compositing camera ray ([`Composited`]), which stops at them.

use crate::scene::texture::{self, SurfaceSample};
use crate::scene::{Assets, Material, TextureData};
use crate::trace::{CutOut, HitFilter, SurfaceHit};

/// The material table of a frame's assets.
#[derive(Debug)]
pub struct MaterialTable<'a> {
    materials: &'a [Material],
    textures: &'a [TextureData],
    fallback: Material,
}

impl<'a> MaterialTable<'a> {
    pub fn new(assets: &'a Assets) -> MaterialTable<'a> {
        MaterialTable {
            materials: &assets.materials,
            textures: &assets.textures,
            fallback: Material::default(),
        }
    }

    /// Out-of-range ids use the last material, as the GPU's instance upload clamps them
    /// (the default material when the table is empty).
    pub fn get(&self, id: u32) -> &Material {
        self.materials
            .get(id as usize)
            .or(self.materials.last())
            .unwrap_or(&self.fallback)
    }

    pub fn textures(&self) -> &'a [TextureData] {
        self.textures
    }

    /// The hit's material at the hit.
    pub fn evaluate(&self, sh: &SurfaceHit) -> SurfaceSample {
        texture::evaluate(
            self.get(sh.material),
            self.textures,
            sh.uv,
            sh.uv1,
            sh.normal,
            sh.tangent,
            sh.front_face,
        )
    }

    /// Whether the alpha test discards the hit.
    pub fn is_cut_out(&self, sh: &SurfaceHit) -> bool {
        texture::is_cut_out(self.get(sh.material), self.textures, sh.uv, sh.uv1)
    }

    /// The filter of secondary rays (shadow, bounce, AO): alpha cut-outs let them
    /// through; both faces of every surface block them (GPU shadow maps draw both).
    pub fn secondary_filter(&self) -> HitFilter<'_> {
        HitFilter {
            cull_back_faces: false,
            cut_out: Some(self),
        }
    }

    /// The filter of camera rays: alpha cut-outs and single-sided back faces let them
    /// through, as the G-buffer pass discards and culls them.
    pub fn camera_filter(&self) -> HitFilter<'_> {
        HitFilter {
            cull_back_faces: true,
            cut_out: Some(self),
        }
    }
}

/// The cut-out test of camera rays that composite blended surfaces: those stop the ray
/// (the integrator blends them and goes on); alpha masks still cut out.
pub struct Composited<'t, 'a>(pub &'t MaterialTable<'a>);

impl CutOut for Composited<'_, '_> {
    fn is_cut_out(&self, hit: &SurfaceHit) -> bool {
        !self.0.get(hit.material).is_blended() && self.0.is_cut_out(hit)
    }
}

impl CutOut for MaterialTable<'_> {
    fn is_cut_out(&self, hit: &SurfaceHit) -> bool {
        MaterialTable::is_cut_out(self, hit)
    }
}
