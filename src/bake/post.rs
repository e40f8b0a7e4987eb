//! After the light: invalid texels filled from valid neighbours of the same instance,
//! an optional edge-aware denoiser, dilation into the padding, and seam stitching.

use super::uv::Seam;
use glam::{Vec2, Vec3};

/// One atlas during post-processing.
#[derive(Clone, Debug)]
pub struct AtlasImage {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Vec3>,
    /// Instance per texel (`u32::MAX` where no triangle covers it).
    pub owner: Vec<u32>,
    /// Covered and outside geometry.
    pub valid: Vec<bool>,
    /// Normal per covered texel (guide for the denoiser).
    pub normal: Vec<Vec3>,
}

const NONE: u32 = u32::MAX;

impl AtlasImage {
    fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let (w, h) = (self.width as i64, self.height as i64);
        let (x, y) = ((i as i64) % w, (i as i64) / w);
        (-1i64..=1)
            .flat_map(move |dy| (-1i64..=1).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| dx != 0 || dy != 0)
            .map(move |(dx, dy)| (x + dx, y + dy))
            .filter(move |&(nx, ny)| nx >= 0 && ny >= 0 && nx < w && ny < h)
            .map(move |(nx, ny)| (ny * w + nx) as usize)
    }

    /// Covered texels that are invalid take the mean of valid neighbours of the same
    /// instance, growing inwards until none is left (or none can be reached).
    pub fn fill_invalid(&mut self) -> u64 {
        let mut known: Vec<bool> = (0..self.texels.len())
            .map(|i| self.owner[i] == NONE || self.valid[i])
            .collect();
        let mut filled = 0;
        loop {
            let mut changes = Vec::new();
            for i in 0..self.texels.len() {
                if known[i] {
                    continue;
                }
                let (mut sum, mut n) = (Vec3::ZERO, 0);
                for j in self.neighbours(i) {
                    if self.owner[j] == self.owner[i] && known[j] {
                        sum += self.texels[j];
                        n += 1;
                    }
                }
                if n > 0 {
                    changes.push((i, sum / n as f32));
                }
            }
            if changes.is_empty() {
                break;
            }
            for (i, v) in changes {
                self.texels[i] = v;
                known[i] = true;
                filled += 1;
            }
        }
        filled
    }

    /// Uncovered texels take the mean of their covered (or already dilated) neighbours,
    /// `passes` rings out from the charts.
    pub fn dilate(&mut self, passes: u32) {
        let mut known: Vec<bool> = self.owner.iter().map(|&o| o != NONE).collect();
        for _ in 0..passes {
            let mut changes = Vec::new();
            for i in 0..self.texels.len() {
                if known[i] {
                    continue;
                }
                let (mut sum, mut n) = (Vec3::ZERO, 0);
                for j in self.neighbours(i) {
                    if known[j] {
                        sum += self.texels[j];
                        n += 1;
                    }
                }
                if n > 0 {
                    changes.push((i, sum / n as f32));
                }
            }
            if changes.is_empty() {
                break;
            }
            for (i, v) in changes {
                self.texels[i] = v;
                known[i] = true;
            }
        }
    }

    /// Bilinear sample at an atlas pixel position (texel centres at +0.5), clamped.
    pub fn bilinear(&self, p: Vec2) -> Vec3 {
        let (taps, _) = self.taps(p);
        taps.iter().map(|&(i, w)| self.texels[i] * w).sum()
    }

    fn taps(&self, p: Vec2) -> ([(usize, f32); 4], f32) {
        let (w, h) = (self.width as i64, self.height as i64);
        let q = p - Vec2::splat(0.5);
        let (x0, y0) = (q.x.floor(), q.y.floor());
        let (fx, fy) = (q.x - x0, q.y - y0);
        let at = |x: i64, y: i64| (y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize;
        let (x0, y0) = (x0 as i64, y0 as i64);
        let t = [
            (at(x0, y0), (1.0 - fx) * (1.0 - fy)),
            (at(x0 + 1, y0), fx * (1.0 - fy)),
            (at(x0, y0 + 1), (1.0 - fx) * fy),
            (at(x0 + 1, y0 + 1), fx * fy),
        ];
        let w2 = t.iter().map(|(_, w)| w * w).sum();
        (t, w2)
    }

    /// Mean absolute difference of bilinear samples across the seams (what a viewer
    /// sees as a line), per RGB channel averaged.
    pub fn seam_error(&self, seams: &[Seam]) -> f64 {
        let (mut sum, mut n) = (0.0f64, 0u64);
        for s in seams {
            for t in seam_points(s) {
                let (pa, pb) = (s.a[0].lerp(s.a[1], t), s.b[0].lerp(s.b[1], t));
                let d = (self.bilinear(pa) - self.bilinear(pb)).abs();
                sum += (d.x + d.y + d.z) as f64 / 3.0;
                n += 1;
            }
        }
        if n == 0 { 0.0 } else { sum / n as f64 }
    }

    /// Nudges the texels under both sides of every seam towards agreement: each pass
    /// moves both bilinear samples to their mean at points along the edge (the least
    /// change to the four texels under each), averaging the nudges a texel receives.
    pub fn stitch_seams(&mut self, seams: &[Seam], passes: u32) {
        if seams.is_empty() {
            return;
        }
        for _ in 0..passes {
            let mut delta = vec![Vec3::ZERO; self.texels.len()];
            let mut count = vec![0u32; self.texels.len()];
            for s in seams {
                for t in seam_points(s) {
                    let (pa, pb) = (s.a[0].lerp(s.a[1], t), s.b[0].lerp(s.b[1], t));
                    let (ta, wa) = self.taps(pa);
                    let (tb, wb) = self.taps(pb);
                    let a: Vec3 = ta.iter().map(|&(i, w)| self.texels[i] * w).sum();
                    let b: Vec3 = tb.iter().map(|&(i, w)| self.texels[i] * w).sum();
                    let half = (b - a) * 0.5;
                    for &(i, w) in &ta {
                        if w > 0.0 {
                            delta[i] += half * (w / wa);
                            count[i] += 1;
                        }
                    }
                    for &(i, w) in &tb {
                        if w > 0.0 {
                            delta[i] -= half * (w / wb);
                            count[i] += 1;
                        }
                    }
                }
            }
            for i in 0..self.texels.len() {
                if count[i] > 0 {
                    self.texels[i] = (self.texels[i] + delta[i] / count[i] as f32).max(Vec3::ZERO);
                }
            }
        }
    }

    /// Edge-aware smoothing of covered texels: a 5×5 cross-bilateral filter guided by
    /// the instance, the normal and the irradiance itself (relative range weight).
    pub fn denoise(&mut self) {
        let (w, h) = (self.width as i64, self.height as i64);
        let src = self.texels.clone();
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                if self.owner[i] == NONE {
                    continue;
                }
                let (c, n) = (src[i], self.normal[i]);
                let (mut sum, mut wsum) = (Vec3::ZERO, 0.0f32);
                for dy in -2..=2i64 {
                    for dx in -2..=2i64 {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx < 0 || ny < 0 || nx >= w || ny >= h {
                            continue;
                        }
                        let j = (ny * w + nx) as usize;
                        if self.owner[j] != self.owner[i] {
                            continue;
                        }
                        let nd = self.normal[j].dot(n).max(0.0).powi(16);
                        let lum = |v: Vec3| v.x + v.y + v.z;
                        let rel = (lum(src[j]) - lum(c)) / (lum(c) + lum(src[j]) + 1e-6);
                        let wgt = (-((dx * dx + dy * dy) as f32) / 4.5).exp()
                            * nd
                            * (-(rel * rel) / 0.08).exp();
                        sum += src[j] * wgt;
                        wsum += wgt;
                    }
                }
                if wsum > 0.0 {
                    self.texels[i] = sum / wsum;
                }
            }
        }
    }
}

fn seam_points(s: &Seam) -> impl Iterator<Item = f32> {
    let len = (s.a[1] - s.a[0]).length().max((s.b[1] - s.b[0]).length());
    let k = ((len * 2.0).ceil() as u32).clamp(2, 4096);
    (0..=k).map(move |i| i as f32 / k as f32)
}
