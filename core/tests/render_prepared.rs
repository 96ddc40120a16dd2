//! The prepared scene is what a farm ships to its workers: after a round trip through serde it must render
//! the same bytes as before.

use farm_core::render::{default_scene, encode, render_tile, Image, ImageFormat, PreparedScene, RenderOverrides, Tile};

#[test]
fn a_serialized_prepared_scene_renders_the_same_bytes() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let overrides =
        RenderOverrides { width: Some(40), height: Some(30), spp: None, max_depth: None, ..Default::default() };
    let settings = match overrides.apply(&scene.render) {
        Ok(settings) => settings,
        Err(error) => panic!("{error}"),
    };
    let prepared = PreparedScene::prepare(scene);
    let shipped: PreparedScene = match serde_json::to_string(&prepared).map(|json| serde_json::from_str(&json)) {
        Ok(Ok(prepared)) => prepared,
        _ => panic!("the prepared scene does not survive serialization"),
    };
    assert_eq!(shipped.scene(), prepared.scene());
    let tile = Tile { x: 0, y: 0, width: 40, height: 30 };
    let png = |prepared: &PreparedScene| {
        let pixels = render_tile(prepared, &settings, tile).ok()?;
        encode(&Image::from_tiles(40, 30, [&pixels]).ok()?, ImageFormat::Png8).ok()
    };
    let (before, after) = (png(&prepared), png(&shipped));
    assert!(before.is_some());
    assert_eq!(before, after);
}
