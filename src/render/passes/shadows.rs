//! Shadow maps: one depth-only pass per map into the layers of a Depth32Float texture
//! array, which the lighting passes sample (`shaders/common/shadows.wgsl`).
//!
//! A spot light takes one layer (perspective), a point light six (cube faces with a
//! little overlap for the filter), a directional light one per cascade (orthographic,
//! fitted to bounding spheres of the view's depth slices and snapped to whole texels,
//! so it neither shimmers when the camera moves nor changes size when it rotates).
//! Matrices take camera-relative positions and are built in f64, so a scene far from
//! the origin shadows like one at it.
//!
//! [`plan`] decides per light and map: skipped (filter off, volume outside the view,
//! no caster in it, over capacity: the least important lights on screen go first),
//! reused (its layer still holds the same light and casters), or rendered.

use crate::frame::{FrameData, LightData, LightType, ShadowConfig, ShadowFilter};
use crate::math::Frustum;
use crate::render::gpu_types::{GpuShadowMap, GpuShadowView};
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::scene_gpu::{GrowableBuffer, SceneGpu, VERTEX_STRIDE};
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::stats::{ShadowMapState, ShadowMapStats};
use glam::{DMat4, DVec3, DVec4, Vec3};
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};

pub const VARIANT: ShaderVariant = ShaderVariant::new("shadows/depth.wgsl", &[]);
pub const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Filter codes as `shaders/common/shadows.wgsl` reads them.
pub const FILTER_HARD: u32 = 1;
pub const FILTER_PCF: u32 = 2;
pub const FILTER_PCSS: u32 = 3;

/// Spot lights wider than this (half angle) are shadowed like point lights (six faces).
const SPOT_MAX_HALF_ANGLE: f32 = 1.1;
/// Point-light faces cover a little more than 90° so filter taps near an edge find data.
const FACE_OVERLAP_TEXELS: f64 = 24.0;

/// Cube faces: (forward, up), in the order the shader picks them (+X, -X, +Y, -Y, +Z, -Z).
const FACES: [(DVec3, DVec3, &str); 6] = [
    (DVec3::X, DVec3::NEG_Y, "point +x"),
    (DVec3::NEG_X, DVec3::NEG_Y, "point -x"),
    (DVec3::Y, DVec3::Z, "point +y"),
    (DVec3::NEG_Y, DVec3::NEG_Z, "point -y"),
    (DVec3::Z, DVec3::NEG_Y, "point +z"),
    (DVec3::NEG_Z, DVec3::NEG_Y, "point -z"),
];

/// One map to be sampled this frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedMap {
    pub light: u32,
    pub name: String,
    pub resolution: u32,
    pub layer: u32,
    /// The map's world-to-clip matrix in f64 (`gpu.clip_from_camera` is it for
    /// camera-relative positions).
    pub clip_from_world: DMat4,
    /// The map as the shader reads it (viewport filled in once the layer size is known).
    pub gpu: GpuShadowMap,
    /// Equal keys mean equal depth contents.
    pub key: u64,
    /// The map's frustum holds no caster: nothing to draw, every receiver is lit.
    pub empty: bool,
}

/// What the shadow pass does this frame.
#[derive(Clone, Debug, Default)]
pub struct ShadowPlan {
    pub maps: Vec<PlannedMap>,
    /// Per light (`LightShadow` in the shader): first map, map count, filter, taps, then
    /// for a directional light its cascades' view-depth splits as f32 bits (the
    /// shader picks a cascade without a loop).
    pub light_shadows: Vec<[u32; 8]>,
    /// Layer size: the largest resolution of a planned map.
    pub layer_size: u32,
    /// Lights and maps that get no map, with the reason.
    pub skipped: Vec<ShadowMapStats>,
    /// Some light asked for shadows.
    pub any_requested: bool,
}

impl ShadowPlan {
    /// Whether the lighting shaders need the SHADOWS variant.
    pub fn samples(&self) -> bool {
        !self.maps.is_empty()
    }
}

fn light_name(l: &LightData) -> &'static str {
    match l.ty {
        LightType::Point => "point",
        LightType::Spot => "spot",
        LightType::Directional => "directional",
    }
}

fn hash_f32s(h: &mut DefaultHasher, v: &[f32]) {
    for x in v {
        x.to_bits().hash(h);
    }
}

fn light_hash(l: &LightData) -> u64 {
    let mut h = DefaultHasher::new();
    (l.ty as u32).hash(&mut h);
    hash_f32s(
        &mut h,
        &[
            l.position.x,
            l.position.y,
            l.position.z,
            l.direction.x,
            l.direction.y,
            l.direction.z,
            l.range,
            l.cos_outer,
            l.radius,
        ],
    );
    h.finish()
}

