//! A scene moved as a whole, far from the origin, renders the image it renders at the origin: positions are read
//! in f64 and the scene is stored relative to its eye (issue 12, point 1), and the caustic pass finds the same
//! beams and caustic triangles there (point 4).

use crate::support::precision::{code_difference, codes_and_caustic_flux, floor, icosphere, SceneSpec, OFFSET};
use farm_core::caustics::CausticStats;
use farm_core::render::PreparedScene;
use farm_core::scene::Scene;
use glam::DVec3;

/// A glass ball of radius 0.4 on a diffuse 8-unit floor, focusing a point light onto it, seen from in front.
fn glass_ball() -> SceneSpec<'static> {
    SceneSpec {
        meshes: vec![
            ("ball", icosphere(3, 0.4, DVec3::new(0.0, 0.4, 0.0)), "kd = 0\nkr = 1\nkt = 1\nior = 1.5\nfresnel = true"),
            ("floor", floor(-4.0, 4.0, -4.0, 4.0, 0.0), "kd = 0.75"),
        ],
        light: DVec3::new(0.9, 2.6, -0.7),
        eye: DVec3::new(0.3, 1.7, 2.4),
        look_at: DVec3::new(-0.1, 0.2, -0.1),
        fov_y: 45.0,
        render: "width = 160\nheight = 120\nmax_depth = 5\nambient = 0.1",
    }
}

/// The image's 8-bit codes, the caustics' light in view, and the caustic pass's statistics.
fn rendered(offset: DVec3) -> (Vec<[u8; 3]>, f64, CausticStats, DVec3) {
    let scene = match Scene::load(&glass_ball().bundle(offset)) {
        Ok(scene) => scene,
        Err(error) => panic!("loading the scene moved by {offset}: {error}"),
    };
    let prepared = PreparedScene::prepare(scene);
    let (codes, flux) = codes_and_caustic_flux(&prepared);
    (codes, flux, *prepared.caustics().stats(), prepared.anchor())
}

#[test]
fn a_scene_moved_far_from_the_origin_renders_the_same_image_and_caustics() {
    let (codes, flux, stats, anchor) = rendered(DVec3::ZERO);
    assert_eq!(anchor, glass_ball().eye);
    assert!(flux > 20.0, "the caustic is in view: {flux}");
    assert!(stats.caustic_triangles > 100 && stats.lost_fraction() < 0.05, "{stats:?}");
    for factor in [1.0, 10.0, 300.0] {
        let offset = OFFSET * factor;
        let (moved_codes, moved_flux, moved_stats, moved_anchor) = rendered(offset);
        assert!((moved_anchor - glass_ball().eye - offset).abs().max_element() < 1e-6, "anchored at the eye");
        let (share, largest) = code_difference(&codes, &moved_codes);
        println!(
            "moved by {offset}: {:.4}% of the pixels differ, by at most {largest}; caustic flux {moved_flux} \
             against {flux}; {} beams against {}, {} caustic triangles against {}",
            share * 100.0,
            moved_stats.beams,
            stats.beams,
            moved_stats.caustic_triangles,
            stats.caustic_triangles
        );
        assert!(share <= 0.001 && largest <= 2, "moved by {offset}: {share} of the pixels differ, by up to {largest}");
        assert!((moved_flux - flux).abs() <= 0.005 * flux, "moved by {offset}: caustic flux {moved_flux} vs {flux}");
        let close = |a: u64, b: u64| a.abs_diff(b) as f64 <= 0.005 * b as f64;
        assert!(close(moved_stats.beams, stats.beams), "beams {} vs {}", moved_stats.beams, stats.beams);
        assert!(close(moved_stats.caustic_triangles, stats.caustic_triangles), "{moved_stats:?} vs {stats:?}");
        let lost = (moved_stats.lost_flux - stats.lost_flux).abs();
        assert!(lost <= 0.005 * stats.launched_flux, "lost flux {} vs {}", moved_stats.lost_flux, stats.lost_flux);
    }
}

#[test]
fn positions_are_read_in_f64_so_a_mesh_at_1e7_keeps_its_shape() {
    // At 1e7 one f32 step is 1: read as f32, the ball (radius 0.4) would collapse onto a few lattice points.
    let offset = DVec3::splat(1e7) + DVec3::new(0.123456789, 0.987654321, 0.5);
    let scene = match Scene::load(&glass_ball().bundle(offset)) {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let ball = icosphere(3, 0.4, DVec3::new(0.0, 0.4, 0.0));
    let eye = glass_ball().eye;
    for (triangle, face) in scene.triangles.iter().zip(&ball.faces) {
        for (corner, &index) in triangle.positions.iter().zip(face) {
            let expected = ball.vertices[index] - eye;
            assert!((corner.as_dvec3() - expected).abs().max_element() < 1e-6, "{corner} vs {expected}");
        }
    }
}
