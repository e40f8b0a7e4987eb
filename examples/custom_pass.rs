//! A game's own pass in lamplight's frame graph: depth fog over the lit HDR image,
//! added after lighting with one call. It declares that it reads the HDR image and the
//! G-buffer depth and writes HDR; the graph gives it the lit image, a second HDR
//! texture to write, and keeps the tonemap pass (which now reads the fogged image).
//!
//! `cargo run --release --example custom_pass` writes `out/custom_pass.png`.

use lamplight::frame::{FrameData, ViewSettings};
use lamplight::render::graph::pass::{FramePlan, Pass, PassContext};
use lamplight::render::graph::{InsertPoint, PassDecl, Resource};
use lamplight::render::{GpuContext, HeadlessRenderer};
use std::path::Path;

const SHADER: &str = r#"
struct Fog {
    color: vec4<f32>,
    // x: the camera's near plane, y: where fog starts (view depth), z: density per unit
    params: vec4<f32>,
}

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var depth: texture_depth_2d;
@group(0) @binding(2) var<uniform> fog: Fog;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

@fragment
fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(pos.xy);
    let c = textureLoad(hdr, p, 0);
    let d = textureLoad(depth, p, 0);
    // Reverse-Z with an infinite far plane: depth = near / view depth; 0 is the sky.
    if d <= 0.0 {
        return c;
    }
    let beyond = max(fog.params.x / d - fog.params.y, 0.0);
    let f = 1.0 - exp(-beyond * fog.params.z);
    return vec4<f32>(mix(c.rgb, fog.color.rgb, f), c.a);
}
"#;

/// Exponential fog past `start` (view depth), in linear radiance.
#[derive(Debug)]
pub struct DepthFog {
    pub start: f32,
    pub density: f32,
    pub color: [f32; 3],
    gpu: Option<FogGpu>,
}

#[derive(Debug)]
struct FogGpu {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    uniform: wgpu::Buffer,
}

impl DepthFog {
    pub fn new(start: f32, density: f32, color: [f32; 3]) -> DepthFog {
        DepthFog {
            start,
            density,
            color,
            gpu: None,
        }
    }

    fn build(device: &wgpu::Device) -> FogGpu {
        let texture = |binding, sample_type| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type,
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("depth fog"),
            entries: &[
                texture(0, wgpu::TextureSampleType::Float { filterable: false }),
                texture(1, wgpu::TextureSampleType::Depth),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("depth fog"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("depth fog"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("depth fog"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::TextureFormat::Rgba16Float.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth fog"),
            size: 32,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        FogGpu {
            pipeline,
            layout,
            uniform,
        }
    }
}

impl Pass for DepthFog {
    fn name(&self) -> &'static str {
        "depth_fog"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        PassDecl::new()
            .reads([Resource::HDR, Resource::DEPTH])
            .writes([Resource::HDR])
            .skip_if(plan.lit_skip())
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let gpu = self.gpu.get_or_insert_with(|| Self::build(cx.device()));
        let [r, g, b] = self.color;
        let params = [r, g, b, 1.0, cx.view().near, self.start, self.density, 0.0];
        cx.queue()
            .write_buffer(&gpu.uniform, 0, bytemuck::cast_slice(&params));
        let (Some(hdr), Some(depth), Some((out, _))) = (
            cx.read(Resource::HDR),
            cx.read(Resource::DEPTH),
            cx.write(Resource::HDR),
        ) else {
            return;
        };
        let group = cx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("depth fog"),
            layout: &gpu.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(hdr),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(depth),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: gpu.uniform.as_entire_binding(),
                },
            ],
        });
        let out = out.clone();
        let (encoder, timestamps) = cx.encoder_timed("depth_fog");
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("depth fog"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &out,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: timestamps,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&gpu.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// The arena with 64 lights, as the demo shows it.
pub fn arena_frame(width: u32, height: u32) -> FrameData {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/arena_64.gltf");
    let scene = lamplight::scene::load_gltf(&path).expect("the arena ships with lamplight");
    FrameData::from_scene(&scene, width, height, ViewSettings::default())
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ctx = GpuContext::headless()?;
    let mut r = HeadlessRenderer::new(&ctx);
    r.renderer.add_pass(
        InsertPoint::AfterLighting,
        Box::new(DepthFog::new(20.0, 0.06, [0.012, 0.014, 0.02])),
    );
    let stats = r.render(&arena_frame(960, 540))?;
    let out = Path::new("out/custom_pass.png");
    lamplight::io::write_png(out, &r.read_image()?)?;
    let fog = stats.pass("depth_fog").map_or(false, |p| p.ran);
    println!(
        "depth fog ran: {fog}; passes: {} -> {}",
        stats
            .passes
            .iter()
            .filter(|p| p.ran)
            .map(|p| p.name)
            .collect::<Vec<_>>()
            .join(" → "),
        out.display()
    );
    Ok(())
}
