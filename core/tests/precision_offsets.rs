//! Where secondary rays start (issue 12, point 3): off the surface by the hit point's own error bound, so that
//! no ray meets the surface it leaves (no acne: the default scene's green wall, the reason the old offset grew to
//! 256 ulps of the largest corner), and no light leaks through a thin wall or under an object standing on a
//! floor: at the origin, far from it (with the scene's coordinates left there, so the bounds work on large
//! numbers), and on a floor 10^5 wide beside a small object.

use crate::support::precision::{cuboid, floor, icosphere, SceneSpec, OFFSET};
use farm_core::geometry::{Ray, SurfacePoint};
use farm_core::octree::RayScratch;
use farm_core::render::{default_scene, PreparedScene, PrimaryRays};
use farm_core::scene::{Scene, SceneBundle};
use farm_core::shading::normal::SurfaceNormals;
use glam::{DVec3, Vec3};

/// A shadow ray the shader would cast from the hit of `ray` on `triangle` at `(u, v)` towards `light`: whether
/// it meets the plane it starts from (acne), and whether anything blocks it (the point is in shadow).
fn shadow_ray(prepared: &PreparedScene, ray: &Ray, triangle: u32, u: f32, v: f32, light: Vec3) -> (bool, bool) {
    let scene = prepared.scene();
    let positions = scene.triangles[triangle as usize].positions;
    let at = SurfacePoint::at_hit(ray.origin, ray.direction, &positions, u, v);
    let normals = SurfaceNormals::at(&scene.triangles[triangle as usize], u, v, ray.direction);
    let origin = at.spawn_origin(normals.geometric, light - at.point);
    let towards = light - origin;
    let distance = towards.length();
    let shadow = Ray::new(origin, towards / distance);
    let mut scratch = RayScratch::new();
    let hit = prepared.octree().nearest_robust(&shadow, distance, &mut scratch);
    let own_plane = hit.is_some_and(|hit| {
        let other = scene.triangles[hit.triangle as usize].positions;
        let normal = (positions[1] - positions[0]).cross(positions[2] - positions[0]).normalize();
        let apart = other.iter().map(|p| normal.dot(*p - positions[0]).abs()).fold(0.0, f32::max);
        apart <= 1e-3 * (positions[1] - positions[0]).length()
    });
    (own_plane, hit.is_some())
}

/// Every pixel of a `width` x `height` view of the scene: its primary hit's shadow ray towards each light must
/// not meet its own surface. Returns how many hits were checked on triangles of `material` and in all.
fn assert_no_acne(prepared: &PreparedScene, width: u32, height: u32, material: &str, what: &str) -> (usize, usize) {
    let scene = prepared.scene();
    let camera = PrimaryRays::new(&scene.render.camera, width, height);
    let mut scratch = RayScratch::new();
    let (mut on_material, mut checked, mut acne) = (0, 0, Vec::new());
    for y in 0..height {
        for x in 0..width {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            let Some(hit) = prepared.octree().nearest_robust(&ray, f32::INFINITY, &mut scratch) else { continue };
            let triangle = &scene.triangles[hit.triangle as usize];
            let normals = SurfaceNormals::at(triangle, hit.u, hit.v, ray.direction);
            for light in &scene.lights {
                let at = SurfacePoint::at_hit(ray.origin, ray.direction, &triangle.positions, hit.u, hit.v);
                if normals.geometric.dot(light.position - at.point) <= 0.0 {
                    continue;
                }
                checked += 1;
                on_material += usize::from(scene.materials[triangle.material as usize].name == material);
                if shadow_ray(prepared, &ray, hit.triangle, hit.u, hit.v, light.position).0 {
                    acne.push((x, y));
                }
            }
        }
    }
    assert!(
        acne.is_empty(),
        "{what}: {} of {checked} shadow rays meet their own surface, at {:?}",
        acne.len(),
        &acne[..acne.len().min(5)]
    );
    (on_material, checked)
}

/// The default scene with every position moved by `offset` and the anchor at the world's origin: the same
/// triangles with large coordinates.
fn moved_without_anchor(scene: &Scene, offset: DVec3) -> Scene {
    let moved = |p: Vec3| (p.as_dvec3() + scene.anchor + offset).as_vec3();
    let mut far = scene.clone();
    far.anchor = DVec3::ZERO;
    for triangle in &mut far.triangles {
        triangle.positions = triangle.positions.map(moved);
    }
    for light in &mut far.lights {
        light.position = moved(light.position);
    }
    far.render.camera.eye = moved(far.render.camera.eye);
    far.render.camera.look_at = moved(far.render.camera.look_at);
    far
}

