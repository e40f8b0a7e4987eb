//! Textures reused across frames and views by descriptor, and bind groups cached by
//! the identities of the resources they bind.

use crate::render::targets::Target;

/// What makes two textures interchangeable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TextureKey {
    pub format: wgpu::TextureFormat,
    pub width: u32,
    pub height: u32,
    pub usage: wgpu::TextureUsages,
}

impl TextureKey {
    /// Bytes of one texture of this key (one mip level, one layer).
    pub fn bytes(&self) -> u64 {
        let f = self.format;
        let size = |aspect| f.block_copy_size(Some(aspect)).map_or(0, u64::from);
        let texel = if f.is_depth_stencil_format() {
            let depth = f
                .has_depth_aspect()
                .then(|| size(wgpu::TextureAspect::DepthOnly));
            let stencil = f
                .has_stencil_aspect()
                .then(|| size(wgpu::TextureAspect::StencilOnly));
            depth.unwrap_or(0) + stencil.unwrap_or(0)
        } else {
            size(wgpu::TextureAspect::All)
        };
        texel * self.width as u64 * self.height as u64
    }
}

/// Free textures by descriptor. A texture handed back is given to the next request
/// with the same descriptor, from any view or pass; one left unused for
/// [`TexturePool::KEEP_FRAMES`] frames is freed.
#[derive(Debug, Default)]
pub struct TexturePool {
    free: Vec<(TextureKey, Target, u64)>,
    frame: u64,
    created: u64,
}

impl TexturePool {
    pub const KEEP_FRAMES: u64 = 8;

    /// A texture of `key`: a free one if there is one, else a new one.
    pub fn acquire(&mut self, device: &wgpu::Device, label: &str, key: TextureKey) -> Target {
        if let Some(i) = self.free.iter().position(|(k, _, _)| *k == key) {
            return self.free.swap_remove(i).1;
        }
        self.created += 1;
        Target::new(device, label, key.format, key.width, key.height, key.usage)
    }

    pub fn release(&mut self, target: Target) {
        let key = target.key();
        self.free.push((key, target, self.frame));
    }

    /// Ends a frame: frees textures nobody asked for in the last frames.
    pub fn end_frame(&mut self) {
        self.frame += 1;
        let frame = self.frame;
        self.free
            .retain(|(_, _, used)| frame - used <= Self::KEEP_FRAMES);
    }

    /// Bytes held free for reuse.
    pub fn free_bytes(&self) -> u64 {
        self.free.iter().map(|(k, _, _)| k.bytes()).sum()
    }

    /// Textures this pool has created since it was made (reuse keeps it flat).
    pub fn created(&self) -> u64 {
        self.created
    }
}

/// Bind groups by a key naming the resources they bind (target and buffer ids): a
/// view switching between two sets of targets finds both groups built. Keeps the
/// [`BindGroupCache::CAPACITY`] most recently used.
#[derive(Debug)]
pub struct BindGroupCache<K, G = wgpu::BindGroup> {
    entries: Vec<(K, G)>,
}

impl<K, G> Default for BindGroupCache<K, G> {
    fn default() -> Self {
        BindGroupCache {
            entries: Vec::new(),
        }
    }
}

impl<K: PartialEq, G> BindGroupCache<K, G> {
    pub const CAPACITY: usize = 8;

    pub fn get(&mut self, key: K, build: impl FnOnce() -> G) -> &G {
        match self.entries.iter().position(|(k, _)| *k == key) {
            Some(i) => {
                let e = self.entries.remove(i);
                self.entries.push(e);
            }
            None => {
                if self.entries.len() >= Self::CAPACITY {
                    self.entries.remove(0);
                }
                self.entries.push((key, build()));
            }
        }
        &self.entries.last().expect("just pushed").1
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cache_builds_once_per_key_and_evicts_the_least_recent() {
        let mut c: BindGroupCache<u32, u32> = BindGroupCache::default();
        let mut builds = 0;
        for k in [1, 2, 1, 2, 1] {
            c.get(k, || {
                builds += 1;
                k * 10
            });
        }
        assert_eq!(builds, 2);
        for k in 3..=9 {
            c.get(k, || k);
        }
        // 2 was the least recently used of the full cache; 1 survives.
        assert_eq!(c.len(), BindGroupCache::<u32, u32>::CAPACITY);
        let mut rebuilt = false;
        c.get(2, || {
            rebuilt = true;
            0
        });
        assert!(rebuilt);
    }

    #[test]
    fn key_bytes_count_depth_and_stencil() {
        let k = |format| TextureKey {
            format,
            width: 10,
            height: 10,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        };
        assert_eq!(k(wgpu::TextureFormat::Rgba16Float).bytes(), 800);
        assert_eq!(k(wgpu::TextureFormat::Depth32Float).bytes(), 400);
        assert_eq!(k(wgpu::TextureFormat::Stencil8).bytes(), 100);
    }
}
