//! Reading a bake back: the manifest and atlases of a bake directory, bilinear lookups of
//! a surface point's irradiance, and a CPU preview of a lightmapped frame (what the run
//! time shows for lightmapped diffuse surfaces), used to measure the final frame
//! against the reference path tracer.

use super::manifest::{MANIFEST_FILE, Manifest, UvSource};
use super::{BakeError, io_err};
use crate::frame::FrameData;
use crate::hdr::HdrImage;
use crate::reference::material::MaterialTable;
use crate::scene::Scene;
use crate::shading::BACKGROUND;
use crate::trace::TraceScene;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::Path;

/// A loaded bake.
#[derive(Clone, Debug)]
pub struct Lightmaps {
    pub manifest: Manifest,
    pub atlases: Vec<HdrImage>,
    /// The baked reflection probes' cubes, checked (see [`super::probes::load_probe`]).
    pub probes: Vec<crate::frame::BakedProbeCube>,
    /// Scene instance index to manifest entry.
    by_instance: HashMap<usize, usize>,
}

impl Lightmaps {
    /// Reads `dir/manifest.json`, its atlases and its baked probes' cubes, checking
    /// sizes and hashes.
    pub fn load(dir: &Path) -> Result<Lightmaps, BakeError> {
        let path = dir.join(MANIFEST_FILE);
        let bytes = std::fs::read(&path).map_err(|e| io_err(&path, e))?;
        let manifest: Manifest = serde_json::from_slice(&bytes).map_err(|e| io_err(&path, e))?;
        let mut atlases = Vec::new();
        for a in &manifest.atlases {
            let p = dir.join(&a.file);
            let bytes = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
            if super::sha256_hex(&bytes) != a.sha256 {
                return Err(io_err(&p, "contents do not match the manifest's hash"));
            }
            let img = HdrImage::load(&p).map_err(|e| io_err(&p, e))?;
            if (img.width, img.height) != (a.width, a.height) {
                return Err(io_err(
                    &p,
                    format!(
                        "is {}x{}, the manifest says {}x{}",
                        img.width, img.height, a.width, a.height
                    ),
                ));
            }
            atlases.push(img);
        }
        let probes = manifest
            .probes
            .iter()
            .map(|e| super::probes::load_probe(dir, e))
            .collect::<Result<Vec<_>, _>>()?;
        let mut lm = Lightmaps::new(manifest, atlases);
        lm.probes = probes;
        Ok(lm)
    }

    /// From a manifest and atlases in memory.
    pub fn new(manifest: Manifest, atlases: Vec<HdrImage>) -> Lightmaps {
        let by_instance = manifest
            .instances
            .iter()
            .enumerate()
            .map(|(k, e)| (e.instance, k))
            .collect();
        Lightmaps {
            manifest,
            atlases,
            probes: Vec::new(),
            by_instance,
        }
    }

    /// Whether a scene instance is lightmapped.
    pub fn has(&self, instance: usize) -> bool {
        self.by_instance.contains_key(&instance)
    }

    /// Atlas UV of a point of triangle `primitive` (barycentrics of corners 1 and 2).
    pub fn atlas_uv(
        &self,
        scene: &Scene,
        instance: usize,
        primitive: u32,
        b1: f32,
        b2: f32,
    ) -> Option<(u32, Vec2)> {
        let e = &self.manifest.instances[*self.by_instance.get(&instance)?];
        let p = primitive as usize;
        let corners: [Vec2; 3] = match e.uv_source {
            UvSource::Generated => {
                let c = e.uv1.get(3 * p..3 * p + 3)?;
                [c[0], c[1], c[2]].map(Vec2::from)
            }
            UvSource::Texcoord1 => {
                let inst = scene.instances.get(instance)?;
                let mesh = scene.assets.meshes.get(inst.mesh.0 as usize)?;
                let uv1 = mesh.uv1.as_ref()?;
                let idx = mesh.indices.get(3 * p..3 * p + 3)?;
                [0, 1, 2].map(|k| Vec2::from(uv1.get(idx[k] as usize).copied().unwrap_or([0.0; 2])))
            }
        };
        let uv = corners[0] * (1.0 - b1 - b2) + corners[1] * b1 + corners[2] * b2;
        let so = e.scale_offset;
        Some((
            e.atlas,
            uv * Vec2::new(so[0], so[1]) + Vec2::new(so[2], so[3]),
        ))
    }

