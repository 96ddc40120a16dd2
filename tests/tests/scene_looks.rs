//! A scene that uses issue 19's keys (built-in shapes, a smoothed OBJ, exposure and the ACES curve) rendered
//! by two real workers is `farm render`'s image byte for byte: the exposure and tone curve reach the workers
//! through the job's settings and are applied there as `farm render` applies them, to the PNG and not to the
//! EXR.

use std::path::Path;
use std::process::Command;

use farm_tests::bins::binary;
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::scenes::reference_png;
use farm_tests::temp::TempDir;

/// A floor, a box, a glass ball and a smoothed glass cow, exposed up and tone mapped.
const SCENE: &str = r#"
[camera]
eye = [0, 1.6, 5]
look_at = [0, 0.5, 0]
fov_y = 40

[render]
width = 96
height = 72
spp = 4
caustics = "off"
background = [0.3, 0.4, 0.5]
exposure = 0.75
tone_map = "aces"

[[light]]
position = [3, 5, 4]
intensity = 1.5

[material.glass]
kd = 0
ks = 0.6
ns = 300
kr = 1
kt = 1
fresnel = true

[material.floor]
kd = [0.7, 0.6, 0.5]

[[mesh]]
obj = "spot.obj"
material = "glass"
normals = "smooth"
rotate = [0, 150, 0]
translate = [0.9, 0.75, 0]

[[plane]]
material = "floor"
scale = 10

[[box]]
scale = [0.8, 1.2, 0.8]
rotate = [0, 25, 0]
translate = [-1.3, 0.6, -0.5]

[[sphere]]
material = "glass"
scale = 0.45
translate = [-0.2, 0.45, 1]
"#;

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|error| panic!("reading {}: {error}", path.display()))
}

#[test]
fn shapes_smooth_normals_exposure_and_aces_through_two_workers_are_farm_renders_bytes() {
    let scenes = TempDir::new("scene-looks-files");
    let spot = farm_tests::shared_dir().join("scenes").join("models").join("spot.obj");
    if let Err(error) = std::fs::copy(&spot, scenes.join("spot.obj")) {
        panic!("copying {}: {error}", spot.display());
    }
    let scene = scenes.join("scene.toml");
    if let Err(error) = std::fs::write(&scene, SCENE) {
        panic!("writing the scene: {error}");
    }
    let reference = reference_png(Some(&scene), &[]);
    let plain = scenes.join("plain.toml");
    if let Err(error) = std::fs::write(&plain, SCENE.replace("exposure = 0.75\ntone_map = \"aces\"\n", "")) {
        panic!("writing the scene: {error}");
    }
    assert!(reference != reference_png(Some(&plain), &[]), "exposure and tone map changed nothing");

    let mut farm = TestFarm::start("scene-looks", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let scene_arg = scene.display().to_string();
    let png = farm.dir.join("looks.png");
    let run = farm.farm(&["submit", &scene_arg, "-o", &png.display().to_string(), "--tile", "16"]);
    assert_success(&run, "farm submit (PNG)");
    assert!(read(&png) == reference, "the farm's PNG differs from farm render's");

    // The EXR holds the rendered values: the same as farm render's EXR, exposure and curve left out.
    let exr = farm.dir.join("looks.exr");
    let run = farm.farm(&["submit", &scene_arg, "-o", &exr.display().to_string(), "--tile", "16"]);
    assert_success(&run, "farm submit (EXR)");
    let local_exr = farm.dir.join("local.exr");
    let local = Command::new(binary("farm"))
        .args(["render", &scene_arg, "-o", &local_exr.display().to_string()])
        .output()
        .unwrap_or_else(|error| panic!("running farm render: {error}"));
    assert_success(&local, "farm render (EXR)");
    assert!(read(&exr) == read(&local_exr), "the farm's EXR differs from farm render's");
    let plain_exr = farm.dir.join("plain.exr");
    let local = Command::new(binary("farm"))
        .args(["render", &plain.display().to_string(), "-o", &plain_exr.display().to_string()])
        .output()
        .unwrap_or_else(|error| panic!("running farm render: {error}"));
    assert_success(&local, "farm render (plain EXR)");
    assert!(read(&exr) == read(&plain_exr), "the exposure or tone curve reached the EXR");
}
