//! Forward lighting, one additive pass per light: a depth pre-pass, then a base pass
//! (emissive and ambient light, depth test Equal) and, for every light, the visible
//! objects whose bounds its volume touches, shaded for that light alone and added by
//! blending. Consecutive lights' draws that share mesh and material are batched into
//! one instanced draw, the light being per instance (`ids.y`).
//!
//! Adds go into the f32 [`Accumulation`] target where the adapter blends it (the f16
//! HDR target otherwise), resolved into HDR once.

use super::Variants;
use super::accumulate::{ACCUMULATION_FORMAT, Accumulation};
use super::forward::{ForwardBindings, ForwardSky, begin_instance_pass, clear_color};
use super::forward_lists::{ListInputs, drawable, frame_lists, push_draw};
use super::gbuffer::{
    depth_state, draw_instances, for_kind, instance_pipelines, kind_table, prepare_kinds,
};
use crate::frame::FrameData;
use crate::frame::LightingMethod;
use crate::lights::{LightListBuilder, ObjectLightLists};
use crate::render::counters::LightCounters;
use crate::render::gpu_types::GpuInstance;
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::scene_gpu::{Draw, GrowableBuffer, SceneGpu};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::HDR_FORMAT;

pub const PATH: &str = "forward/multipass.wgsl";

/// The pass's instance table and draws: the base section (every visible instance), then
/// per light, in light order, the instances it touches (`ids.y` = the light).
#[derive(Debug, Default)]
pub struct PassDraws {
    pub instances: Vec<GpuInstance>,
    pub base: Vec<Draw>,
    pub lights: Vec<Draw>,
    /// Instances drawn by the light passes: the (object, light) pairs.
    pub light_instances: usize,
}

/// Inverts the per-object lists into per-light draws over the visible instances, each
/// at its level (`levels`, per frame instance; missing: 0) in every pass alike.
pub fn per_light_draws(
    frame: &FrameData,
    lists: &ObjectLightLists,
    mesh_count: usize,
    material_count: u32,
    levels: &[u8],
) -> PassDraws {
    let level = |i: u32| levels.get(i as usize).copied().unwrap_or(0);
    let mesh_of = |i: u32| (frame.instances[i as usize].mesh.0, level(i));
    let mut order = drawable(frame, mesh_count, material_count);
    order.sort_unstable_by_key(|&(i, material, mirrored)| (mirrored, material, mesh_of(i), i));
    let mut out = PassDraws::default();
    let base: Vec<GpuInstance> = order
        .iter()
        .map(|&(i, material, _)| GpuInstance::new(&frame.instances[i as usize].world, material))
        .collect();
    for (slot, &(i, material, mirrored)) in order.iter().enumerate() {
        push_draw(&mut out.base, mesh_of(i), material, mirrored, slot as u32);
    }
    // Counting sort of (light, base slot) pairs by light, slots ascending within each.
    let n_lights = frame.lights.len();
    let mut starts = vec![0u32; n_lights + 1];
    for &(i, _, _) in &order {
        for &l in lists.for_object(i as usize) {
            starts[l as usize + 1] += 1;
        }
    }
    for l in 0..n_lights {
        starts[l + 1] += starts[l];
    }
    let mut fill = starts.clone();
    let mut pairs = vec![0u32; starts[n_lights] as usize];
    for (slot, &(i, _, _)) in order.iter().enumerate() {
        for &l in lists.for_object(i as usize) {
            pairs[fill[l as usize] as usize] = slot as u32;
            fill[l as usize] += 1;
        }
    }
    out.light_instances = pairs.len();
    out.instances = base.clone();
    out.instances.reserve(pairs.len());
    for l in 0..n_lights {
        for &slot in &pairs[starts[l] as usize..starts[l + 1] as usize] {
            let (i, material, mirrored) = order[slot as usize];
            let mut g = base[slot as usize];
            g.ids[1] = l as u32;
            push_draw(
                &mut out.lights,
                mesh_of(i),
                material,
                mirrored,
                out.instances.len() as u32,
            );
            out.instances.push(g);
        }
    }
    out
}

#[derive(Debug)]
struct Pipelines {
    depth: super::gbuffer::InstancePipelines,
    base: super::gbuffer::InstancePipelines,
    light: super::gbuffer::InstancePipelines,
}