/// A stable basis looking along `fwd`: (right, up).
fn basis(fwd: DVec3) -> (DVec3, DVec3) {
    let reference = if fwd.y.abs() < 0.99 {
        DVec3::Y
    } else {
        DVec3::X
    };
    let right = fwd.cross(reference).normalize();
    (right, right.cross(fwd))
}

/// Reverse-Z, infinite-far perspective looking from `eye` along `fwd` (world, f64).
fn perspective(eye: DVec3, fwd: DVec3, up: DVec3, tan_half: f64, near: f64) -> DMat4 {
    let right = fwd.cross(up).normalize();
    let up = right.cross(fwd);
    let row = |v: DVec3, s: f64| DVec4::new(v.x * s, v.y * s, v.z * s, -v.dot(eye) * s);
    // x, y over the cone, w the distance along `fwd`, z the near plane: depth near / w.
    rows(
        row(right, 1.0 / tan_half),
        row(up, 1.0 / tan_half),
        DVec4::new(0.0, 0.0, 0.0, near),
        row(fwd, 1.0),
    )
}

fn rows(a: DVec4, b: DVec4, c: DVec4, d: DVec4) -> DMat4 {
    DMat4::from_cols(a, b, c, d).transpose()
}

/// Whether instance `i` casts shadows: blended (`alphaMode: BLEND`) ones do not.
fn casts(frame: &FrameData, i: usize) -> bool {
    let mats = &frame.assets.materials;
    let m = (frame.instances[i].material.0 as usize).min(mats.len().saturating_sub(1));
    !mats.get(m).is_some_and(|m| m.is_blended())
}

/// Per light: indices of the casting instances whose bounds meet the light's volume,
/// hashed with their transforms and meshes; `None` when there is none.
fn casters_hash(frame: &FrameData, light: &LightData) -> Option<u64> {
    let sphere = light.bounding_sphere();
    let mut h = DefaultHasher::new();
    let mut any = false;
    for (i, inst) in frame.instances.iter().enumerate() {
        if inst.bounds.is_empty() || !casts(frame, i) {
            continue;
        }
        if let Some((c, r)) = sphere {
            let closest = c.clamp(inst.bounds.min, inst.bounds.max);
            if closest.distance_squared(c) > r * r {
                continue;
            }
        }
        any = true;
        i.hash(&mut h);
        inst.mesh.0.hash(&mut h);
        hash_f32s(&mut h, &inst.world.to_cols_array());
    }
    any.then(|| h.finish())
}

/// Whether any instance's bounds meet the frustum of `clip_from_world`.
fn frustum_has_caster(frame: &FrameData, clip_from_world: &DMat4) -> bool {
    let f = Frustum::from_clip_from_world(&clip_from_world.as_mat4());
    frame
        .instances
        .iter()
        .enumerate()
        .any(|(k, i)| !i.bounds.is_empty() && casts(frame, k) && f.intersects_aabb(&i.bounds))
}

/// On-screen importance of a light's volume: about its angular size from the camera.
fn importance(frame: &FrameData, light: &LightData) -> f32 {
    match light.bounding_sphere() {
        None => f32::INFINITY,
        Some((c, r)) => {
            let d = c.distance(frame.view.position());
            if d <= r { 1.0e6 } else { r / d }
        }
    }
}

