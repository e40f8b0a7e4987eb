//! Forward lighting with per-object light lists ([`FrameData::object_lights`]): each
//! fragment shades only the lights whose volume touches its object's bounds. Objects are
//! grouped by list length into shader variants specialised for 4, 8, 16 and 32 lights
//! (constant trip counts) and one unbounded loop for longer lists.
//!
//! The pass keeps its own instance table (the scene's, with `ids.yz` = the object's list
//! as first and count in a concatenated light-index buffer), rebuilt only when the
//! visible set, the instances or the lists change.

use super::forward::{ForwardBindings, ForwardSky, begin_instance_pass, clear_color};
use super::gbuffer::{
    depth_state, draw_instances, for_kind, instance_pipelines, kind_table, prepare_kinds,
};
use super::{Variants, lighting_flag_sets};
use crate::frame::FrameData;
use crate::frame::LightingMethod;
use crate::lights::{LightListBuilder, ObjectLightLists};
use crate::math::Aabb;
use crate::render::counters::LightCounters;
use crate::render::gpu_types::GpuInstance;
use crate::render::graph::PassDecl;
use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::scene_gpu::{Draw, GrowableBuffer, SceneGpu};
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::HDR_FORMAT;
use std::ops::Range;
use std::sync::Arc;

pub const PATH: &str = "forward/forward_lists.wgsl";

/// Capacities of the specialised variants; a longer list takes the unbounded loop.
pub const LIST_CAPACITIES: [usize; 4] = [4, 8, 16, 32];
/// Number of variants: the capacities, then unbounded.
pub const VARIANTS: usize = LIST_CAPACITIES.len() + 1;

/// Names of the list variants' shader flags, by variant.
pub const LIST_VARIANT_FLAGS: [&str; VARIANTS] =
    ["LIST_4", "LIST_8", "LIST_16", "LIST_32", "LIST_ANY"];

/// Shader flags of list variant `v` with the lighting flags at index `lighting` of
/// [`lighting_flag_sets`].
pub fn list_flags(v: usize, lighting: usize) -> &'static [&'static str] {
    lighting_flag_sets(Some(LIST_VARIANT_FLAGS[v]))[lighting]
}

/// The variant that shades a list of `len` lights.
pub fn variant_for(len: usize) -> usize {
    LIST_CAPACITIES
        .iter()
        .position(|&c| len <= c)
        .unwrap_or(LIST_CAPACITIES.len())
}

/// The frame's per-object lists, or lists built here when the frame's do not cover its
/// instances (a hand-made `FrameData`).
pub(crate) fn frame_lists<'a>(
    frame: &'a FrameData,
    builder: &'a mut LightListBuilder,
) -> &'a ObjectLightLists {
    if frame.object_lights.len() == frame.instances.len() {
        &frame.object_lights
    } else {
        let bounds: Vec<Aabb> = frame.instances.iter().map(|i| i.bounds).collect();
        builder.rebuild(&bounds, &frame.lights)
    }
}

/// The visible opaque instances the scene can draw: (instance index, clamped material,
/// mirrored). Blended ones are the transparency pass's.
pub(crate) fn drawable(
    frame: &FrameData,
    mesh_count: usize,
    material_count: u32,
) -> Vec<(u32, u32, bool)> {
    frame
        .visible
        .iter()
        .filter_map(|&i| {
            let inst = &frame.instances[i as usize];
            let material = inst.material.0.min(material_count.saturating_sub(1));
            let blended = frame
                .assets
                .materials
                .get(material as usize)
                .is_some_and(|m| m.is_blended());
            ((inst.mesh.0 as usize) < mesh_count && !blended)
                .then(|| (i, material, inst.world.determinant() < 0.0))
        })
        .collect()
}

/// Appends instance `slot` of the table to `draws`, extending the last draw when it is
/// the same mesh, level, material and winding and `slot` directly follows it.
pub(crate) fn push_draw(
    draws: &mut Vec<Draw>,
    (mesh, lod): (u32, u8),
    material: u32,
    mirrored: bool,
    slot: u32,
) {
    if let Some(d) = draws.last_mut()
        && d.mesh == mesh
        && d.lod == lod as u32
        && d.material == material
        && d.mirrored == mirrored
        && d.first_instance + d.instance_count == slot
    {
        d.instance_count += 1;
        return;
    }
    draws.push(Draw {
        mirrored,
        mesh,
        lod: lod as u32,
        material,
        first_instance: slot,
        instance_count: 1,
    });
}

/// The pass's instance table, light indices and draws, grouped by variant.
#[derive(Debug, Default)]
pub struct ListDraws {
    /// `ids` = material, first light index, light count.
    pub instances: Vec<GpuInstance>,
    pub light_indices: Vec<u32>,
    pub draws: Vec<Draw>,
    /// `draws[ranges[v]]` are shaded by variant `v`.
    pub ranges: [Range<usize>; VARIANTS],
}

