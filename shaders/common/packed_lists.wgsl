// Light lists of 16-bit indices, two to a 32-bit word: a list of capacity C (even)
// starting at entry `base` (a multiple of C) holds entry k in word (base + k) / 2, low
// half for even k. The shading loop reads one word for two lights, half the loads of
// one index per word. The writer declares `list_words: array<atomic<u32>>`.
//
// The buffer is cleared before the culling, so a write is one `atomicOr` (two writers
// share a word). A light index above 0xffff cannot be stored; `list_entry_fits` says
// so and the writer then marks its list overflowing, so those pixels light with every
// light.
const LIST_INDEX_MAX: u32 = 0xffffu;

fn list_entry_fits(i: u32) -> bool {
    return i <= LIST_INDEX_MAX;
}

fn store_list_entry(entry: u32, i: u32) {
    atomicOr(&list_words[entry >> 1u], i << ((entry & 1u) * 16u));
}