/// Decides every shadow map of the frame (see the module docs); whether a planned map
/// is reused is [`ShadowPass::run`]'s call, by the keys its layers hold.
pub fn plan(frame: &FrameData, max_layer_size: u32, max_layers: u32) -> ShadowPlan {
    let cfg = frame.view.settings.shadows;
    let mut out = ShadowPlan {
        light_shadows: vec![[0; 8]; frame.lights.len().max(1)],
        ..Default::default()
    };
    let frustum = frame.view.frustum();
    let capacity = cfg.capacity.min(max_layers);
    let mut candidates: Vec<(u32, f32, u32, u64)> = Vec::new();
    for (li, light) in frame.lights.iter().enumerate() {
        if !light.shadows.enabled {
            continue;
        }
        out.any_requested = true;
        let skip = |reason: String| ShadowMapStats {
            light: li as u32,
            map: "light".into(),
            resolution: light.shadows.resolution,
            state: ShadowMapState::Skipped,
            reason: Some(reason),
        };
        if cfg.filter == ShadowFilter::Off {
            out.skipped.push(skip("the shadow filter is off".into()));
            continue;
        }
        let finite = light.position.is_finite()
            && light.direction.is_finite()
            && light.direction != Vec3::ZERO
            && (light.ty == LightType::Directional || (light.range > 0.0));
        if !finite {
            out.skipped.push(skip(
                "the light's position, direction or range is invalid".into(),
            ));
            continue;
        }
        if let Some((c, r)) = light.bounding_sphere()
            && !frustum.intersects_sphere(c, r)
        {
            out.skipped
                .push(skip("the light's volume is outside the view".into()));
            continue;
        }
        let Some(casters) = casters_hash(frame, light) else {
            out.skipped
                .push(skip("no shadow caster in the light's volume".into()));
            continue;
        };
        let layers = match light.ty {
            LightType::Directional => cfg.cascades.clamp(1, 4),
            LightType::Spot if light.cos_outer.acos() <= SPOT_MAX_HALF_ANGLE => 1,
            _ => 6,
        };
        candidates.push((li as u32, importance(frame, light), layers, casters));
    }
    candidates.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut next_layer = 0u32;
    for (rank, &(li, _, layers, casters)) in candidates.iter().enumerate() {
        let light = &frame.lights[li as usize];
        if next_layer + layers > capacity {
            out.skipped.push(ShadowMapStats {
                light: li,
                map: "light".into(),
                resolution: light.shadows.resolution,
                state: ShadowMapState::Skipped,
                reason: Some(format!(
                    "over capacity: {capacity} layers, and this {} light needs {layers} more; \
                     it ranks {} of {} by on-screen size",
                    light_name(light),
                    rank + 1,
                    candidates.len()
                )),
            });
            continue;
        }
        let res = light
            .shadows
            .resolution
            .clamp(16, cfg.max_resolution.min(max_layer_size));
        let filter = match (cfg.filter, light.radius > 0.0) {
            (ShadowFilter::Hard, _) => FILTER_HARD,
            (ShadowFilter::Pcf, _) | (ShadowFilter::Auto, false) => FILTER_PCF,
            _ => FILTER_PCSS,
        };
        let first = out.maps.len() as u32;
        let maps = light_maps(frame, light, li, res, layers, casters);
        for (k, mut m) in maps.into_iter().enumerate() {
            m.layer = next_layer + k as u32;
            out.maps.push(m);
        }
        let default_taps = if filter == FILTER_PCSS {
            ShadowConfig::PCSS_TAPS
        } else {
            ShadowConfig::PCF_TAPS
        };
        let taps = cfg.taps.unwrap_or(default_taps).clamp(1, 64);
        let mut entry = [first, layers, filter, taps, 0, 0, 0, 0];
        for (k, m) in out.maps[first as usize..].iter().take(4).enumerate() {
            entry[4 + k] = m.gpu.split[3].to_bits();
        }
        out.light_shadows[li as usize] = entry;
        next_layer += layers;
        out.layer_size = out.layer_size.max(res);
    }
    out
}