/// Groups the visible instances by the variant their list needs, then by winding,
/// material, mesh and level (`levels`, per frame instance; missing: 0), as few draws
/// as that allows.
pub fn group_by_variant(
    frame: &FrameData,
    lists: &ObjectLightLists,
    mesh_count: usize,
    material_count: u32,
    levels: &[u8],
) -> ListDraws {
    let mut order: Vec<(usize, bool, u32, (u32, u8), u32)> =
        drawable(frame, mesh_count, material_count)
            .into_iter()
            .map(|(i, material, mirrored)| {
                let inst = &frame.instances[i as usize];
                let v = variant_for(lists.for_object(i as usize).len());
                let level = levels.get(i as usize).copied().unwrap_or(0);
                (v, mirrored, material, (inst.mesh.0, level), i)
            })
            .collect();
    order.sort_unstable();
    let mut out = ListDraws::default();
    let mut draw_variant = Vec::new();
    for (slot, &(v, mirrored, material, mesh, i)) in order.iter().enumerate() {
        let list = lists.for_object(i as usize);
        let mut g = GpuInstance::new(&frame.instances[i as usize].world, material);
        g.ids[1] = out.light_indices.len() as u32;
        g.ids[2] = list.len() as u32;
        out.light_indices.extend_from_slice(list);
        out.instances.push(g);
        // A new variant starts a new draw even when mesh and material repeat.
        if draw_variant.last() != Some(&v) {
            out.draws.push(Draw {
                mirrored,
                mesh: mesh.0,
                lod: mesh.1 as u32,
                material,
                first_instance: slot as u32,
                instance_count: 1,
            });
        } else {
            push_draw(&mut out.draws, mesh, material, mirrored, slot as u32);
        }
        draw_variant.resize(out.draws.len(), v);
    }
    for (v, range) in out.ranges.iter_mut().enumerate() {
        let start = draw_variant.partition_point(|&w| w < v);
        *range = start..draw_variant.partition_point(|&w| w <= v);
    }
    out
}

/// What a pass's instance table built from the per-object lists depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ListInputs([u64; 7]);

impl ListInputs {
    pub fn of(frame: &FrameData, scene: &SceneGpu) -> ListInputs {
        ListInputs([
            frame.instances_generation,
            Arc::as_ptr(&frame.visible) as usize as u64,
            frame.visible.len() as u64,
            frame.object_lights_generation,
            Arc::as_ptr(&frame.object_lights) as usize as u64,
            scene.bindings_version,
            scene.levels_version,
        ])
    }
}

#[derive(Debug)]
pub struct ForwardListsPass {
    view_layout: wgpu::BindGroupLayout,
    /// The forward bindings plus the light indices at 6.
    bindings: ForwardBindings,
    pipelines: Variants<super::gbuffer::InstancePipelines>,
    sky: ForwardSky,
    instances: GrowableBuffer,
    light_indices: GrowableBuffer,
    key: Option<ListInputs>,
    draws: Vec<Draw>,
    ranges: [Range<usize>; VARIANTS],
    /// Bumped when one of this pass's buffers is reallocated.
    version: u64,
    builder: LightListBuilder,
}

