//! A text overlay drawn last: lines of ASCII text in a dark box at the top left of the
//! display image, from a glyph atlas rasterised once from the bundled DejaVu Sans.
//! Add it with `Renderer::add_pass(InsertPoint::End, Box::new(HudPass::new(text)))` and
//! change the lines through the shared [`HudText`].

use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::shader_lib::{ShaderVariant, create_module};
use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use std::sync::{Arc, Mutex};

pub const VARIANT: ShaderVariant = ShaderVariant::new("hud/hud.wgsl", &[]);

const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
/// Printable ASCII, `' '..='~'`; other characters show as `?`.
const FIRST: u8 = b' ';
const GLYPHS: u32 = 95;
/// Glyph cell in atlas pixels, and the font size.
const CELL: (u32, u32) = (9, 17);
const PX: f32 = 14.0;
/// Most lines and characters per line shown.
pub const MAX_ROWS: usize = 8;
pub const MAX_COLS: usize = 120;

/// The lines the HUD shows, shared between the game and the pass.
#[derive(Clone, Debug, Default)]
pub struct HudText(Arc<Mutex<Vec<String>>>);

impl HudText {
    pub fn set(&self, lines: Vec<String>) {
        *self.0.lock().unwrap_or_else(|e| e.into_inner()) = lines;
    }