    /// Bilinearly filtered irradiance at a surface point of a lightmapped instance.
    pub fn irradiance(
        &self,
        scene: &Scene,
        instance: usize,
        primitive: u32,
        b1: f32,
        b2: f32,
    ) -> Option<Vec3> {
        let (atlas, uv) = self.atlas_uv(scene, instance, primitive, b1, b2)?;
        let img = self.atlases.get(atlas as usize)?;
        Some(bilinear(img, uv))
    }
}

/// Cubic B-spline filtering over the 4 × 4 texels around `uv`, clamped at the borders
/// (what the GPU's `LightmapFilter::Bicubic` computes with four bilinear taps).
pub fn bicubic(img: &HdrImage, uv: Vec2) -> Vec3 {
    let (w, h) = (img.width as i64, img.height as i64);
    let q = uv * Vec2::new(w as f32, h as f32) - Vec2::splat(0.5);
    let (x0, y0) = (q.x.floor(), q.y.floor());
    let (fx, fy) = (q.x - x0, q.y - y0);
    let weights = |t: f32| {
        let (t2, t3) = (t * t, t * t * t);
        [
            (1.0 - t).powi(3) / 6.0,
            (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0,
            (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0,
            t3 / 6.0,
        ]
    };
    let (wx, wy) = (weights(fx), weights(fy));
    let (x0, y0) = (x0 as i64, y0 as i64);
    let mut sum = Vec3::ZERO;
    for (j, wy) in wy.iter().enumerate() {
        for (i, wx) in wx.iter().enumerate() {
            let x = (x0 - 1 + i as i64).clamp(0, w - 1) as u32;
            let y = (y0 - 1 + j as i64).clamp(0, h - 1) as u32;
            sum += img.get(x, y) * (wx * wy);
        }
    }
    sum
}

/// Bilinear filtering between texel centres, clamped at the borders.
pub fn bilinear(img: &HdrImage, uv: Vec2) -> Vec3 {
    let (w, h) = (img.width as i64, img.height as i64);
    let q = uv * Vec2::new(w as f32, h as f32) - Vec2::splat(0.5);
    let (x0, y0) = (q.x.floor(), q.y.floor());
    let (fx, fy) = (q.x - x0, q.y - y0);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let at = |x: i64, y: i64| img.get(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32);
    let top = at(x0, y0).lerp(at(x0 + 1, y0), fx);
    let bottom = at(x0, y0 + 1).lerp(at(x0 + 1, y0 + 1), fx);
    top.lerp(bottom, fy)
}

/// The frame as the lightmaps light it, on the CPU: at each pixel centre's first hit,
/// emission plus `diffuse_color * E / pi` for lightmapped instances (emission only on
/// others); misses show the background. Compare with the reference rendered with
/// `diffuse_only`, the same bounces and `ambient` zero.
pub fn render_lightmapped(scene: &Scene, frame: &FrameData, lightmaps: &Lightmaps) -> HdrImage {
    render_lightmapped_with(scene, frame, lightmaps, bilinear)
}

/// [`render_lightmapped`] with another atlas filter (e.g. [`bicubic`]).
pub fn render_lightmapped_with(
    scene: &Scene,
    frame: &FrameData,
    lightmaps: &Lightmaps,
    filter: fn(&HdrImage, Vec2) -> Vec3,
) -> HdrImage {
    let trace = TraceScene::build(frame);
    let materials = MaterialTable::new(&frame.assets);
    let (w, h) = (frame.view.width, frame.view.height);
    let mut img = HdrImage::new(w, h);
    img.pixels
        .par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let ray = crate::reference::camera_ray(&frame.view, x as f32 + 0.5, y as f32 + 0.5);
                let Some(hit) = trace.intersect_with(&ray, &materials.camera_filter()) else {
                    *out = BACKGROUND.to_array();
                    continue;
                };
                let sh = trace.surface(&ray, &hit);
                let m = materials.evaluate(&sh);
                if m.unlit {
                    *out = m.base_color.to_array();
                    continue;
                }
                let mut c = m.emissive;
                let e = lightmaps
                    .atlas_uv(
                        scene,
                        sh.instance as usize,
                        sh.primitive,
                        hit.b1 as f32,
                        hit.b2 as f32,
                    )
                    .and_then(|(a, uv)| Some(filter(lightmaps.atlases.get(a as usize)?, uv)));
                if let Some(e) = e {
                    let albedo = m.base_color * (1.0 - m.metallic) * m.occlusion;
                    c += albedo * e / std::f32::consts::PI;
                }
                *out = c.to_array();
            }
        });
    img
}