/// The maps of one light, their layers still to assign.
fn light_maps(
    frame: &FrameData,
    light: &LightData,
    li: u32,
    res: u32,
    layers: u32,
    casters: u64,
) -> Vec<PlannedMap> {
    let cam = frame.view.position().as_dvec3();
    let base_key = {
        let mut h = DefaultHasher::new();
        light_hash(light).hash(&mut h);
        casters.hash(&mut h);
        res.hash(&mut h);
        h.finish()
    };
    let key_of = |k: usize, extra: &[f64]| {
        let mut h = DefaultHasher::new();
        base_key.hash(&mut h);
        k.hash(&mut h);
        for x in extra {
            x.to_bits().hash(&mut h);
        }
        h.finish()
    };
    let pos = light.position.as_dvec3();
    let fwd = light.direction.as_dvec3().normalize();
    let range = if light.range.is_finite() {
        light.range as f64
    } else {
        1.0e4
    };
    // Near plane: half way to the nearest caster's bounds, within range * [1e-5, 1e-2].
    let nearest = frame
        .instances
        .iter()
        .enumerate()
        .filter(|&(k, i)| !i.bounds.is_empty() && casts(frame, k))
        .map(|(_, i)| {
            light
                .position
                .clamp(i.bounds.min, i.bounds.max)
                .distance(light.position) as f64
        })
        .fold(f64::INFINITY, f64::min);
    let near = (0.5 * nearest).clamp(range * 1e-5, range * 1e-2).max(1e-30);
    // No blocker is nearer the light than the nearest caster: in a frustum whose sides
    // reach `tan_half`, its depth is at least its distance times the cosine of the
    // half-diagonal. PCSS searches for blockers only from there on.
    let nearest_depth = |tan_half: f64| {
        let d = nearest / (1.0 + 2.0 * tan_half * tan_half).sqrt();
        if d.is_finite() { d as f32 } else { 0.0 }
    };
    let radius = light.radius.max(0.0);
    let mut maps = Vec::new();
    let mut push =
        |name: String, clip_from_world: DMat4, params: [f32; 4], split: [f32; 4], key| {
            let empty = !frustum_has_caster(frame, &clip_from_world);
            maps.push(PlannedMap {
                light: li,
                name,
                resolution: res,
                layer: 0,
                clip_from_world,
                gpu: GpuShadowMap {
                    clip_from_camera: (clip_from_world * DMat4::from_translation(cam))
                        .as_mat4()
                        .to_cols_array_2d(),
                    viewport: [0.0; 4],
                    params,
                    split,
                },
                key,
                empty,
            });
        };
    match (light.ty, layers) {
        (LightType::Spot, 1) => {
            let (_, up) = basis(fwd);
            let half = (light.cos_outer.clamp(-1.0, 1.0).acos() as f64).max(1e-3);
            let tan_half = half.tan() * (1.0 + 4.0 / res as f64);
            let m = perspective(pos, fwd, up, tan_half, near);
            let params = [
                0.0,
                near as f32,
                (2.0 * tan_half / res as f64) as f32,
                radius,
            ];
            let split = [nearest_depth(tan_half), 0.0, 0.0, 0.0];
            push("spot".into(), m, params, split, key_of(0, &[]));
        }
        (LightType::Directional, _) => {
            for (k, c) in cascades(frame, fwd, res, layers).into_iter().enumerate() {
                let params = [1.0, 0.0, c.texel as f32, 0.0];
                let key = key_of(k, &c.key);
                push(
                    format!("cascade {k}"),
                    c.clip_from_world,
                    params,
                    [0.0, 0.0, 0.0, c.split],
                    key,
                );
            }
        }
        _ => {
            let tan_half = res as f64 / (res as f64 - 2.0 * FACE_OVERLAP_TEXELS).max(1.0);
            for (k, (f, up, name)) in FACES.iter().enumerate() {
                let m = perspective(pos, *f, *up, tan_half, near);
                let params = [
                    0.0,
                    near as f32,
                    (2.0 * tan_half / res as f64) as f32,
                    radius,
                ];
                let split = [nearest_depth(tan_half), 0.0, 0.0, 0.0];
                push((*name).into(), m, params, split, key_of(k, &[]));
            }
        }
    }
    maps
}

struct Cascade {
    clip_from_world: DMat4,
    texel: f64,
    /// View depth up to which this cascade is used.
    split: f32,
    /// What besides the light and casters decides its contents.
    key: [f64; 6],
}