impl ForwardListsPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> ForwardListsPass {
        let storage = wgpu::BufferUsages::STORAGE;
        ForwardListsPass {
            view_layout: view_layout.clone(),
            bindings: ForwardBindings::new(device, "forward_lists.scene", 1),
            pipelines: Variants::default(),
            sky: ForwardSky::default(),
            instances: GrowableBuffer::new(
                device,
                "forward_lists.instances",
                storage | wgpu::BufferUsages::VERTEX,
            ),
            light_indices: GrowableBuffer::new(device, "forward_lists.light_indices", storage),
            key: None,
            draws: Vec::new(),
            ranges: Default::default(),
            version: 0,
            builder: LightListBuilder::new(),
        }
    }

    /// Instanced draws of the last frame.
    pub fn draw_count(&self) -> usize {
        self.draws.len()
    }

    /// Rebuilds the instance table when its inputs changed; returns the bytes uploaded.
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
            let mut d = group_by_variant(
                frame,
                lists,
                scene.meshes.len(),
                scene.material_count,
                &scene.instance_levels,
            );
            if d.instances.is_empty() {
                d.instances.push(bytemuck::Zeroable::zeroed());
            }
            if d.light_indices.is_empty() {
                d.light_indices.push(0);
            }
            let a = self
                .instances
                .write(device, queue, bytemuck::cast_slice(&d.instances));
            let b = self
                .light_indices
                .write(device, queue, bytemuck::cast_slice(&d.light_indices));
            self.version += (a || b) as u64;
            bytes =
                (d.instances.len() * size_of::<GpuInstance>() + d.light_indices.len() * 4) as u64;
            self.draws = d.draws;
            self.ranges = d.ranges;
            self.key = Some(key);
        }
        self.bindings.prepare(
            device,
            scene,
            counters,
            &self.instances.buffer,
            &[&self.light_indices.buffer],
            self.version,
        );
        bytes
    }

    /// Clears depth and HDR and shades the visible objects, each with its own lights.
    /// Returns the bytes uploaded.
    #[allow(clippy::too_many_arguments)]
    fn run(&mut self, cx: &mut PassContext<'_>) -> u64 {
        let timestamps = cx.timer.pass_writes("forward_lists");
        let bytes = self.prepare(cx.device, cx.queue, cx.plan.frame, cx.scene, cx.counters);
        let lighting = lighting_flag_sets(None)
            .iter()
            .position(|f| *f == cx.plan.flags)
            .expect("cx.plan.flags come from LightingFlags::names");
        let [scene_layout, material_layout] = self.bindings.layouts();
        let layouts = [&self.view_layout, scene_layout, material_layout];
        self.sky
            .prepare(cx.device, &self.view_layout, cx.plan.flags, HDR_FORMAT);
        let mut pass = begin_instance_pass(
            cx.encoder,
            "forward_lists",
            &cx.targets.hdr().view,
            Some(clear_color(cx.plan.flags)),
            &cx.targets.depth.view,
            true,
            timestamps,
        );
        let groups = self.bindings.bind(&mut pass, cx.view_group);
        for (v, range) in self.ranges.iter().enumerate() {
            if range.is_empty() {
                continue;
            }
            let flags = list_flags(v, lighting);
            let key = |kind| super::with_flags(flags, kind);
            prepare_kinds(&mut self.pipelines, cx.scene, key, |f| {
                instance_pipelines(
                    cx.device,
                    &ShaderVariant::new(PATH, f),
                    &layouts,
                    Some(("fs", &[Some(HDR_FORMAT.into())])),
                    depth_state(wgpu::CompareFunction::Greater, true),
                )
            });
            let table = kind_table(&self.pipelines, cx.scene, key);
            draw_instances(
                &mut pass,
                cx.scene,
                &self.draws[range.clone()],
                |k| for_kind(&table, k),
                groups,
            );
        }
        self.sky.draw(&mut pass, cx.plan.flags, HDR_FORMAT);
        drop(pass);
        bytes
    }
}

impl Pass for ForwardListsPass {
    fn name(&self) -> &'static str {
        "forward_lists"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        plan.forward_decl(LightingMethod::ForwardLists)
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        cx.stats.upload_bytes += self.run(cx);
        cx.stats.draws = self.draw_count() as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_cover_every_length() {
        assert_eq!(variant_for(0), 0);
        assert_eq!(variant_for(4), 0);
        assert_eq!(variant_for(5), 1);
        assert_eq!(variant_for(32), 3);
        assert_eq!(variant_for(33), 4);
        assert_eq!(variant_for(100_000), 4);
    }

    #[test]
    fn instances_carry_their_object_lists_grouped_by_variant() {
        use crate::frame::ViewSettings;
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/arena_256.gltf");
        let scene = crate::scene::load_gltf(&path).unwrap();
        let frame = FrameData::from_scene(&scene, 320, 180, ViewSettings::default());
        let lists = &frame.object_lights;
        let d = group_by_variant(
            &frame,
            lists,
            frame.assets.meshes.len(),
            frame.assets.materials.len() as u32,
            &[],
        );
        assert_eq!(d.instances.len(), frame.visible.len());
        let mut used = 0;
        for (v, range) in d.ranges.iter().enumerate() {
            used += !range.is_empty() as usize;
            for draw in &d.draws[range.clone()] {
                for s in draw.first_instance..draw.first_instance + draw.instance_count {
                    let g = &d.instances[s as usize];
                    let (first, len) = (g.ids[1] as usize, g.ids[2] as usize);
                    assert_eq!(variant_for(len), v);
                    // The slice is one visible object's list, and that object's mesh.
                    let obj = frame
                        .visible
                        .iter()
                        .find(|&&i| {
                            GpuInstance::new(&frame.instances[i as usize].world, 0)
                                .world_from_object
                                == g.world_from_object
                        })
                        .unwrap();
                    assert_eq!(frame.instances[*obj as usize].mesh.0, draw.mesh);
                    assert_eq!(
                        &d.light_indices[first..first + len],
                        lists.for_object(*obj as usize)
                    );
                }
            }
        }
        assert!(used >= 3, "the arena exercises several variants ({used})");
    }

    #[test]
    fn lighting_flag_order_matches() {
        for (li, flags) in lighting_flag_sets(None).iter().enumerate() {
            for v in 0..VARIANTS {
                let f = list_flags(v, li);
                assert_eq!(&f[..f.len() - 1], *flags);
                assert_eq!(f[f.len() - 1], LIST_VARIANT_FLAGS[v]);
            }
        }
    }
}
