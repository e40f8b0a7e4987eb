//! The material table as the G-buffer pass reads it: base colour factor times the
//! bilinearly filtered, sRGB-decoded base colour texture (repeat addressing).

use crate::scene::{Assets, Material, TextureData};
use crate::shading::srgb_to_linear;
use glam::{Vec2, Vec3};

/// One material resolved for shading.
#[derive(Clone, Debug)]
pub struct ShadeMaterial<'a> {
    pub base_color: Vec3,
    pub texture: Option<&'a TextureData>,
    pub metallic: f32,
    pub roughness: f32,
    pub emissive: Vec3,
}

/// The material table plus the sRGB decode table.
#[derive(Debug)]
pub struct MaterialTable<'a> {
    materials: Vec<ShadeMaterial<'a>>,
    srgb: [f32; 256],
}

impl<'a> MaterialTable<'a> {
    pub fn new(assets: &'a Assets) -> MaterialTable<'a> {
        let resolve = |m: &Material| ShadeMaterial {
            base_color: Vec3::from_slice(&m.base_color[..3]),
            texture: m
                .base_color_texture
                .and_then(|t| assets.textures.get(t.texture.0 as usize))
                .filter(|t| {
                    t.width > 0
                        && t.height > 0
                        && t.rgba8.len() >= (t.width as usize * t.height as usize * 4)
                }),
            metallic: m.metallic,
            roughness: m.roughness,
            emissive: Vec3::from(m.emissive),
        };
        let mut materials: Vec<ShadeMaterial> = assets.materials.iter().map(resolve).collect();
        if materials.is_empty() {
            materials.push(resolve(&Material::default()));
        }
        MaterialTable {
            materials,
            srgb: std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)),
        }
    }

    /// Out-of-range ids use the last material, as the GPU's instance upload clamps them.
    pub fn get(&self, id: u32) -> &ShadeMaterial<'a> {
        &self.materials[(id as usize).min(self.materials.len() - 1)]
    }

    /// Linear base colour at a UV.
    pub fn base_color(&self, m: &ShadeMaterial, uv: Vec2) -> Vec3 {
        match m.texture {
            Some(t) => m.base_color * self.sample(t, uv),
            None => m.base_color,
        }
    }

    /// Bilinear filtering between texel centres, each texel decoded from sRGB first
    /// (as an `Rgba8UnormSrgb` texture is filtered), with repeat addressing.
    pub fn sample(&self, t: &TextureData, uv: Vec2) -> Vec3 {
        if !uv.is_finite() {
            return self.texel(t, 0, 0);
        }
        let (w, h) = (t.width as i64, t.height as i64);
        let x = uv.x as f64 * w as f64 - 0.5;
        let y = uv.y as f64 * h as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let at = |xi: i64, yi: i64| self.texel(t, xi.rem_euclid(w) as u32, yi.rem_euclid(h) as u32);
        let top = at(x0, y0).lerp(at(x0 + 1, y0), fx);
        let bottom = at(x0, y0 + 1).lerp(at(x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy)
    }

    fn texel(&self, t: &TextureData, x: u32, y: u32) -> Vec3 {
        let i = (y as usize * t.width as usize + x as usize) * 4;
        let p = &t.rgba8[i..i + 3];
        Vec3::new(
            self.srgb[p[0] as usize],
            self.srgb[p[1] as usize],
            self.srgb[p[2] as usize],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::TextureId;

    #[test]
    fn bilinear_between_texel_centres_with_repeat() {
        let mut assets = Assets::default();
        // 2x1: black | white.
        assets.add_texture(TextureData {
            name: "t".into(),
            width: 2,
            height: 1,
            rgba8: vec![0, 0, 0, 255, 255, 255, 255, 255],
        });
        assets.add_material(Material {
            base_color: [0.5, 1.0, 1.0, 1.0],
            base_color_texture: Some(crate::scene::TextureRef::new(TextureId(0))),
            ..Default::default()
        });
        let table = MaterialTable::new(&assets);
        let m = table.get(7); // clamped to the last (only) material
        let t = m.texture.unwrap();
        assert_eq!(table.sample(t, Vec2::new(0.25, 0.5)), Vec3::ZERO);
        assert_eq!(table.sample(t, Vec2::new(0.75, 0.5)), Vec3::ONE);
        assert!((table.sample(t, Vec2::new(0.5, 0.5)) - Vec3::splat(0.5)).length() < 1e-6);
        // Repeat: u = 0 is halfway between the last and first texel.
        assert!((table.sample(t, Vec2::new(0.0, 0.5)) - Vec3::splat(0.5)).length() < 1e-6);
        assert!((table.sample(t, Vec2::new(1.25, 3.5)) - Vec3::ZERO).length() < 1e-6);
        assert!(
            (table.base_color(m, Vec2::new(0.75, 0.0)) - Vec3::new(0.5, 1.0, 1.0)).length() < 1e-6
        );
    }
}