/// Cascades from the nearest to the farthest scene bounds: practical splits, each fitted to the
/// bounding sphere of its frustum slice (radius rounded up to a 1/16 octave step) and
/// snapped to whole texels in the light's basis.
fn cascades(frame: &FrameData, fwd: DVec3, res: u32, count: u32) -> Vec<Cascade> {
    let v = &frame.view;
    // The depth span from distances to the scene's bounds, which turning the camera does
    // not change (the visible depth range would, and with it every split and texel).
    let eye = v.position();
    let (mut near_d, mut far_d) = (f32::INFINITY, 0.0f32);
    for i in frame.instances.iter().filter(|i| !i.bounds.is_empty()) {
        let b = &i.bounds;
        near_d = near_d.min(eye.clamp(b.min, b.max).distance(eye));
        let far_corner = Vec3::select(eye.cmplt(b.center()), b.max, b.min);
        far_d = far_d.max(far_corner.distance(eye));
    }
    let tan_y = (v.yfov as f64 * 0.5).tan();
    let aspect = v.width.max(1) as f64 / v.height.max(1) as f64;
    let k2 = tan_y * tan_y * (1.0 + aspect * aspect);
    // A point at distance d in the view has depth at least d times the cosine of the
    // half diagonal, so nothing visible is nearer than this.
    let n = (v.near as f64)
        .max(near_d as f64 * 0.99 / (1.0 + k2).sqrt())
        .max(1e-4);
    // Round the far end up to a quarter octave so it does not move every frame.
    let far_raw = (far_d as f64).max(n * 2.0);
    let f = 2f64.powf((far_raw.log2() * 4.0).ceil() / 4.0);
    let cam = v.position().as_dvec3();
    let view_fwd = v
        .world_from_view
        .transform_vector3(Vec3::NEG_Z)
        .as_dvec3()
        .normalize();
    let (right, up) = basis(fwd);
    // Depth extent along the light: every caster's bounds.
    let mut zmin = f64::INFINITY;
    for (k, i) in frame.instances.iter().enumerate() {
        let b = &i.bounds;
        if b.is_empty() || !casts(frame, k) {
            continue;
        }
        for c in 0..8 {
            let p = DVec3::new(
                if c & 1 == 0 { b.min.x } else { b.max.x } as f64,
                if c & 2 == 0 { b.min.y } else { b.max.y } as f64,
                if c & 4 == 0 { b.min.z } else { b.max.z } as f64,
            );
            let z = p.dot(fwd);
            zmin = zmin.min(z);
        }
    }
    let lambda = 0.8;
    let split = |i: u32| {
        let t = i as f64 / count as f64;
        lambda * n * (f / n).powf(t) + (1.0 - lambda) * (n + (f - n) * t)
    };
    (0..count)
        .map(|i| {
            let (a, b) = (if i == 0 { n } else { split(i) }, split(i + 1));
            let zc = ((a + b) * (1.0 + k2) * 0.5).min(b);
            let r2 = ((zc - a).powi(2) + a * a * k2).max((b - zc).powi(2) + b * b * k2);
            let r_raw = r2.sqrt();
            let r = 2f64.powf((r_raw.log2() * 16.0).ceil() / 16.0) * (1.0 + 4.0 / res as f64);
            let texel = 2.0 * r / res as f64;
            let centre = cam + view_fwd * zc;
            let cu = (centre.dot(right) / texel).round() * texel;
            let cv = (centre.dot(up) / texel).round() * texel;
            let cz = centre.dot(fwd);
            let o = right * cu + up * cv + fwd * cz;
            // Depth: from the nearest caster (towards the light) to the sphere's far side.
            let z_near = zmin.min(cz - r) - texel;
            let z_far = (cz + r).max(z_near + texel);
            let depth = z_far - z_near;
            let row = |v: DVec3, s: f64| DVec4::new(v.x * s, v.y * s, v.z * s, -v.dot(o) * s);
            let zf = z_far - cz;
            let m = rows(
                row(right, 1.0 / r),
                row(up, 1.0 / r),
                DVec4::new(
                    -fwd.x / depth,
                    -fwd.y / depth,
                    -fwd.z / depth,
                    (zf + fwd.dot(o)) / depth,
                ),
                DVec4::new(0.0, 0.0, 0.0, 1.0),
            );
            Cascade {
                clip_from_world: m,
                texel,
                split: b as f32,
                key: [cu, cv, cz, r, z_near, z_far],
            }
        })
        .collect()
}

/// The shadow-map array, the depth pipeline and the resources the lighting passes bind.
#[derive(Debug)]
pub struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    /// Alpha-tested casters: `ALPHA_MASK`, group 1 the instance material group; built on
    /// first use.
    masked: Option<(wgpu::RenderPipeline, wgpu::BindGroupLayout)>,
    /// Per material: its material group, keyed by `SceneGpu::bindings_version`.
    material_groups: Option<(u64, Vec<wgpu::BindGroup>)>,
    casters: GrowableBuffer,
    casters_key: Option<(u64, usize, u64)>,
    /// (mesh, first instance, count, alpha-tested material) runs of the caster buffer,
    /// the opaque ones first.
    caster_draws: Vec<(u32, u32, u32, Option<u32>)>,
    views: wgpu::Buffer,
    views_capacity: u32,
    group: Option<(u64, wgpu::BindGroup)>,
    group_version: u64,
    atlas: wgpu::Texture,
    atlas_view: wgpu::TextureView,
    layer_views: Vec<wgpu::TextureView>,
    layer_size: u32,
    /// Per layer: the key of the map it holds.
    held: Vec<Option<u64>>,
    pub linear: wgpu::Sampler,
    pub maps: GrowableBuffer,
    pub light_shadows: GrowableBuffer,
    /// Bumped when the array or a buffer the lighting passes bind is recreated.
    pub version: u64,
    max_layer_size: u32,
    max_layers: u32,
}

const VIEW_STRIDE: u64 = 256;

/// How casters write a map: reverse-Z, nearer wins.
fn caster_depth() -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: SHADOW_FORMAT,
        depth_write_enabled: Some(true),
        depth_compare: Some(wgpu::CompareFunction::Greater),
        stencil: Default::default(),
        bias: Default::default(),
    }
}

