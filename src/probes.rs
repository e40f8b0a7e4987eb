//! Reflection probes, CPU side: plain data the renderer captures at run time (six views
//! of the scene from the probe's centre, prefiltered like the environment map; see
//! `render::passes::probes`) and shades with.
//!
//! A probe has a *proxy* — the box (parallax-corrected) or sphere its captured cube is
//! projected onto: a reflected ray is intersected with it and the cube is read towards
//! the hit, so nearby walls reflect in place — and an *influence* volume (a box or a
//! sphere around the same centre) inside which it lights surfaces, fading to zero over
//! `blend_distance` towards the influence's boundary. Where probes leave weight, the
//! environment map (or the uniform ambient) lights the rest. Boxes are axis-aligned.
//!
//! glTF: a node's extras
//! `{"lamplight_probe": {"shape": "box", "extent": [8, 4, 8]}}` put a probe at the
//! node's world position. Fields (sizes in metres, world axes):
//! - `shape`: `"box"` (needs `extent`, the proxy box's full size) or `"sphere"`
//!   (needs `radius`);
//! - `influence`: the influence box's full size (box) or radius (sphere); default: the
//!   proxy grown by `blend` on every side;
//! - `blend`: the fade distance, default 0.5;
//! - `parallax`: `false` reads the cube as if infinitely distant (default `true`);
//! - `update`: `"once"`, `"on_change"` (default) or `{"every": N}` frames.
//!
//! Bad values (zero or negative extents, a non-finite number, an unknown field value)
//! are a [`ProbeError`] naming the probe; the glTF importer turns it into a warning and
//! skips the probe.

use crate::frame::FrameData;
use crate::math::Aabb;
use glam::Vec3;
use std::hash::{Hash, Hasher};

/// Probes one frame shades with; more are listed as skipped in the stats.
pub const MAX_PROBES: usize = 8;
/// Side of a probe capture's faces.
pub const CAPTURE_SIZE: u32 = 128;
/// Default fade distance of the influence volume, metres.
pub const DEFAULT_BLEND: f32 = 0.5;

/// A probe's proxy or influence volume, centred on the probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ProbeShape {
    /// An axis-aligned box of this full size.
    Box { extent: Vec3 },
    /// A sphere of this radius.
    Sphere { radius: f32 },
}

impl ProbeShape {
    /// Half size along each axis (the radius for a sphere).
    pub fn half_extent(&self) -> Vec3 {
        match *self {
            ProbeShape::Box { extent } => extent * 0.5,
            ProbeShape::Sphere { radius } => Vec3::splat(radius),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            ProbeShape::Box { .. } => "box",
            ProbeShape::Sphere { .. } => "sphere",
        }
    }

    /// This shape grown by `d` on every side.
    pub fn grown(&self, d: f32) -> ProbeShape {
        match *self {
            ProbeShape::Box { extent } => ProbeShape::Box {
                extent: extent + Vec3::splat(2.0 * d),
            },
            ProbeShape::Sphere { radius } => ProbeShape::Sphere { radius: radius + d },
        }
    }
}

/// When a probe captures again after its first capture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ProbeUpdate {
    /// Only on request ([`ReflectionProbe::request`]).
    Once,
    /// When an instance or light inside the influence volume changed (and on request).
    #[default]
    OnChange,
    /// Every N frames (and on request).
    Every(u32),
}

impl ProbeUpdate {
    pub fn name(&self) -> String {
        match self {
            ProbeUpdate::Once => "once".into(),
            ProbeUpdate::OnChange => "on_change".into(),
            ProbeUpdate::Every(n) => format!("every {n} frames"),
        }
    }
}

/// One reflection probe of a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ReflectionProbe {
    /// The glTF node's or the ECS entity's name, for the stats and errors.
    pub name: String,
    /// The capture point, and the centre of the proxy and influence volumes.
    pub position: Vec3,
    /// What the cube is projected onto (parallax correction).
    pub proxy: ProbeShape,
    /// Where the probe lights surfaces.
    pub influence: ProbeShape,
    /// Fade distance inside the influence volume's boundary.
    pub blend_distance: f32,
    /// `false`: the cube is read along the reflected direction, as if infinitely distant.
    pub parallax: bool,
    pub update: ProbeUpdate,
    /// Bump to capture again on the next frame (capture on demand).
    pub request: u64,
}