#[test]
fn the_default_scenes_green_wall_has_no_acne_near_or_far_from_the_origin() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let (green, checked) = assert_no_acne(&PreparedScene::prepare(scene.clone()), 200, 150, "green", "at the origin");
    assert!(green > 1500 && checked > 15_000, "{green} green-wall hits of {checked}");
    for offset in [DVec3::new(1e5, 0.0, 0.0), OFFSET * 3.0] {
        let far = PreparedScene::prepare(moved_without_anchor(&scene, offset));
        let (green, _) = assert_no_acne(&far, 200, 150, "green", &format!("moved by {offset}, not anchored"));
        assert!(green > 1500, "{green}");
    }
}

/// Which of `points` on the floor (world coordinates) are lit: the shader's shadow ray from each,
/// as a ray straight down onto it finds it.
fn lit(prepared: &PreparedScene, floor_triangles: [u32; 2], points: &[DVec3]) -> Vec<bool> {
    let scene = prepared.scene();
    let light = scene.lights[0].position;
    points
        .iter()
        .map(|world| {
            let local = (*world - prepared.anchor()).as_vec3();
            let down = Ray::new(local + Vec3::Y * 0.5, Vec3::NEG_Y);
            // The floor triangle under the point, found among the floor's own (the ray may meet the object
            // first: it is the floor's shadow that is in question).
            let triangle = floor_triangles
                .into_iter()
                .find(|&t| {
                    let [a, b, c] = scene.triangles[t as usize].positions;
                    farm_core::geometry::watertight::WatertightRay::new(&down)
                        .intersect(&[a, b, c], f32::INFINITY)
                        .is_some()
                })
                .unwrap_or_else(|| panic!("no floor under {world}"));
            let [a, b, c] = scene.triangles[triangle as usize].positions;
            let hit = farm_core::geometry::watertight::WatertightRay::new(&down).intersect(&[a, b, c], f32::INFINITY);
            let (_, u, v) = hit.unwrap_or_else(|| panic!("no hit"));
            !shadow_ray(prepared, &down, triangle, u, v, light).1
        })
        .collect()
}

/// Where along `points` the light changes: the indices `i` at which point `i` differs from point `i - 1`.
fn transitions(lit: &[bool]) -> Vec<usize> {
    (1..lit.len()).filter(|&i| lit[i] != lit[i - 1]).collect()
}

/// A scene of an object standing on a floor, lit from the side so it throws a shadow across the floor.
fn standing(
    object: (&'static str, crate::support::precision::Mesh),
    floor_mesh: crate::support::precision::Mesh,
) -> SceneSpec<'static> {
    SceneSpec {
        meshes: vec![(object.0, object.1, "kd = 0.8"), ("floor", floor_mesh, "kd = 0.75")],
        light: DVec3::new(1.6, 2.4, 0.3),
        eye: DVec3::new(0.5, 1.5, 3.0),
        look_at: DVec3::new(0.0, 0.2, 0.0),
        fov_y: 40.0,
        render: "width = 32\nheight = 24",
    }
}

/// The prepared scene of `spec` moved by `offset`, with its default anchor or the world's origin.
fn prepared(spec: &SceneSpec, offset: DVec3, anchored: bool) -> PreparedScene {
    let bundle: SceneBundle = spec.bundle(offset);
    let scene = if anchored { Scene::load(&bundle) } else { Scene::load_with_anchor(&bundle, DVec3::ZERO) };
    match scene {
        Ok(scene) => PreparedScene::prepare(scene),
        Err(error) => panic!("{error}"),
    }
}

/// The floor's two triangles: the last mesh's.
fn floor_of(prepared: &PreparedScene) -> [u32; 2] {
    let n = prepared.scene().triangles.len() as u32;
    [n - 2, n - 1]
}

