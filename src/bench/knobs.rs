//! The renderer's knobs: what a bench configuration may change about a frame.
//!
//! Adding a knob is one entry in the `knobs!` list below: its doc comment, its type, a check of
//! its value and how it changes the frame. The spec parser, the error for an unknown knob, the
//! report's description of a configuration and [`RenderKnobs::NAMES`] all follow from it.

use crate::frame::{FrameData, LightingMethod, ShadowFilter, ShadowSettings};
use glam::Vec3;

macro_rules! knobs {
    ($(
        $(#[doc = $doc:literal])*
        $name:ident : $ty:ty {
            check: |$cv:ident| $check:expr,
            apply: |$frame:ident, $v:ident| $apply:expr $(,)?
        }
    )*) => {
        /// Renderer settings a bench configuration sets; every knob left out keeps the frame's
        /// value. Unknown knobs are refused when a spec is parsed, naming the knob.
        #[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct RenderKnobs {
            $(
                $(#[doc = $doc])*
                #[serde(default, skip_serializing_if = "Option::is_none")]
                pub $name: Option<$ty>,
            )*
        }

        impl RenderKnobs {
            /// Every knob's name, as a spec spells it.
            pub const NAMES: &[&str] = &[$(stringify!($name)),*];

            /// Refuses values a knob cannot take, naming the knob.
            pub fn validate(&self) -> Result<(), String> {
                $(
                    if let Some($cv) = &self.$name {
                        let checked: Result<(), String> = $check;
                        checked.map_err(|e| format!("knob `{}`: {e}", stringify!($name)))?;
                    }
                )*
                Ok(())
            }

            /// `name=value` pairs of the knobs given, in declaration order, space-separated;
            /// `defaults` when none are.
            pub fn describe(&self) -> String {
                let mut parts: Vec<String> = Vec::new();
                $(
                    if let Some(v) = &self.$name {
                        parts.push(format!("{}={v:?}", stringify!($name)));
                    }
                )*
                if parts.is_empty() {
                    "defaults".into()
                } else {
                    parts.join(" ")
                }
            }

            /// Sets the knobs that are given on `frame`.
            pub fn apply(&self, frame: &mut FrameData) {
                $(
                    if let Some($v) = self.$name.clone() {
                        let $frame: &mut FrameData = frame;
                        $apply;
                    }
                )*
            }
        }
    };
}

fn positive(v: f32) -> Result<(), String> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("must be a positive number, not {v}"))
    }
}

fn non_negative_rgb(v: &[f32; 3]) -> Result<(), String> {
    if v.iter().all(|c| c.is_finite() && *c >= 0.0) {
        Ok(())
    } else {
        Err(format!("must be three non-negative numbers, not {v:?}"))
    }
}

knobs! {
    /// Multiplies radiance before tonemapping ([`crate::frame::ViewSettings::exposure`]). The
    /// display-domain metrics look at the test and the reference image at this exposure.
    exposure: f32 {
        check: |v| positive(*v),
        apply: |frame, v| frame.view.settings.exposure = crate::frame::Exposure::Manual(v),
    }
    /// Uniform ambient radiance, linear RGB ([`crate::frame::ViewSettings::ambient`]).
    ambient: [f32; 3] {
        check: |v| non_negative_rgb(v),
        apply: |frame, v| frame.view.settings.ambient = Vec3::from(v),
    }
    /// The lighting method (`deferred-tiled`, `forward-naive`, ... as for `render --method`).
    method: LightingMethod {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.lighting = v,
    }
    /// Every light casts shadows at this shadow-map resolution (0: no light does).
    shadow_resolution: u32 {
        check: |v| if *v <= 16384 { Ok(()) } else { Err(format!("must be at most 16384, not {v}")) },
        apply: |frame, v| {
            for l in std::sync::Arc::make_mut(&mut frame.lights) {
                l.shadows = if v == 0 { ShadowSettings::OFF } else { ShadowSettings::on(v) };
            }
            frame.lights_generation = frame.lights_generation.wrapping_add(1 << 40);
        },
    }
    /// Anti-aliasing of the display image: `off`, `fxaa`, `mlaa`, `smaa` or
    /// `smaa-analytic`.
    aa: crate::frame::AntiAliasing {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.anti_aliasing = v,
    }
    /// MLAA's and SMAA's edge detection: `luma` or `depth`.
    aa_edges: crate::frame::AaEdges {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.aa_edges = v,
    }
    /// Ambient occlusion: `mode` (`off`, `ssao`), `radius` (m), `quality` (`low` ..
    /// `ultra`), `intensity`, as `ViewSettings::ambient_occlusion`.
    ao: crate::frame::AmbientOcclusion {
        check: |v| v.validated().map(|_| ()).map_err(|e| e.to_string()),
        apply: |frame, v| frame.view.settings.ambient_occlusion = v,
    }
    /// Shadow filter: `off`, `hard`, `pcf`, `pcss` or `auto` (PCSS for lights with a radius).
    shadow_filter: ShadowFilter {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.shadows.filter = v,
    }
    /// Filter taps of PCF and of PCSS's penumbra filter (1..=64; default 16 for PCF, 8
    /// for PCSS).
    shadow_taps: u32 {
        check: |v| if (1..=64).contains(v) { Ok(()) } else { Err(format!("must be 1..=64, not {v}")) },
        apply: |frame, v| frame.view.settings.shadows.taps = Some(v),
    }
    /// Reuse unchanged shadow maps across frames (default true); false draws them every
    /// frame, which times their drawing.
    shadow_cache: bool {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.shadows.cache = v,
    }
    /// Levels of detail in the G-buffer (default false, the library's default: full detail).
    lod: bool {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.geometry.lod = v,
    }
    /// Occlusion culling of the G-buffer's instances against the previous frame's depth
    /// (default false).
    occlusion: bool {
        check: |_v| Ok(()),
        apply: |frame, v| frame.view.settings.geometry.occlusion = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn knobs_parse_describe_and_refuse_unknown_names() {
        let k: RenderKnobs = toml::from_str("exposure = 2.0\nambient = [0.0, 0.1, 0.2]").unwrap();
        assert_eq!(k.exposure, Some(2.0));
        assert_eq!(k.describe(), "exposure=2.0 ambient=[0.0, 0.1, 0.2]");
        assert_eq!(RenderKnobs::default().describe(), "defaults");
        assert_eq!(
            RenderKnobs::NAMES,
            [
                "exposure",
                "ambient",
                "method",
                "shadow_resolution",
                "aa",
                "aa_edges",
                "ao",
                "shadow_filter",
                "shadow_taps",
                "shadow_cache",
                "lod",
                "occlusion"
            ]
        );
        let m: RenderKnobs = toml::from_str("method = \"deferred-tiled\"").unwrap();
        assert_eq!(m.method, Some(LightingMethod::DeferredTiled));
        let err = toml::from_str::<RenderKnobs>("shadow_res = 1024")
            .unwrap_err()
            .to_string();
        assert!(err.contains("shadow_res"), "{err}");
        let bad = RenderKnobs {
            exposure: Some(-1.0),
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().contains("`exposure`"));
    }
}