/// Why a probe description was rejected.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ProbeError {
    #[error("reflection probe `{probe}`: {what} {value:?} must be finite and > 0 on every axis")]
    BadExtent {
        probe: String,
        what: &'static str,
        value: [f32; 3],
    },
    #[error("reflection probe `{probe}`: {what} {value} must be finite and > 0")]
    BadRadius {
        probe: String,
        what: &'static str,
        value: f32,
    },
    #[error("reflection probe `{probe}`: blend distance {0} must be finite and >= 0", .value)]
    BadBlend { probe: String, value: f32 },
    #[error("reflection probe `{probe}`: its position {value:?} is not finite")]
    BadPosition { probe: String, value: [f32; 3] },
    #[error("reflection probe `{probe}`: `update` every {value} frames must be at least 1")]
    BadEvery { probe: String, value: u32 },
    #[error("reflection probe `{probe}`: the influence volume must be the proxy's shape ({proxy})")]
    MixedShapes { probe: String, proxy: &'static str },
    #[error("reflection probe `{probe}`: {reason}")]
    Malformed { probe: String, reason: String },
}

fn check_shape(probe: &str, what: &'static str, s: &ProbeShape) -> Result<(), ProbeError> {
    match *s {
        ProbeShape::Box { extent } => {
            if !(extent.is_finite() && extent.min_element() > 0.0) {
                return Err(ProbeError::BadExtent {
                    probe: probe.into(),
                    what,
                    value: extent.to_array(),
                });
            }
        }
        ProbeShape::Sphere { radius } => {
            if !(radius.is_finite() && radius > 0.0) {
                return Err(ProbeError::BadRadius {
                    probe: probe.into(),
                    what,
                    value: radius,
                });
            }
        }
    }
    Ok(())
}

impl ReflectionProbe {
    /// A box probe at `position` whose proxy is `extent` (full size), influence the
    /// proxy grown by [`DEFAULT_BLEND`], parallax-corrected, captured on change.
    pub fn boxed(name: impl Into<String>, position: Vec3, extent: Vec3) -> ReflectionProbe {
        let proxy = ProbeShape::Box { extent };
        ReflectionProbe {
            name: name.into(),
            position,
            proxy,
            influence: proxy.grown(DEFAULT_BLEND),
            blend_distance: DEFAULT_BLEND,
            parallax: true,
            update: ProbeUpdate::OnChange,
            request: 0,
        }
    }

    /// A sphere probe of proxy `radius`, otherwise as [`ReflectionProbe::boxed`].
    pub fn sphere(name: impl Into<String>, position: Vec3, radius: f32) -> ReflectionProbe {
        let proxy = ProbeShape::Sphere { radius };
        ReflectionProbe {
            proxy,
            influence: proxy.grown(DEFAULT_BLEND),
            ..ReflectionProbe::boxed(name, position, Vec3::ONE)
        }
    }

    /// Checks every field: extents and radii finite and > 0, blend finite and >= 0, a
    /// finite position, `Every(n)` with n >= 1, proxy and influence of the same shape.
    pub fn validate(&self) -> Result<(), ProbeError> {
        let p = &self.name;
        if !self.position.is_finite() {
            return Err(ProbeError::BadPosition {
                probe: p.clone(),
                value: self.position.to_array(),
            });
        }
        check_shape(p, "proxy extent", &self.proxy)?;
        check_shape(p, "influence extent", &self.influence)?;
        if std::mem::discriminant(&self.proxy) != std::mem::discriminant(&self.influence) {
            return Err(ProbeError::MixedShapes {
                probe: p.clone(),
                proxy: self.proxy.name(),
            });
        }
        if !(self.blend_distance.is_finite() && self.blend_distance >= 0.0) {
            return Err(ProbeError::BadBlend {
                probe: p.clone(),
                value: self.blend_distance,
            });
        }
        if let ProbeUpdate::Every(0) = self.update {
            return Err(ProbeError::BadEvery {
                probe: p.clone(),
                value: 0,
            });
        }
        Ok(())
    }

