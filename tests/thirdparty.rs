//! Every third-party sample in `assets/thirdparty` loads and renders: a lit image (not
//! black, not white, no NaN), through the defaults a file without camera or lights gets.

mod common;

use lamplight::frame::{Exposure, FrameData, ViewSettings};
use lamplight::render::HeadlessRenderer;

const SAMPLES: &[&str] = &[
    "FlightHelmet/glTF/FlightHelmet.gltf",
    "TextureTransformTest/glTF/TextureTransformTest.gltf",
    "DepthOfFieldExample/DepthOfFieldExample.glb",
    "CornellBoxBevy/CornellBox.glb",
    "AlphaBlendModeTest/glTF/AlphaBlendModeTest.gltf",
    "NormalTangentMirrorTest/glTF/NormalTangentMirrorTest.gltf",
    "TextureCoordinateTest/glTF/TextureCoordinateTest.gltf",
    "TextureSettingsTest/glTF/TextureSettingsTest.gltf",
    "MetalRoughSpheresNoTextures/glTF/MetalRoughSpheresNoTextures.gltf",
    "EmissiveStrengthTest/glTF/EmissiveStrengthTest.gltf",
];

#[test]
fn third_party_samples_render_lit() {
    let ctx = common::gpu();
    for sample in SAMPLES {
        // A renderer per file, as `scripts/render-samples` runs a process per file: one
        // renderer's view would carry its adapted auto exposure from the last file into
        // the next (timing-dependent: a sunlit file before the dim Cornell box left it
        // black or lit depending on the machine's speed).
        let mut r = HeadlessRenderer::new(&ctx);
        let path = format!("{}/assets/thirdparty/{sample}", env!("CARGO_MANIFEST_DIR"));
        let mut scene = lamplight::scene::load_gltf(std::path::Path::new(&path))
            .unwrap_or_else(|e| panic!("{sample}: {e}"));
        let mut settings = ViewSettings {
            exposure: Exposure::AUTO,
            ..ViewSettings::default()
        };
        if scene.add_default_lights() {
            settings.ambient = lamplight::scene::DEFAULT_AMBIENT;
        }
        let frame = FrameData::from_scene(&scene, 160, 90, settings);
        let stats = r.render(&frame).unwrap_or_else(|e| panic!("{sample}: {e}"));
        let img = r.read_image().unwrap();
        let name = sample.split('/').next().unwrap();
        common::save_image(&format!("thirdparty_{name}"), &img);
        let luma: Vec<f32> = img
            .pixels()
            .map(|p| (p[0] as f32 + p[1] as f32 + p[2] as f32) / 3.0)
            .collect();
        let mean = luma.iter().sum::<f32>() / luma.len() as f32;
        let sd = (luma.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / luma.len() as f32).sqrt();
        eprintln!(
            "{sample}: mean {mean:.1}, sd {sd:.1}, {} draws, textures {} KiB",
            stats.draws,
            stats.texture_bytes / 1024
        );
        assert!(
            mean > 8.0 && mean < 245.0,
            "{sample}: mean brightness {mean}"
        );
        assert!(sd > 4.0, "{sample}: a flat image (sd {sd})");
    }
}