#[test]
fn a_sphere_on_a_floor_casts_the_same_contact_shadow_at_the_origin_far_away_and_on_a_huge_floor() {
    let radius = 0.5;
    let ball = || ("ball", icosphere(4, radius, DVec3::new(0.0, radius, 0.0)));
    // The floor under the ball, along the line from under the light through the contact point and beyond.
    let towards_light = DVec3::new(1.6, 0.0, 0.3).normalize();
    let samples: Vec<f64> = (0..=2000).map(|i| -2.0 + i as f64 * 0.002).collect();
    let line = |offset: DVec3| -> Vec<DVec3> { samples.iter().map(|&s| offset + towards_light * s).collect() };

    let near = standing(ball(), floor(-4.0, 4.0, -4.0, 4.0, 0.0));
    let origin = prepared(&near, DVec3::ZERO, true);
    let reference = transitions(&lit(&origin, floor_of(&origin), &line(DVec3::ZERO)));
    assert_eq!(reference.len(), 2, "a shadow from near the contact point to beyond it: {reference:?}");
    assert!(
        samples[reference[0]] < -0.3 && samples[reference[1]] > 0.0 && samples[reference[1]] < 0.3,
        "{reference:?}"
    );

    // 1% of the ball's size is 0.01: 5 samples.
    let tolerance = 0.01 * 2.0 * radius;
    let compare = |what: &str, found: Vec<usize>| {
        assert_eq!(found.len(), reference.len(), "{what}: transitions {found:?} against {reference:?}");
        for (a, b) in found.iter().zip(&reference) {
            let shift = (samples[*a] - samples[*b]).abs();
            assert!(shift <= tolerance, "{what}: the shadow's edge moved by {shift} ({found:?} against {reference:?})");
        }
    };
    let far = OFFSET;
    let unanchored = prepared(&near, far, false);
    compare("moved by OFFSET, not anchored", transitions(&lit(&unanchored, floor_of(&unanchored), &line(far))));
    let anchored = prepared(&near, far * 300.0, true);
    compare("moved by 300 OFFSET", transitions(&lit(&anchored, floor_of(&anchored), &line(far * 300.0))));
    // The same ball, light and camera 4e4 from the centre of a floor 1e5 wide.
    let huge = standing(ball(), floor(-9e4, 1e4, -5e4, 5e4, 0.0));
    let wide = prepared(&huge, DVec3::ZERO, true);
    compare("on a floor 1e5 wide", transitions(&lit(&wide, floor_of(&wide), &line(DVec3::ZERO))));
}

#[test]
fn no_light_leaks_through_a_thin_wall_or_under_a_box_standing_on_the_floor() {
    // A wall 0.02 thick, 1.5 high, standing on the floor between the light and the floor behind it.
    let wall = || ("wall", cuboid(DVec3::new(0.5, 0.0, -2.0), DVec3::new(0.52, 1.5, 2.0)));
    let spec = standing(wall(), floor(-4.0, 4.0, -4.0, 4.0, 0.0));
    // Behind the wall, from its foot out to where its shadow ends: all dark; in front of it, all lit.
    let shadow_end = 0.5 - 1.5 * (1.6 - 0.52) / (2.4 - 1.5);
    let behind: Vec<DVec3> =
        (0..400).map(|i| DVec3::new(0.5 - 1e-4 - i as f64 * (0.5 - shadow_end - 0.01) / 400.0, 0.0, 0.0)).collect();
    let in_front: Vec<DVec3> = (0..100).map(|i| DVec3::new(0.52 + 1e-4 + i as f64 * 0.01, 0.0, 0.0)).collect();
    for (what, offset, anchored) in [
        ("at the origin", DVec3::ZERO, true),
        ("moved, not anchored", OFFSET, false),
        ("moved far", OFFSET * 300.0, true),
    ] {
        let scene = prepared(&spec, offset, anchored);
        let at = |points: &[DVec3]| points.iter().map(|p| *p + offset).collect::<Vec<_>>();
        let dark = lit(&scene, floor_of(&scene), &at(&behind));
        assert!(
            dark.iter().all(|lit| !lit),
            "{what}: {} of {} points behind the wall are lit",
            dark.iter().filter(|l| **l).count(),
            dark.len()
        );
        let bright = lit(&scene, floor_of(&scene), &at(&in_front));
        assert!(bright.iter().all(|lit| *lit), "{what}: points in front of the wall are in shadow");
    }
    // A box standing on the floor, the light low: the floor right behind its foot is dark.
    let block = || ("block", cuboid(DVec3::new(-0.25, 0.0, -0.25), DVec3::new(0.25, 0.5, 0.25)));
    let spec = standing(block(), floor(-4.0, 4.0, -4.0, 4.0, 0.0));
    let foot: Vec<DVec3> = (0..200).map(|i| DVec3::new(-0.25 - 1e-5 - i as f64 * 1e-3, 0.0, 0.0)).collect();
    for (what, offset, anchored) in [("at the origin", DVec3::ZERO, true), ("moved, not anchored", OFFSET, false)] {
        let scene = prepared(&spec, offset, anchored);
        let points: Vec<DVec3> = foot.iter().map(|p| *p + offset).collect();
        let at_foot = lit(&scene, floor_of(&scene), &points);
        assert!(at_foot.iter().all(|lit| !lit), "{what}: light leaks under the box: {:?}", transitions(&at_foot));
    }
}