    /// A probe from a glTF node's `lamplight_probe` extras value (schema in the module
    /// docs), validated.
    pub fn from_extras(
        name: &str,
        position: Vec3,
        v: &serde_json::Value,
    ) -> Result<ReflectionProbe, ProbeError> {
        let bad = |reason: String| ProbeError::Malformed {
            probe: name.into(),
            reason,
        };
        let obj = v
            .as_object()
            .ok_or_else(|| bad(format!("`lamplight_probe` must be an object, not {v}")))?;
        let num = |key: &str| -> Result<Option<f32>, ProbeError> {
            match obj.get(key) {
                None => Ok(None),
                Some(x) => x
                    .as_f64()
                    .map(|f| Some(f as f32))
                    .ok_or_else(|| bad(format!("`{key}` must be a number, not {x}"))),
            }
        };
        let vec3 = |key: &str| -> Result<Option<Vec3>, ProbeError> {
            match obj.get(key) {
                None => Ok(None),
                Some(x) => {
                    let a = x
                        .as_array()
                        .filter(|a| a.len() == 3)
                        .and_then(|a| a.iter().map(|c| c.as_f64()).collect::<Option<Vec<_>>>())
                        .ok_or_else(|| bad(format!("`{key}` must be three numbers, not {x}")))?;
                    Ok(Some(Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32)))
                }
            }
        };
        let shape = obj.get("shape").and_then(|s| s.as_str()).unwrap_or("box");
        let blend = num("blend")?.unwrap_or(DEFAULT_BLEND);
        let (proxy, influence) = match shape {
            "box" => {
                let extent = vec3("extent")?.ok_or_else(|| bad("a box needs `extent`".into()))?;
                let proxy = ProbeShape::Box { extent };
                let influence = match vec3("influence")? {
                    Some(e) => ProbeShape::Box { extent: e },
                    None => proxy.grown(blend),
                };
                (proxy, influence)
            }
            "sphere" => {
                let radius = num("radius")?.ok_or_else(|| bad("a sphere needs `radius`".into()))?;
                let proxy = ProbeShape::Sphere { radius };
                let influence = match num("influence")? {
                    Some(r) => ProbeShape::Sphere { radius: r },
                    None => proxy.grown(blend),
                };
                (proxy, influence)
            }
            other => {
                return Err(bad(format!(
                    "`shape` must be \"box\" or \"sphere\", not {other:?}"
                )));
            }
        };
        let parallax = match obj.get("parallax") {
            None => true,
            Some(b) => b
                .as_bool()
                .ok_or_else(|| bad(format!("`parallax` must be true or false, not {b}")))?,
        };
        let update = match obj.get("update") {
            None => ProbeUpdate::OnChange,
            Some(u) if u.as_str() == Some("once") => ProbeUpdate::Once,
            Some(u) if u.as_str() == Some("on_change") => ProbeUpdate::OnChange,
            Some(u) => match u.get("every").and_then(|n| n.as_u64()) {
                Some(n) => ProbeUpdate::Every(n.min(u32::MAX as u64) as u32),
                None => {
                    return Err(bad(format!(
                        "`update` must be \"once\", \"on_change\" or {{\"every\": N}}, not {u}"
                    )));
                }
            },
        };
        let probe = ReflectionProbe {
            name: name.into(),
            position,
            proxy,
            influence,
            blend_distance: blend,
            parallax,
            update,
            request: 0,
        };
        probe.validate()?;
        Ok(probe)
    }

    /// The box around the influence volume.
    pub fn influence_bounds(&self) -> Aabb {
        let h = self.influence.half_extent();
        Aabb {
            min: self.position - h,
            max: self.position + h,
        }
    }

    /// How much this probe lights a surface at `p`: 1 deep inside the influence volume,
    /// falling linearly to 0 over `blend_distance` towards its boundary, 0 outside
    /// (`shaders/common/probes.wgsl` computes the same).
    pub fn weight(&self, p: Vec3) -> f32 {
        let d = p - self.position;
        // Distance from p to the boundary, inwards.
        let inside = match self.influence {
            ProbeShape::Box { extent } => (extent * 0.5 - d.abs()).min_element(),
            ProbeShape::Sphere { radius } => radius - d.length(),
        };
        if inside <= 0.0 {
            return 0.0;
        }
        if self.blend_distance <= 0.0 {
            return 1.0;
        }
        (inside / self.blend_distance).clamp(0.0, 1.0)
    }

    /// Whether the probe's weight is 1 over all of `aabb`. The distance inside the
    /// influence volume is concave, so its least over a box is at a corner.
    pub fn covers(&self, aabb: &Aabb) -> bool {
        (0..8).all(|k| {
            let pick = |bit: usize, lo: f32, hi: f32| if k >> bit & 1 == 1 { hi } else { lo };
            let (a, b) = (aabb.min, aabb.max);
            let corner = Vec3::new(pick(0, a.x, b.x), pick(1, a.y, b.y), pick(2, a.z, b.z));
            self.weight(corner) >= 1.0
        })
    }

    /// The direction the probe's cube is read in for a surface at `p` reflecting along
    /// unit `r`: towards where the ray leaves the proxy (parallax correction), or `r`
    /// itself without parallax or when `p` is outside the proxy.
    pub fn lookup_direction(&self, p: Vec3, r: Vec3) -> Vec3 {
        if !self.parallax {
            return r;
        }
        let d = p - self.position;
        let t = match self.proxy {
            ProbeShape::Box { extent } => {
                let h = extent * 0.5;
                if d.abs().cmpgt(h).any() {
                    return r;
                }
                let inv = r.recip();
                let a = (h - d) * inv;
                let b = (-h - d) * inv;
                a.max(b).min_element()
            }
            ProbeShape::Sphere { radius } => {
                let bq = d.dot(r);
                let c = d.length_squared() - radius * radius;
                if c > 0.0 {
                    return r;
                }
                -bq + (bq * bq - c).max(0.0).sqrt()
            }
        };
        (d + r * t).normalize_or(r)
    }

    /// A hash of what the capture of this probe shows: the instances whose bounds touch
    /// the influence box (transform, mesh, material), every light that reaches it, and
    /// the environment. Equal signatures mean an equal capture.
    pub fn content_signature(&self, frame: &FrameData) -> u64 {
        let b = self.influence_bounds();
        let touches =
            |o: &Aabb| !o.is_empty() && o.min.cmple(b.max).all() && o.max.cmpge(b.min).all();
        let mut h = std::collections::hash_map::DefaultHasher::new();
        let bits = |h: &mut std::collections::hash_map::DefaultHasher, v: &[f32]| {
            for f in v {
                f.to_bits().hash(h);
            }
        };
        for (i, inst) in frame.instances.iter().enumerate() {
            if touches(&inst.bounds) {
                i.hash(&mut h);
                bits(&mut h, &inst.world.to_cols_array());
                inst.mesh.hash(&mut h);
                inst.material.hash(&mut h);
            }
        }
        for (i, l) in frame.lights.iter().enumerate() {
            let reaches = match l.bounding_sphere() {
                Some((c, r)) => touches(&Aabb {
                    min: c - Vec3::splat(r),
                    max: c + Vec3::splat(r),
                }),
                None => true,
            };
            if reaches {
                i.hash(&mut h);
                bits(&mut h, &l.position.to_array());
                bits(&mut h, &l.direction.to_array());
                bits(&mut h, &l.radiance.to_array());
                bits(&mut h, &[l.range, l.cos_inner, l.cos_outer]);
                l.shadows.enabled.hash(&mut h);
            }
        }
        frame.environment.as_ref().map(|e| e.id).hash(&mut h);
        h.finish()
    }
}