    pub fn lines(&self) -> Vec<String> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// Coverage (0..=255) of every glyph, `GLYPHS` cells of `CELL` pixels, row by row.
/// Glyphs wider than a cell are squeezed horizontally to fit.
pub fn glyph_atlas() -> Vec<u8> {
    let font = FontRef::try_from_slice(FONT).expect("the bundled font parses");
    let (cw, ch) = CELL;
    let mut atlas = vec![0u8; (GLYPHS * cw * ch) as usize];
    let ascent = font.as_scaled(PxScale::from(PX)).ascent();
    for g in 0..GLYPHS {
        let c = (FIRST + g as u8) as char;
        let id = font.glyph_id(c);
        let advance = font.as_scaled(PxScale::from(PX)).h_advance(id);
        let sx = if advance > cw as f32 {
            PX * cw as f32 / advance
        } else {
            PX
        };
        let scale = PxScale { x: sx, y: PX };
        let adv = font.as_scaled(scale).h_advance(id);
        let x0 = ((cw as f32 - adv) * 0.5).max(0.0);
        let glyph = id.with_scale_and_position(scale, point(x0, ascent + 1.0));
        let Some(outline) = font.outline_glyph(glyph) else {
            continue;
        };
        let b = outline.px_bounds();
        let base = (g * cw * ch) as usize;
        outline.draw(|x, y, cov| {
            let (px, py) = (b.min.x as i32 + x as i32, b.min.y as i32 + y as i32);
            if px >= 0 && py >= 0 && (px as u32) < cw && (py as u32) < ch {
                let i = base + (py as u32 * cw + px as u32) as usize;
                atlas[i] = atlas[i].max((cov.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
        });
    }
    atlas
}

/// The HUD uniform: origin and cell in pixels, grid size, and the integer scale.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct HudUniform {
    origin: [u32; 2],
    cell: [u32; 2],
    grid: [u32; 2],
    scale: u32,
    glyphs: u32,
}

#[derive(Debug)]
struct HudGpu {
    format: wgpu::TextureFormat,
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    uniform: wgpu::Buffer,
    text: wgpu::Buffer,
    atlas: wgpu::Buffer,
}

/// The overlay pass (name `hud`). Skipped while there is no text.
#[derive(Debug)]
pub struct HudPass {
    text: HudText,
    gpu: Option<HudGpu>,
}

impl HudPass {
    pub fn new(text: HudText) -> HudPass {
        HudPass { text, gpu: None }
    }

    fn build(device: &wgpu::Device, queue: &wgpu::Queue, format: wgpu::TextureFormat) -> HudGpu {
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty,
            count: None,
        };
        let storage = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("hud"),
            entries: &[
                entry(
                    0,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                ),
                entry(
                    1,
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ),
                entry(2, storage),
                entry(3, storage),
            ],
        });
        let module = create_module(device, &VARIANT);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("hud"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("hud"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("fullscreen_vs"),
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
                targets: &[Some(format.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        let buffer = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let mut atlas_bytes = glyph_atlas();
        atlas_bytes.resize(atlas_bytes.len().div_ceil(4) * 4, 0);
        let atlas = buffer(
            "hud atlas",
            atlas_bytes.len() as u64,
            wgpu::BufferUsages::STORAGE,
        );
        queue.write_buffer(&atlas, 0, &atlas_bytes);
        HudGpu {
            format,
            pipeline,
            layout,
            uniform: buffer(
                "hud uniform",
                std::mem::size_of::<HudUniform>() as u64,
                wgpu::BufferUsages::UNIFORM,
            ),
            text: buffer(
                "hud text",
                (MAX_ROWS * MAX_COLS * 4) as u64,
                wgpu::BufferUsages::STORAGE,
            ),
            atlas,
        }
    }
}

/// The grid of character codes, `MAX_COLS` per row, and the grid actually used.
fn encode(lines: &[String]) -> (Vec<u32>, [u32; 2]) {
    let mut codes = vec![0u32; MAX_ROWS * MAX_COLS];
    let rows = lines.len().min(MAX_ROWS);
    let mut cols = 0;
    for (r, line) in lines.iter().take(MAX_ROWS).enumerate() {
        let mut n = 0;
        for (c, ch) in line.chars().take(MAX_COLS).enumerate() {
            let b = if (' '..='~').contains(&ch) {
                ch as u32
            } else {
                '?' as u32
            };
            codes[r * MAX_COLS + c] = b;
            n = c + 1;
        }
        cols = cols.max(n);
    }
    (codes, [cols as u32, rows as u32])
}

impl Pass for HudPass {
    fn name(&self) -> &'static str {
        "hud"
    }

    fn declare(&self, _plan: &FramePlan<'_>) -> PassDecl {
        let empty = self.text.lines().iter().all(|l| l.is_empty());
        PassDecl::new()
            .reads([Resource::DISPLAY])
            .writes([Resource::DISPLAY])
            .skip_if(empty.then(|| "no HUD text".to_string()))
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let (Some(input), Some((output, format))) =
            (cx.read(Resource::DISPLAY), cx.write(Resource::DISPLAY))
        else {
            return;
        };
        let (input, output) = (input.clone(), output.clone());
        let fresh = self.gpu.as_ref().is_none_or(|g| g.format != format);
        if fresh {
            self.gpu = Some(Self::build(cx.device(), cx.queue(), format));
        }
        let gpu = self.gpu.as_ref().expect("built above");
        let (codes, grid) = encode(&self.text.lines());
        let (_, h) = cx.size();
        // Twice the size on large outputs.
        let scale = if h >= 1000 { 2 } else { 1 };
        let uniform = HudUniform {
            origin: [12 * scale, 12 * scale],
            cell: [CELL.0, CELL.1],
            grid,
            scale,
            glyphs: GLYPHS,
        };
        cx.queue()
            .write_buffer(&gpu.uniform, 0, bytemuck::bytes_of(&uniform));
        cx.queue()
            .write_buffer(&gpu.text, 0, bytemuck::cast_slice(&codes));
        let group = cx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("hud"),
            layout: &gpu.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&input),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: gpu.uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: gpu.text.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: gpu.atlas.as_entire_binding(),
                },
            ],
        });
        let pipeline = gpu.pipeline.clone();
        let (encoder, timestamps) = cx.encoder_timed("hud");
        let mut pass = super::begin_overwrite(encoder, "hud", &output, None, timestamps);
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.draw(0..3, 0..1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atlas_has_ink_for_letters_and_none_for_space() {
        let a = glyph_atlas();
        let cell = (CELL.0 * CELL.1) as usize;
        let ink = |c: u8| {
            let g = (c - FIRST) as usize;
            a[g * cell..(g + 1) * cell]
                .iter()
                .map(|&v| v as u32)
                .sum::<u32>()
        };
        assert_eq!(ink(b' '), 0);
        for c in [b'A', b'M', b'W', b'g', b'0', b'.', b'|'] {
            assert!(ink(c) > 200, "{} has ink {}", c as char, ink(c));
        }
        assert!(ink(b'M') > ink(b'.'));
    }

    #[test]
    fn text_is_encoded_row_by_row_with_replacements() {
        let (codes, grid) = encode(&["ab".into(), "é".into()]);
        assert_eq!(grid, [2, 2]);
        assert_eq!(&codes[..3], &[b'a' as u32, b'b' as u32, 0]);
        assert_eq!(codes[MAX_COLS], b'?' as u32);
    }
}
