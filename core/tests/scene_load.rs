//! Loading a small scene built in memory: triangle order and fan splitting, the transform, materials from
//! MTL per `illum`, and the TOML material override.

use farm_core::render::PreparedScene;
use farm_core::scene::{CausticsMode, Falloff, Material, Scene, SceneBundle, Triangle};
use glam::{DVec3, Vec3};

const SCENE: &str = r#"
[camera]
eye = [0, 0, 10]
look_at = [0, 0, 0]
fov_y = 45

[render]
width = 320
height = 200
spp = 9
ambient = 0.25
falloff = "inverse_square"
caustics = "off"

[[light]]
position = [1, 2, 3]
color = [1, 0.5, 0.25]
intensity = 20

[[mesh]]
obj = "models/shapes.obj"

[[mesh]]
obj = "./models/../models/shapes.obj"
material = "gold"
scale = [2, 3, 4]
rotate = [30, 45, 60]
translate = [1, 2, 3]

[material.gold]
kd = [0.8, 0.6, 0.2]
ks = 0.5
kr = 0.25
fresnel = true
"#;

/// A quad, a pentagon, a triangle with negative indices, and a last face that goes back to the first
/// material, so a loader that grouped faces by material or object would be caught.
const SHAPES: &str = "\
mtllib shapes.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 3 0 0
v 4 0 0
v 4.5 1 0
v 3.5 2 0
v 2.5 1 0
vn 0 0 1
usemtl matte
f 1//1 2//1 3//1 4//1
o pentagon
usemtl shiny
f 5 6 7 8 9
g tri
usemtl glass
f -3 -2 -1
usemtl matte
f 1 3 2
";

const SHAPES_MTL: &str = "\
newmtl matte
Kd 0.5 0.5 0.5
Ks 1 1 1
illum 1

newmtl shiny
Ka 0.1 0.2 0.3
Kd 0.4
Ks 0.9 0.8 0.7
Ns 100
illum 3

newmtl glass
Kd 0 0 0
Ks 0.2 0.2 0.2
Tf 0.9 0.95 1
Ni 1.33
illum 7
";

fn bundle(files: &[(&str, &str)]) -> SceneBundle {
    let files = files.iter().map(|(name, text)| (name.to_string(), text.as_bytes().to_vec()));
    SceneBundle::from_memory("scene.toml", files).expect("valid bundle")
}

fn shapes_scene() -> Scene {
    let bundle = bundle(&[("scene.toml", SCENE), ("models/shapes.obj", SHAPES), ("models/shapes.mtl", SHAPES_MTL)]);
    // At the world's origin, so that positions are the files' own.
    Scene::load_with_anchor(&bundle, DVec3::ZERO).expect("the scene loads")
}

fn material_of<'a>(scene: &'a Scene, triangle: &Triangle) -> &'a Material {
    &scene.materials[triangle.material as usize]
}

fn close(a: Vec3, b: Vec3, tolerance: f32) -> bool {
    (a - b).abs().max_element() <= tolerance
}

#[test]
fn triangles_are_fan_split_in_file_order() {
    let scene = shapes_scene();
    let v = |x: f32, y: f32| Vec3::new(x, y, 0.0);
    let (v1, v2, v3, v4) = (v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0), v(0.0, 1.0));
    let (v5, v6, v7, v8, v9) = (v(3.0, 0.0), v(4.0, 0.0), v(4.5, 1.0), v(3.5, 2.0), v(2.5, 1.0));
    let expected = [[v1, v2, v3], [v1, v3, v4], [v5, v6, v7], [v5, v7, v8], [v5, v8, v9], [v7, v8, v9], [v1, v3, v2]];
    assert_eq!(scene.triangles.len(), 2 * expected.len(), "two meshes of the same OBJ");
    // The first mesh has no transform: positions are exactly the file's.
    assert_eq!(&scene.triangle_positions()[..expected.len()], &expected);
    assert!(scene.triangles.iter().all(|triangle| !triangle.degenerate));
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);

    // Normals only on the quad, whose corners all have `//1`.
    let n = Vec3::Z;
    assert_eq!(scene.triangles[0].normals, Some([n, n, n]));
    assert_eq!(scene.triangles[1].normals, Some([n, n, n]));
    assert!(scene.triangles[2..7].iter().all(|triangle| triangle.normals.is_none()));
}