/// What a renderer remembers of a probe's last capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CaptureRecord {
    pub signature: u64,
    pub request: u64,
    /// The renderer's frame counter at the capture.
    pub frame: u64,
}

/// Whether `probe` captures this frame (`frame` the renderer's frame counter), given
/// its last capture and the frame's content signature, and why (not).
pub fn capture_decision(
    probe: &ReflectionProbe,
    last: Option<&CaptureRecord>,
    signature: u64,
    frame: u64,
) -> (bool, String) {
    let Some(last) = last else {
        return (true, "first capture".into());
    };
    if probe.request != last.request {
        return (true, format!("requested (request {})", probe.request));
    }
    match probe.update {
        ProbeUpdate::Once => (
            false,
            format!("update once: captured at frame {}", last.frame),
        ),
        ProbeUpdate::OnChange if signature != last.signature => (
            true,
            "an instance or light inside its influence changed".into(),
        ),
        ProbeUpdate::OnChange => (
            false,
            format!(
                "nothing inside its influence changed since frame {}",
                last.frame
            ),
        ),
        ProbeUpdate::Every(n) if frame >= last.frame + n as u64 => {
            (true, format!("every {n} frames"))
        }
        ProbeUpdate::Every(n) => (
            false,
            format!("every {n} frames: captured at frame {}", last.frame),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_fades_over_the_blend_distance() {
        let p = ReflectionProbe::boxed("p", Vec3::ZERO, Vec3::splat(2.0));
        // influence half extent 1.5, blend 0.5
        assert_eq!(p.weight(Vec3::ZERO), 1.0);
        assert!((p.weight(Vec3::new(1.25, 0.0, 0.0)) - 0.5).abs() < 1e-6);
        assert_eq!(p.weight(Vec3::new(1.6, 0.0, 0.0)), 0.0);
    }

    #[test]
    fn covers_only_boxes_at_full_weight() {
        let b = |min: [f32; 3], max: [f32; 3]| Aabb {
            min: Vec3::from(min),
            max: Vec3::from(max),
        };
        // Full weight within half extent 1 (influence 1.5, blend 0.5).
        let p = ReflectionProbe::boxed("p", Vec3::ZERO, Vec3::splat(2.0));
        assert!(p.covers(&b([-1.0; 3], [1.0; 3])));
        assert!(p.covers(&b([-0.2, 0.0, 0.3], [0.9, 0.1, 0.4])));
        // One corner in the fade, or outside.
        assert!(!p.covers(&b([-1.0; 3], [1.0, 1.0, 1.1])));
        assert!(!p.covers(&b([2.0; 3], [3.0; 3])));
        let s = ReflectionProbe::sphere("s", Vec3::ZERO, 1.0);
        // radius 1 grown by 0.5: full weight within 1; the unit cube's corner is at 1.73.
        assert!(s.covers(&b([-0.5; 3], [0.5; 3])));
        assert!(!s.covers(&b([-1.0; 3], [1.0; 3])));
    }

    #[test]
    fn parallax_points_at_the_proxy_hit() {
        let p = ReflectionProbe::boxed("p", Vec3::ZERO, Vec3::splat(2.0));
        // From (0.5, 0, 0) looking +Y: the ray leaves the box at (0.5, 1, 0).
        let d = p.lookup_direction(Vec3::new(0.5, 0.0, 0.0), Vec3::Y);
        assert!((d - Vec3::new(0.5, 1.0, 0.0).normalize()).length() < 1e-5);
        let s = ReflectionProbe::sphere("s", Vec3::ZERO, 1.0);
        let d = s.lookup_direction(Vec3::new(0.5, 0.0, 0.0), Vec3::Y);
        assert!((d - Vec3::new(0.5, 0.75f32.sqrt(), 0.0).normalize()).length() < 1e-5);
    }

    #[test]
    fn bad_extents_are_rejected_naming_the_probe() {
        let v = serde_json::json!({"shape": "box", "extent": [1, 0, 1]});
        let e = ReflectionProbe::from_extras("hall", Vec3::ZERO, &v).unwrap_err();
        assert!(matches!(e, ProbeError::BadExtent { .. }));
        assert!(e.to_string().contains("hall"), "{e}");
        let v = serde_json::json!({"shape": "sphere", "radius": -2});
        assert!(matches!(
            ReflectionProbe::from_extras("s", Vec3::ZERO, &v),
            Err(ProbeError::BadRadius { .. })
        ));
        let v = serde_json::json!({"shape": "cone"});
        assert!(matches!(
            ReflectionProbe::from_extras("c", Vec3::ZERO, &v),
            Err(ProbeError::Malformed { .. })
        ));
    }
}
