//! The same scene prepared twice is the same blob, byte for byte, so its content hash names the scene and not
//! one preparation of it: a coordinator restarted on a stored bundle, or two coordinators, ship equal blobs.

use farm_core::caustics::CausticParams;
use farm_core::render::{default_scene, PreparedScene};
use farm_proto::blob::SceneBlob;

fn blob(pass_threads: usize) -> SceneBlob {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("the default scene: {error}"),
    };
    let prepared = PreparedScene::prepare_with(scene, &CausticParams { threads: pass_threads, ..Default::default() });
    assert!(!prepared.caustics().is_empty(), "the default scene has caustics, so the pass is part of the blob");
    match SceneBlob::encode(&prepared) {
        Ok(blob) => blob,
        Err(error) => panic!("encoding: {error}"),
    }
}

#[test]
fn preparing_a_scene_twice_gives_the_same_bytes() {
    let first = blob(1);
    let second = blob(2);
    assert_eq!(first.hash(), second.hash());
    assert!(first.bytes() == second.bytes(), "the blobs differ in bytes");

    // What a worker decodes encodes back to the very same blob.
    let decoded = match SceneBlob::decode(first.bytes(), first.hash()) {
        Ok(decoded) => decoded,
        Err(error) => panic!("decoding: {error}"),
    };
    let again = match SceneBlob::encode(&decoded) {
        Ok(blob) => blob,
        Err(error) => panic!("re-encoding: {error}"),
    };
    assert!(again.bytes() == first.bytes(), "decode then encode changed the bytes");
}