#[test]
fn settings_lights_and_camera_are_read() {
    let scene = shapes_scene();
    assert_eq!((scene.render.width, scene.render.height), (320, 200));
    assert_eq!(scene.render.spp, 9);
    assert_eq!(scene.render.samples_per_side(), 3);
    assert_eq!(scene.render.max_depth, 5);
    assert_eq!(scene.render.ambient, Vec3::splat(0.25));
    assert_eq!(scene.render.background, Vec3::ZERO);
    assert_eq!(scene.render.falloff, Falloff::InverseSquare);
    assert_eq!(scene.render.caustics, CausticsMode::Off);
    assert_eq!(scene.render.camera.eye, Vec3::new(0.0, 0.0, 10.0));
    assert_eq!(scene.render.camera.up, Vec3::Y);
    assert_eq!(scene.render.camera.fov_y_degrees, 45.0);
    assert_eq!(scene.lights.len(), 1);
    assert_eq!(scene.lights[0].position, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(scene.lights[0].color, Vec3::new(1.0, 0.5, 0.25));
    assert_eq!(scene.lights[0].intensity, 20.0);
}

#[test]
fn by_default_the_scene_is_stored_relative_to_its_eye() {
    let bundle = bundle(&[("scene.toml", SCENE), ("models/shapes.obj", SHAPES), ("models/shapes.mtl", SHAPES_MTL)]);
    let scene = Scene::load(&bundle).expect("the scene loads");
    assert_eq!(scene.anchor, DVec3::new(0.0, 0.0, 10.0));
    assert_eq!(scene.render.camera.eye, Vec3::ZERO);
    assert_eq!(scene.lights[0].position, Vec3::new(1.0, 2.0, -7.0));
    assert_eq!(scene.triangles[0].positions[0], Vec3::new(0.0, 0.0, -10.0));
    assert_eq!(PreparedScene::prepare(scene).anchor(), DVec3::new(0.0, 0.0, 10.0));
}

/// The transform of the spec, worked out step by step: scale, then x, then y, then z, then translate.
fn reference_transform(p: [f64; 3]) -> [f64; 3] {
    let [x, y, z] = [p[0] * 2.0, p[1] * 3.0, p[2] * 4.0];
    let (s, c) = 30f64.to_radians().sin_cos();
    let [x, y, z] = [x, c * y - s * z, s * y + c * z];
    let (s, c) = 45f64.to_radians().sin_cos();
    let [x, y, z] = [c * x + s * z, y, -s * x + c * z];
    let (s, c) = 60f64.to_radians().sin_cos();
    let [x, y, z] = [c * x - s * y, s * x + c * y, z];
    [x + 1.0, y + 2.0, z + 3.0]
}

#[test]
fn the_transform_scales_then_rotates_about_x_y_z_then_translates() {
    let scene = shapes_scene();
    // Vertex 3, (1, 1, 0), is the third corner of the second mesh's first triangle.
    let moved = scene.triangles[7].positions[2];
    // Worked out by hand: scale (2, 3, 0); about x 30: (2, 2.598076, 1.5); about y 45:
    // (2.474874, 2.598076, -0.353553); about z 60: (-1.012563, 3.442342, -0.353553); translate.
    let by_hand = Vec3::new(-0.012563, 5.442342, 2.646447);
    assert!(close(moved, by_hand, 1e-5), "{moved} vs {by_hand}");
    let [x, y, z] = reference_transform([1.0, 1.0, 0.0]);
    assert!(close(moved, Vec3::new(x as f32, y as f32, z as f32), 1e-6));
    // Rotating in another order gives a clearly different point, so the check above means something.
    let other_order = {
        let (s, c) = 60f64.to_radians().sin_cos();
        let [x, y, z] = [c * 2.0 - s * 3.0, s * 2.0 + c * 3.0, 0.0];
        let (s, c) = 30f64.to_radians().sin_cos();
        let [x, y, z] = [x, c * y - s * z, s * y + c * z];
        let (s, c) = 45f64.to_radians().sin_cos();
        Vec3::new((c * x + s * z + 1.0) as f32, (y + 2.0) as f32, (-s * x + c * z + 3.0) as f32)
    };
    assert!(!close(moved, other_order, 0.1), "{moved} vs {other_order}");

    // Every other vertex of the mesh moves the same way.
    for (original, placed) in scene.triangles[..7].iter().zip(&scene.triangles[7..]) {
        for (a, b) in original.positions.iter().zip(placed.positions) {
            let [x, y, z] = reference_transform([a.x, a.y, a.z].map(f64::from));
            assert!(close(b, Vec3::new(x as f32, y as f32, z as f32), 1e-5), "{a} -> {b}");
        }
    }
}

#[test]
fn normals_go_through_the_inverse_transpose_and_are_unit() {
    let scene = shapes_scene();
    let normals = scene.triangles[7].normals.expect("the quad keeps its normals");
    // Inverse transpose of rotation * scale = rotation * scale^-1: rotate (0, 0, 1/4).
    let rotated = {
        let [x, y, z] = reference_transform([0.0, 0.0, 0.25 / 4.0]);
        let [ox, oy, oz] = reference_transform([0.0, 0.0, 0.0]);
        Vec3::new((x - ox) as f32, (y - oy) as f32, (z - oz) as f32).normalize()
    };
    for normal in normals {
        assert!((normal.length() - 1.0).abs() < 1e-6);
        assert!(close(normal, rotated, 1e-5), "{normal} vs {rotated}");
    }
    // The geometric normal of the transformed quad agrees (up to sign), as it must for a flat mesh.
    let [a, b, c] = scene.triangles[7].positions;
    let geometric = (b - a).cross(c - a).normalize();
    assert!(close(geometric, rotated, 1e-5) || close(geometric, -rotated, 1e-5));
}

#[test]
fn mtl_materials_are_mapped_and_the_toml_material_overrides_them() {
    let scene = shapes_scene();
    let names: Vec<&str> = scene.triangles.iter().map(|t| material_of(&scene, t).name.as_str()).collect();
    assert_eq!(
        names,
        [
            "matte", "matte", "shiny", "shiny", "shiny", "glass", "matte", "gold", "gold", "gold", "gold", "gold",
            "gold", "gold"
        ]
    );
    assert_eq!(scene.materials.len(), 4, "deduplicated: {:?}", scene.materials);
    assert_eq!(scene.triangles[0].material, scene.triangles[6].material);

    let matte = material_of(&scene, &scene.triangles[0]);
    // illum 1: diffuse only, Ks ignored; Ka defaults to Kd.
    assert_eq!(matte.kd, Vec3::splat(0.5));
    assert_eq!(matte.ka, Vec3::splat(0.5));
    assert_eq!(matte.ks, Vec3::ZERO);
    assert_eq!((matte.kr, matte.kt, matte.fresnel), (Vec3::ZERO, Vec3::ZERO, false));

    let shiny = material_of(&scene, &scene.triangles[2]);
    // illum 3: highlight and mirror reflection, both Ks; one-number Kd is gray.
    assert_eq!(shiny.ka, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(shiny.kd, Vec3::splat(0.4));
    assert_eq!(shiny.ks, Vec3::new(0.9, 0.8, 0.7));
    assert_eq!(shiny.kr, Vec3::new(0.9, 0.8, 0.7));
    assert_eq!(shiny.kt, Vec3::ZERO);
    assert_eq!(shiny.ns, 100.0);
    assert!(!shiny.fresnel);

    let glass = material_of(&scene, &scene.triangles[5]);
    // illum 7: refraction through Tf and reflection, with Fresnel.
    assert_eq!(glass.kt, Vec3::new(0.9, 0.95, 1.0));
    assert_eq!(glass.kr, Vec3::splat(0.2));
    assert_eq!(glass.ior, 1.33);
    assert!(glass.fresnel);

    let gold = material_of(&scene, &scene.triangles[7]);
    assert_eq!(
        *gold,
        Material {
            name: "gold".into(),
            ka: Vec3::new(0.8, 0.6, 0.2),
            kd: Vec3::new(0.8, 0.6, 0.2),
            ks: Vec3::splat(0.5),
            ns: 32.0,
            kr: Vec3::splat(0.25),
            kt: Vec3::ZERO,
            ior: 1.5,
            fresnel: true,
        }
    );
}

/// One triangle per material of `mtl`, in the order given, loaded as a scene; the materials in that order.
fn materials_of(mtl: &str, names: &[&str]) -> (Vec<Material>, Vec<String>) {
    let mut obj = String::from("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n");
    for name in names {
        obj.push_str(&format!("usemtl {name}\nf 1 2 3\n"));
    }
    let scene_toml = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 30\n\
                      [[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = \"m.obj\"\n";
    let scene =
        Scene::load(&bundle(&[("scene.toml", scene_toml), ("m.obj", &obj), ("m.mtl", mtl)])).expect("the scene loads");
    let materials = scene.triangles.iter().map(|t| material_of(&scene, t).clone()).collect();
    (materials, scene.warnings)
}

#[test]
fn every_illum_model_maps_as_documented() {
    let mut mtl = String::new();
    for illum in 0..=10 {
        // Ks, Tf and d all present, so each model shows which of them it uses.
        mtl.push_str(&format!(
            "newmtl i{illum}\nKd 0.5 0.6 0.7\nKs 0.3\nTf 0.2 0.4 0.6\nd 0.75\nNi 1.2\nillum {illum}\n"
        ));
    }
    let names: Vec<String> = (0..=10).map(|illum| format!("i{illum}")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let (materials, warnings) = materials_of(&mtl, &names);
    assert!(warnings.is_empty(), "{warnings:?}");
    let (ks, tf, dissolve, zero) = (Vec3::splat(0.3), Vec3::new(0.2, 0.4, 0.6), Vec3::splat(0.25), Vec3::ZERO);
    // (ks, kr, kt, fresnel) for illum 0..=10.
    let expected = [
        (zero, zero, dissolve, false),
        (zero, zero, dissolve, false),
        (ks, zero, dissolve, false),
        (ks, ks, zero, false),
        (ks, ks, tf, false),
        (ks, ks, zero, true),
        (ks, ks, tf, false),
        (ks, ks, tf, true),
        (ks, ks, zero, false),
        (zero, ks, tf, false),
        (ks, zero, dissolve, false),
    ];
    for (illum, (material, want)) in materials.iter().zip(expected).enumerate() {
        let got = (material.ks, material.kr, material.kt, material.fresnel);
        assert_eq!(got, want, "illum {illum}");
        assert_eq!(material.kd, Vec3::new(0.5, 0.6, 0.7), "illum {illum}");
        assert_eq!(material.ior, 1.2, "illum {illum}");
    }
}

#[test]
fn opacity_and_glass_transmission_defaults() {
    let mtl = "\
newmtl opaque_glass
Kd 0 0 0
illum 4
newmtl clear_glass
illum 4
d 1
newmtl tr_glass
Tr 0.25
illum 6
newmtl d_wins
Tr 0.5
d 0.75
newmtl tr_only
Tr 0.4
newmtl plain
newmtl strange
illum 42
newmtl bad_ni
Ni 0
";
    let names = ["opaque_glass", "clear_glass", "tr_glass", "d_wins", "tr_only", "plain", "strange", "bad_ni"];
    let (materials, warnings) = materials_of(mtl, &names);
    // No Tf and no opacity: fully transparent glass.
    assert_eq!(materials[0].kt, Vec3::ONE);
    // d 1 is opaque, so 1 - d = 0.
    assert_eq!(materials[1].kt, Vec3::ZERO);
    // Tr 0.25 is d 0.75.
    assert_eq!(materials[2].kt, Vec3::splat(0.25));
    // d wins over Tr whatever the order; illum defaults to 2, which turns dissolve into kt.
    assert_eq!(materials[3].kt, Vec3::splat(0.25));
    assert!((materials[4].kt - Vec3::splat(0.4)).abs().max_element() < 1e-6);
    // Nothing given: the default material's numbers under another name.
    assert_eq!(materials[5], Material { name: "plain".into(), ..Material::default_diffuse() });
    // Unknown illum: like 2, with a warning naming the file and line.
    assert_eq!(materials[6].kt, Vec3::ZERO);
    assert!(warnings.iter().any(|w| w.contains("m.mtl: line 16") && w.contains("illum 42")), "{warnings:?}");
    // Ni 0: default ior, with a warning.
    assert_eq!(materials[7].ior, 1.5);
    assert!(warnings.iter().any(|w| w.contains("m.mtl") && w.contains("Ni 0")), "{warnings:?}");
}

#[test]
fn faces_without_a_known_material_get_the_default_with_a_warning() {
    let obj = "mtllib none.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl missing\nf 1 3 2\nf 2 3 1\n";
    let scene_toml = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 30\n[[mesh]]\nobj = \"m.obj\"\n";
    let scene = Scene::load(&bundle(&[("scene.toml", scene_toml), ("m.obj", obj)])).expect("loads");
    assert_eq!(scene.triangles.len(), 3);
    assert_eq!(scene.materials, vec![Material::default_diffuse()]);
    let joined = scene.warnings.join("\n");
    assert!(joined.contains("m.obj: material library \"none.mtl\" not found"), "{joined}");
    assert!(joined.contains("usemtl \"missing\"") && joined.contains("2 triangles"), "{joined}");
    assert!(joined.contains("scene.toml: no [[light]]"), "{joined}");
}

#[test]
fn loading_is_deterministic_and_the_scene_round_trips_through_serde() {
    let first = shapes_scene();
    let second = shapes_scene();
    let bits = |scene: &Scene| -> Vec<u32> {
        scene.triangles.iter().flat_map(|t| t.positions).flat_map(|p| p.to_array()).map(f32::to_bits).collect()
    };
    assert_eq!(bits(&first), bits(&second));
    let text = toml::to_string(&first.render).expect("render settings serialize");
    assert!(text.contains("falloff = \"inverse_square\""), "{text}");
    assert!(text.contains("caustics = \"off\""), "{text}");
}