#[derive(Debug)]
pub struct MultipassPass {
    view_layout: wgpu::BindGroupLayout,
    bindings: ForwardBindings,
    pipelines: Variants<Pipelines>,
    sky: ForwardSky,
    instances: GrowableBuffer,
    key: Option<ListInputs>,
    base: Vec<Draw>,
    lights: Vec<Draw>,
    version: u64,
    builder: LightListBuilder,
    accumulation: Option<Accumulation>,
}

impl MultipassPass {
    pub fn new(
        device: &wgpu::Device,
        view_layout: &wgpu::BindGroupLayout,
        float32_blendable: bool,
    ) -> MultipassPass {
        MultipassPass {
            view_layout: view_layout.clone(),
            bindings: ForwardBindings::new(device, "multipass.scene", 0),
            pipelines: Variants::default(),
            sky: ForwardSky::default(),
            instances: GrowableBuffer::new(
                device,
                "multipass.instances",
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::VERTEX,
            ),
            key: None,
            base: Vec::new(),
            lights: Vec::new(),
            version: 0,
            builder: LightListBuilder::new(),
            accumulation: Accumulation::new(
                device,
                view_layout,
                float32_blendable,
                "multipass.accumulation",
            ),
        }
    }

    /// Whether the passes accumulate in f32 and a resolve pass runs.
    pub fn resolves(&self) -> bool {
        self.accumulation.is_some()
    }

    /// Instanced draws of the last frame (pre-pass, base and light passes).
    pub fn draw_count(&self) -> usize {
        2 * self.base.len() + self.lights.len()
    }

    fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame: &FrameData,
        scene: &SceneGpu,
        counters: &LightCounters,
    ) -> u64 {
        let key = ListInputs::of(frame, scene);
        let mut bytes = 0;
        if self.key != Some(key) {
            let lists = frame_lists(frame, &mut self.builder);
            let mut d = per_light_draws(
                frame,
                lists,
                scene.meshes.len(),
                scene.material_count,
                &scene.instance_levels,
            );
            if d.instances.is_empty() {
                d.instances.push(bytemuck::Zeroable::zeroed());
            }
            if self
                .instances
                .write(device, queue, bytemuck::cast_slice(&d.instances))
            {
                self.version += 1;
            }
            bytes = (d.instances.len() * size_of::<GpuInstance>()) as u64;
            self.base = d.base;
            self.lights = d.lights;
            self.key = Some(key);
        }
        self.bindings.prepare(
            device,
            scene,
            counters,
            &self.instances.buffer,
            &[],
            self.version,
        );
        bytes
    }

    fn build(
        device: &wgpu::Device,
        layouts: &[&wgpu::BindGroupLayout],
        format: wgpu::TextureFormat,
        flags: &'static [&'static str],
    ) -> Pipelines {
        let variant = ShaderVariant::new(PATH, flags);
        let add = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let equal = || depth_state(wgpu::CompareFunction::Equal, false);
        // Alpha-tested draws discard in the depth pre-pass too, or their holes would
        // hide what is behind them.
        let depth_fragment = flags
            .contains(&"ALPHA_MASK")
            .then_some(("fs_alpha_test", &[][..]));
        Pipelines {
            depth: instance_pipelines(
                device,
                &variant,
                layouts,
                depth_fragment,
                depth_state(wgpu::CompareFunction::Greater, true),
            ),
            base: instance_pipelines(
                device,
                &variant,
                layouts,
                Some(("base_fs", &[Some(format.into())])),
                equal(),
            ),
            light: instance_pipelines(
                device,
                &variant,
                layouts,
                Some((
                    "light_fs",
                    &[Some(wgpu::ColorTargetState {
                        format,
                        blend: Some(wgpu::BlendState {
                            color: add,
                            alpha: add,
                        }),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                )),
                equal(),
            ),
        }
    }

    /// Depth pre-pass, base and per-light passes, and the resolve where there is one.
    /// Returns the bytes uploaded.
    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) -> u64 {
        let bytes = self.prepare(cx.device, cx.queue, cx.plan.frame, cx.scene, cx.counters);
        let (accumulation, format) = match &mut self.accumulation {
            Some(a) => (
                a.view(cx.device, cx.targets, cx.targets.id),
                ACCUMULATION_FORMAT,
            ),
            None => (&cx.targets.hdr().view, HDR_FORMAT),
        };
        let [scene_layout, material_layout] = self.bindings.layouts();
        let layouts = [&self.view_layout, scene_layout, material_layout];
        let flags = cx.plan.flags;
        let key = |kind| super::with_flags(flags, kind);
        prepare_kinds(&mut self.pipelines, cx.scene, key, |f| {
            Self::build(cx.device, &layouts, format, f)
        });
        self.sky
            .prepare(cx.device, &self.view_layout, flags, format);
        let table = kind_table(&self.pipelines, cx.scene, key);
        let p = |k| for_kind(&table, k);

        let ts = cx.timer.pass_writes("depth_prepass");
        {
            let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("depth_prepass"),
                color_attachments: &[],
                depth_stencil_attachment: Some(super::cleared_depth(&cx.targets.depth.view)),
                timestamp_writes: ts,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let groups = self.bindings.bind(&mut pass, cx.view_group);
            draw_instances(&mut pass, cx.scene, &self.base, |k| &p(k).depth, groups);
        }
        let ts = cx.timer.pass_writes("multipass_lights");
        {
            // Depth read-only: tested Equal against the pre-pass.
            let mut pass = begin_instance_pass(
                cx.encoder,
                "multipass_lights",
                accumulation,
                Some(clear_color(cx.plan.flags)),
                &cx.targets.depth.view,
                false,
                ts,
            );
            let groups = self.bindings.bind(&mut pass, cx.view_group);
            draw_instances(&mut pass, cx.scene, &self.base, |k| &p(k).base, groups);
            draw_instances(&mut pass, cx.scene, &self.lights, |k| &p(k).light, groups);
            self.sky.draw(&mut pass, flags, format);
        }
        if let Some(a) = &self.accumulation {
            let ts = cx.timer.pass_writes("multipass_resolve");
            a.resolve(
                cx.encoder,
                "multipass_resolve",
                cx.view_group,
                &cx.targets.hdr().view,
                ts,
            );
        }
        bytes
    }
}

impl Pass for MultipassPass {
    fn name(&self) -> &'static str {
        "multipass"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        plan.forward_decl(LightingMethod::ForwardMultipass)
            .subpass("depth_prepass")
            .subpass("multipass_lights")
            .subpass_unless("multipass_resolve", plan.no_resolve())
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        cx.stats.upload_bytes += self.run(cx);
        cx.stats.draws = self.draw_count() as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::ViewSettings;

    fn arena_frame(lights: usize) -> FrameData {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("assets/scenes/arena_{lights}.gltf"));
        let scene = crate::scene::load_gltf(&path).unwrap();
        FrameData::from_scene(&scene, 320, 180, ViewSettings::default())
    }

    #[test]
    fn every_visible_object_light_pair_is_drawn_once() {
        let frame = arena_frame(256);
        let meshes = frame.assets.meshes.len();
        let materials = frame.assets.materials.len() as u32;
        let d = per_light_draws(&frame, &frame.object_lights, meshes, materials, &[]);
        let n_base: u32 = d.base.iter().map(|x| x.instance_count).sum();
        assert_eq!(n_base as usize, frame.visible.len());
        // Recover (object, light) pairs from the table through the light draws.
        let world_of = |g: &GpuInstance| g.world_from_object;
        let mut drawn = Vec::new();
        for draw in &d.lights {
            for s in draw.first_instance..draw.first_instance + draw.instance_count {
                let g = &d.instances[s as usize];
                let obj = frame
                    .visible
                    .iter()
                    .position(|&i| {
                        GpuInstance::new(&frame.instances[i as usize].world, 0).world_from_object
                            == world_of(g)
                            && frame.instances[i as usize].mesh.0 == draw.mesh
                    })
                    .expect("drawn instance is visible");
                drawn.push((frame.visible[obj], g.ids[1]));
            }
        }
        drawn.sort_unstable();
        let mut expected: Vec<(u32, u32)> = frame
            .visible
            .iter()
            .flat_map(|&i| {
                frame
                    .object_lights
                    .for_object(i as usize)
                    .iter()
                    .map(move |&l| (i, l))
            })
            .collect();
        expected.sort_unstable();
        assert!(!expected.is_empty());
        assert_eq!(drawn, expected);
        assert_eq!(d.light_instances, expected.len());
    }
}
