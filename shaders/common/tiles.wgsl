// The 16×16-pixel tile grid of tiled lighting.
const TILE: u32 = 16u;

fn tile_index(view: View, tile: vec2<u32>) -> u32 {
    let tiles_x = (u32(view.size.x) + TILE - 1u) / TILE;
    return tile.y * tiles_x + tile.x;
}