impl ShadowPass {
    pub fn new(device: &wgpu::Device) -> ShadowPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadows.depth"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: true,
                        min_binding_size: wgpu::BufferSize::new(size_of::<GpuShadowView>() as u64),
                    },
                    count: None,
                },
                super::storage_entry(1, wgpu::ShaderStages::VERTEX),
            ],
        });
        let module = create_module(device, &VARIANT);
        let pl = super::pipeline_layout(device, VARIANT.path, &[&layout]);
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(VARIANT.path),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: VERTEX_STRIDE,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3],
                })],
            },
            // Two-sided casters, as the reference's geometry is.
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(caster_depth()),
            multisample: wgpu::MultisampleState::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let sampler = |label, filter| {
            device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some(label),
                address_mode_u: wgpu::AddressMode::ClampToEdge,
                address_mode_v: wgpu::AddressMode::ClampToEdge,
                mag_filter: filter,
                min_filter: filter,
                // Reverse-Z: lit where the receiver is at least as near the light.
                compare: Some(wgpu::CompareFunction::GreaterEqual),
                ..Default::default()
            })
        };
        let storage = wgpu::BufferUsages::STORAGE;
        let (atlas, atlas_view, layer_views) = Self::array(device, 1, 1);
        let limits = device.limits();
        ShadowPass {
            pipeline,
            layout,
            casters: GrowableBuffer::new(device, "shadow casters", storage),
            casters_key: None,
            caster_draws: Vec::new(),
            masked: None,
            material_groups: None,
            views: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadow views"),
                size: VIEW_STRIDE,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            views_capacity: 1,
            group: None,
            group_version: 0,
            atlas,
            atlas_view,
            layer_views,
            layer_size: 1,
            held: vec![None],
            linear: sampler("shadow pcf", wgpu::FilterMode::Linear),
            maps: GrowableBuffer::new(device, "shadow maps", storage),
            light_shadows: GrowableBuffer::new(device, "light shadows", storage),
            max_layer_size: limits.max_texture_dimension_2d,
            max_layers: limits.max_texture_array_layers,
            version: 1,
        }
    }

    fn array(
        device: &wgpu::Device,
        size: u32,
        layers: u32,
    ) -> (wgpu::Texture, wgpu::TextureView, Vec<wgpu::TextureView>) {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow maps"),
            size: wgpu::Extent3d {
                width: size,
                height: size,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: SHADOW_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let all = texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let layer_views = (0..layers)
            .map(|l| {
                texture.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: l,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        (texture, all, layer_views)
    }

    /// The whole array, as the lighting passes sample it.
    pub fn atlas_view(&self) -> &wgpu::TextureView {
        &self.atlas_view
    }

    /// The frame's shadow plan for this device's limits.
    pub fn plan(&self, frame: &FrameData) -> ShadowPlan {
        plan(frame, self.max_layer_size, self.max_layers)
    }

    /// Writes the tables the lighting passes read (every frame: they are small) and
    /// renders the maps whose layer does not already hold them. Returns the stats of
    /// every planned map, the bytes uploaded and whether any map was drawn.
    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) -> (Vec<ShadowMapStats>, u64) {
        let mut bytes = 0u64;
        let layers = cx.plan.shadows.maps.len().max(1) as u32;
        let size = cx.plan.shadows.layer_size.max(1);
        if size != self.layer_size || layers > self.layer_views.len() as u32 {
            let (t, v, l) = Self::array(cx.device, size, layers.max(self.layer_views.len() as u32));
            self.atlas = t;
            self.atlas_view = v;
            self.layer_views = l;
            self.layer_size = size;
            self.held = vec![None; self.layer_views.len()];
            self.version += 1;
        }
        // Lighting tables.
        let mut gpu: Vec<GpuShadowMap> = cx
            .plan
            .shadows
            .maps
            .iter()
            .map(|m| {
                let mut g = m.gpu;
                let share = m.resolution as f32 / size as f32;
                g.viewport = [
                    share,
                    share,
                    m.layer as f32,
                    if m.empty { 0.0 } else { m.resolution as f32 },
                ];
                g
            })
            .collect();
        if gpu.is_empty() {
            gpu.push(bytemuck::Zeroable::zeroed());
        }
        let grew = self
            .maps
            .write(cx.device, cx.queue, bytemuck::cast_slice(&gpu))
            | self.light_shadows.write(
                cx.device,
                cx.queue,
                bytemuck::cast_slice(&cx.plan.shadows.light_shadows),
            );
        if grew {
            self.version += 1;
        }
        bytes += (gpu.len() * size_of::<GpuShadowMap>() + cx.plan.shadows.light_shadows.len() * 32)
            as u64;

        // Casters: every instance, visible or not, grouped by mesh.
        let key = (
            cx.plan.frame.instances_generation,
            std::sync::Arc::as_ptr(&cx.plan.frame.instances) as usize,
            cx.scene.bindings_version,
        );
        let masked_material = |i: usize| {
            let m = cx.plan.frame.instances[i]
                .material
                .0
                .min(cx.scene.material_count.saturating_sub(1));
            cx.scene
                .material_kinds
                .get(m as usize)
                .is_some_and(|k| k.masked)
                .then_some(m)
        };
        if self.casters_key != Some(key) {
            // Blended instances cast no shadow (the reference's shadow rays pass them).
            let blended = |i: usize| {
                let m = cx.plan.frame.instances[i]
                    .material
                    .0
                    .min(cx.scene.material_count.saturating_sub(1));
                cx.scene
                    .material_kinds
                    .get(m as usize)
                    .is_some_and(|k| k.blended)
            };
            let mut order: Vec<usize> = (0..cx.plan.frame.instances.len())
                .filter(|&i| (cx.plan.frame.instances[i].mesh.0 as usize) < cx.scene.meshes.len())
                .filter(|&i| !blended(i))
                .collect();
            order.sort_by_key(|&i| (masked_material(i), cx.plan.frame.instances[i].mesh.0, i));
            self.caster_draws.clear();
            let mut data: Vec<[[f32; 4]; 4]> = Vec::with_capacity(order.len().max(1));
            for (slot, &i) in order.iter().enumerate() {
                let inst = &cx.plan.frame.instances[i];
                let masked = masked_material(i);
                data.push(inst.world.to_cols_array_2d());
                match self.caster_draws.last_mut() {
                    Some(d) if d.0 == inst.mesh.0 && d.3 == masked => d.2 += 1,
                    _ => self
                        .caster_draws
                        .push((inst.mesh.0, slot as u32, 1, masked)),
                }
            }
            if data.is_empty() {
                data.push([[0.0; 4]; 4]);
            }
            if self
                .casters
                .write(cx.device, cx.queue, bytemuck::cast_slice(&data))
            {
                self.group = None;
            }
            bytes += (data.len() * 64) as u64;
            self.casters_key = Some(key);
        }

        // Which maps to draw.
        let mut stats = Vec::new();
        let mut draw: Vec<&PlannedMap> = Vec::new();
        for m in &cx.plan.shadows.maps {
            let (state, reason) = if m.empty {
                (
                    ShadowMapState::Skipped,
                    Some(
                        "no shadow caster in this map's frustum: everything it covers is lit"
                            .into(),
                    ),
                )
            } else if cx.plan.frame.view.settings.shadows.cache
                && self.held[m.layer as usize] == Some(m.key)
            {
                (
                    ShadowMapState::Reused,
                    Some("the light and the casters in its volume are unchanged".into()),
                )
            } else {
                draw.push(m);
                (ShadowMapState::Rendered, None)
            };
            stats.push(ShadowMapStats {
                light: m.light,
                map: m.name.clone(),
                resolution: m.resolution,
                state,
                reason,
            });
        }
        stats.extend(cx.plan.shadows.skipped.iter().cloned());
        if draw.is_empty() {
            return (stats, bytes);
        }
        if draw.len() as u32 > self.views_capacity {
            self.views_capacity = (draw.len() as u32).next_power_of_two();
            self.views = cx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadow views"),
                size: VIEW_STRIDE * self.views_capacity as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.group = None;
        }
        let cam = cx.plan.frame.view.position();
        let mut data = vec![0u8; VIEW_STRIDE as usize * draw.len()];
        for (k, m) in draw.iter().enumerate() {
            let v = GpuShadowView {
                clip_from_camera: m.gpu.clip_from_camera,
                camera: cam.extend(0.0).to_array(),
            };
            let o = k * VIEW_STRIDE as usize;
            data[o..o + size_of::<GpuShadowView>()].copy_from_slice(bytemuck::bytes_of(&v));
        }
        cx.queue.write_buffer(&self.views, 0, &data);
        bytes += data.len() as u64;
        if self.group.is_none() {
            self.group_version += 1;
            let group = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("shadows.depth"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &self.views,
                            offset: 0,
                            size: wgpu::BufferSize::new(size_of::<GpuShadowView>() as u64),
                        }),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: self.casters.buffer.as_entire_binding(),
                    },
                ],
            });
            self.group = Some((self.group_version, group));
        }
        if self.caster_draws.iter().any(|d| d.3.is_some()) {
            self.prepare_masked(cx.device, cx.scene);
        }
        let group = &self.group.as_ref().expect("built above").1;
        let span = cx.timer.span_slot("shadows");
        let last = draw.len() - 1;
        for (k, m) in draw.iter().enumerate() {
            // Middle passes write no timestamp (wgpu wants at least one index per set).
            let timestamps = span.filter(|_| k == 0 || k == last).map(|(qs, s)| {
                wgpu::RenderPassTimestampWrites {
                    query_set: qs,
                    beginning_of_pass_write_index: (k == 0).then_some(s * 2),
                    end_of_pass_write_index: (k == last).then_some(s * 2 + 1),
                }
            });
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("shadow map"),
                color_attachments: &[],
                depth_stencil_attachment: Some(super::cleared_depth(
                    &self.layer_views[m.layer as usize],
                )),
                timestamp_writes: timestamps,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_viewport(0.0, 0.0, m.resolution as f32, m.resolution as f32, 0.0, 1.0);
            pass.set_scissor_rect(0, 0, m.resolution, m.resolution);
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, group, &[(k as u64 * VIEW_STRIDE) as u32]);
            let mut opaque = true;
            for &(mesh, first, count, masked) in &self.caster_draws {
                let mesh = &cx.scene.meshes[mesh as usize];
                if mesh.index_count == 0 {
                    continue;
                }
                if let (Some(m), Some((pipeline, _)), Some((_, groups))) =
                    (masked, &self.masked, &self.material_groups)
                {
                    let Some(g) = groups.get(m as usize) else {
                        continue;
                    };
                    if opaque {
                        pass.set_pipeline(pipeline);
                        pass.set_bind_group(0, group, &[(k as u64 * VIEW_STRIDE) as u32]);
                        opaque = false;
                    }
                    pass.set_bind_group(1, g, &[]);
                }
                pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..mesh.index_count, 0, first..first + count);
            }
            drop(pass);
            self.held[m.layer as usize] = Some(m.key);
        }
        (stats, bytes)
    }
}

