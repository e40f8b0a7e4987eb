//! The game example, headless: its frames are lit (not black, not white), its lights
//! move between frames, the HUD is drawn, and its bake is kept up to date.

#[path = "../examples/game.rs"]
mod game;

use lamplight::ecs::{HeadlessRun, LamplightWindowPlugin};

fn run(name: &str, frames: u64) -> (image::RgbaImage, serde_json::Value) {
    let dir = std::env::temp_dir().join(format!("lamplight-game-{name}-{}", std::process::id()));
    let run = HeadlessRun {
        frames,
        png: dir.join("game.png"),
        stats: dir.join("game.json"),
        step: 1.0 / 30.0,
    };
    let window = LamplightWindowPlugin {
        size: (480, 270),
        headless: Some(run.clone()),
        ..Default::default()
    };
    let mut app = game::build(window).expect("the game builds");
    assert_eq!(app.run(), bevy_app::AppExit::Success);
    let img = image::open(&run.png).unwrap().to_rgba8();
    let json = serde_json::from_slice(&std::fs::read(&run.stats).unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    (img, json)
}

fn luma(p: &image::Rgba<u8>) -> f64 {
    0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64
}

#[test]
fn headless_game_is_lit_its_lights_move_and_the_hud_shows() {
    let (img, json) = run("three", 3);
    assert_eq!(img.dimensions(), (480, 270));
    let n = (480 * 270) as f64;
    let mean = img.pixels().map(luma).sum::<f64>() / n;
    let black = img.pixels().filter(|p| luma(p) < 3.0).count() as f64 / n;
    let white = img.pixels().filter(|p| luma(p) > 250.0).count() as f64 / n;
    assert!(mean > 15.0 && mean < 200.0, "mean luma {mean}");
    assert!(black < 0.25 && white < 0.1, "black {black}, white {white}");

    let frames = json["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 3);
    for f in frames {
        let lights = f["lights"].as_u64().unwrap();
        assert!(
            lights >= (game::TORCHES + game::LANTERNS) as u64,
            "{lights} lights"
        );
        let stats = &f["stats"];
        let hud = stats["passes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == "hud")
            .expect("the HUD pass is in the graph");
        assert_eq!(hud["ran"], true, "{hud}");
        assert!(
            stats["lightmapped_instances"].as_u64().unwrap() > 30,
            "{stats}"
        );
        assert!(stats["shadow_maps"].as_array().unwrap().len() >= 3);
    }
    // Torches flicker and lanterns sway every frame; shots are added.
    for f in &frames[1..] {
        let moved = f["lights_moved"].as_u64().unwrap();
        assert!(
            moved as usize >= game::TORCHES + game::LANTERNS,
            "{moved} lights moved"
        );
    }
    assert!(
        frames[2]["lights"].as_u64() > frames[0]["lights"].as_u64(),
        "shots are fired"
    );

    // The HUD: bright text pixels in the dark box at the top left.
    let bright = (8..200)
        .flat_map(|x| (8..60).map(move |y| (x, y)))
        .filter(|&(x, y)| luma(img.get_pixel(x, y)) > 170.0)
        .count();
    assert!(bright > 150, "HUD text pixels: {bright}");

    // Another frame count is another image: the scene moves.
    let (one, _) = run("one", 1);
    let differ = img
        .pixels()
        .zip(one.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differ as f64 > 0.05 * n,
        "{differ} pixels differ between frames 1 and 3"
    );
}

#[test]
fn the_game_bake_is_checked_not_redone() {
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(game::SCENE);
    let first = lamplight::bake::bake_if_changed(&scene, &game::bake_dir(), &game::bake_settings())
        .unwrap();
    let second =
        lamplight::bake::bake_if_changed(&scene, &game::bake_dir(), &game::bake_settings())
            .unwrap();
    assert!(
        !second.baked,
        "an unchanged courtyard is not baked again (first: {first:?})"
    );
}
