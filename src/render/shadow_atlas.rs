//! The shadow atlas's block allocator: square, power-of-two, aligned blocks in the pages
//! (array layers) of one depth texture, handed out by a quadtree buddy allocator.
//!
//! A page splits into four quarters, each quarter into four, down to the smallest block.
//! Freeing a block merges it with its three buddies when they are free too, so an aligned
//! square that is entirely free is always one free block: an allocation fails only when
//! no aligned square of its size is free in any page and no page is left to open.

use std::collections::BTreeSet;

/// One block of the atlas: `size`² texels at (`x`, `y`) of page `page`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Block {
    pub page: u32,
    pub x: u32,
    pub y: u32,
    pub size: u32,
}

impl Block {
    /// Whether the two blocks share a texel.
    pub fn overlaps(&self, o: &Block) -> bool {
        self.page == o.page
            && self.x < o.x + o.size
            && o.x < self.x + self.size
            && self.y < o.y + o.size
            && o.y < self.y + self.size
    }
}

/// A quadtree buddy allocator over up to `max_pages` pages of `page_size`² texels.
#[derive(Clone, Debug)]
pub struct AtlasAllocator {
    page_size: u32,
    min_size: u32,
    max_pages: u32,
    pages: u32,
    /// Per level (0: a whole page, k: `page_size >> k`): free blocks as (page, y, x).
    free: Vec<BTreeSet<(u32, u32, u32)>>,
    used_texels: u64,
}

impl AtlasAllocator {
    /// `page_size` and `min_size` are rounded down to powers of two (`min_size` ≤ `page_size`).
    pub fn new(page_size: u32, min_size: u32, max_pages: u32) -> AtlasAllocator {
        let page_size = prev_pow2(page_size.max(1));
        let min_size = prev_pow2(min_size.clamp(1, page_size));
        let levels = (page_size / min_size).trailing_zeros() as usize + 1;
        AtlasAllocator {
            page_size,
            min_size,
            max_pages,
            pages: 0,
            free: vec![BTreeSet::new(); levels],
            used_texels: 0,
        }
    }

    pub fn page_size(&self) -> u32 {
        self.page_size
    }

    pub fn min_size(&self) -> u32 {
        self.min_size
    }

    pub fn max_pages(&self) -> u32 {
        self.max_pages
    }

    /// Pages opened so far (the texture's layers); pages are never closed.
    pub fn pages(&self) -> u32 {
        self.pages
    }

    /// Texels in allocated blocks.
    pub fn used_texels(&self) -> u64 {
        self.used_texels
    }

    /// Texels of every page that may be opened.
    pub fn capacity_texels(&self) -> u64 {
        self.max_pages as u64 * (self.page_size as u64).pow(2)
    }

    /// The block size an allocation of `size` texels gets: the next power of two within
    /// [`min_size`, `page_size`]; `None` when it exceeds a page.
    pub fn block_size(&self, size: u32) -> Option<u32> {
        let s = size.max(self.min_size).checked_next_power_of_two()?;
        (s <= self.page_size).then_some(s)
    }

    fn level(&self, size: u32) -> usize {
        (self.page_size / size).trailing_zeros() as usize
    }

    /// A block of at least `size`² texels (see [`AtlasAllocator::block_size`]), the first
    /// free one in (page, y, x) order of the smallest free level that holds one.
    pub fn allocate(&mut self, size: u32) -> Option<Block> {
        let size = self.block_size(size)?;
        let want = self.level(size);
        let from = loop {
            if let Some(l) = (0..=want).rev().find(|&l| !self.free[l].is_empty()) {
                break l;
            }
            if self.pages >= self.max_pages {
                return None;
            }
            self.free[0].insert((self.pages, 0, 0));
            self.pages += 1;
        };
        let (page, y, x) = self.free[from].pop_first().expect("non-empty");
        for l in from + 1..=want {
            let s = self.page_size >> l;
            // Keep the first quarter, free the other three.
            self.free[l].insert((page, y, x + s));
            self.free[l].insert((page, y + s, x));
            self.free[l].insert((page, y + s, x + s));
        }
        self.used_texels += (size as u64).pow(2);
        Some(Block { page, x, y, size })
    }

    /// Returns `b` (from [`AtlasAllocator::allocate`], not yet freed) to the free blocks.
    pub fn free(&mut self, b: Block) {
        self.used_texels -= (b.size as u64).pow(2);
        let (mut x, mut y, mut size) = (b.x, b.y, b.size);
        let mut l = self.level(size);
        while l > 0 {
            let (px, py) = (x & !(2 * size - 1), y & !(2 * size - 1));
            let quads = [
                (px, py),
                (px + size, py),
                (px, py + size),
                (px + size, py + size),
            ];
            let buddies_free = quads
                .iter()
                .filter(|&&q| q != (x, y))
                .all(|&(qx, qy)| self.free[l].contains(&(b.page, qy, qx)));
            if !buddies_free {
                break;
            }
            for (qx, qy) in quads.into_iter().filter(|&q| q != (x, y)) {
                self.free[l].remove(&(b.page, qy, qx));
            }
            (x, y, size) = (px, py, size * 2);
            l -= 1;
        }
        self.free[l].insert((b.page, y, x));
    }
}

fn prev_pow2(v: u32) -> u32 {
    1 << (31 - v.max(1).leading_zeros())
}