impl ShadowPass {
    /// The alpha-tested caster pipeline and the material groups it binds.
    fn prepare_masked(&mut self, device: &wgpu::Device, scene: &SceneGpu) {
        let (_, material_layout) = self.masked.get_or_insert_with(|| {
            let variant = ShaderVariant::new(VARIANT.path, &["ALPHA_MASK"]);
            let material_layout = super::gbuffer::material_layout(device);
            let module = create_module(device, &variant);
            let pl =
                super::pipeline_layout(device, VARIANT.path, &[&self.layout, &material_layout]);
            let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("shadows/depth.wgsl[ALPHA_MASK]"),
                layout: Some(&pl),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_masked"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: VERTEX_STRIDE,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        // position at 0, uv at 24 (after the normal)
                        attributes: &[
                            wgpu::VertexAttribute {
                                format: wgpu::VertexFormat::Float32x3,
                                offset: 0,
                                shader_location: 0,
                            },
                            wgpu::VertexAttribute {
                                format: wgpu::VertexFormat::Float32x2,
                                offset: 24,
                                shader_location: 2,
                            },
                        ],
                    })],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(caster_depth()),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_masked"),
                    compilation_options: Default::default(),
                    targets: &[],
                }),
                multiview_mask: None,
                cache: None,
            });
            (pipeline, material_layout)
        });
        if self.material_groups.as_ref().map(|g| g.0) != Some(scene.bindings_version) {
            let sampler = super::gbuffer::base_color_sampler(device);
            let groups = super::gbuffer::material_groups(device, material_layout, &sampler, scene);
            self.material_groups = Some((scene.bindings_version, groups));
        }
    }
}

impl Pass for ShadowPass {
    fn name(&self) -> &'static str {
        "shadows"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let shadows = plan.shadows;
        PassDecl::new()
            .writes([Resource::SHADOW_MAPS])
            .skip_if(plan.lit_skip())
            .skip_if((!shadows.any_requested).then(|| "no light casts shadows".to_string()))
            .skip_if(
                (!shadows.samples())
                    .then(|| "no shadow-casting light needs a map (see shadow_maps)".to_string()),
            )
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let (maps, bytes) = self.run(cx);
        cx.stats.upload_bytes += bytes;
        cx.stats.shadow_maps = maps;
    }
}
