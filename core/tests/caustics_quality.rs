//! The caustic quality as the scene file sets it: the `caustic_quality` preset and the single `caustic_*` keys,
//! their errors, and what a finer preset buys on the planar mirror of `caustics_mirror` built from one cell
//! (two triangles, so only the preset's starting beams make the caustic follow the light's falloff).

use crate::support::caustics::{caustic_at, diffuse, mirror, scene, triangle, wall_mirror};
use farm_core::caustics::{CausticQuality, IrradianceMode};
use farm_core::render::PreparedScene;
use farm_core::scene::{Scene, SceneBundle, SceneError};
use glam::Vec3;

const CAMERA: &str = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n";

/// Loads a one-triangle scene whose `[render]` table is `render`.
fn load(render: &str) -> Result<Scene, SceneError> {
    let toml = format!("{CAMERA}[render]\n{render}\n[[mesh]]\nobj = \"mesh.obj\"\n");
    let files = [
        ("scene.toml".to_string(), toml.into_bytes()),
        ("mesh.obj".to_string(), b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()),
    ];
    Scene::load(&SceneBundle::from_memory("scene.toml", files)?)
}

fn quality(render: &str) -> CausticQuality {
    match load(render) {
        Ok(scene) => scene.render.caustic_quality,
        Err(error) => panic!("{render:?}: {error}"),
    }
}

fn error(render: &str) -> String {
    match load(render) {
        Ok(scene) => panic!("{render:?} loaded, with {:?}", scene.render.caustic_quality),
        Err(error) => error.to_string(),
    }
}

#[test]
fn the_preset_sets_every_knob_and_a_single_key_replaces_one() {
    assert_eq!(quality(""), CausticQuality::default());
    assert_eq!(quality("caustic_quality = \"medium\""), CausticQuality::default());
    assert_eq!(quality("caustic_quality = \"low\""), CausticQuality::preset(1));
    assert_eq!(quality("caustic_quality = \"high\""), CausticQuality::preset(3));
    assert_eq!(quality("caustic_quality = 5"), CausticQuality::preset(5));
    let tuned = quality(
        "caustic_quality = \"high\"\ncaustic_subdivision_limit = 7\ncaustic_max_beam_solid_angle = 0\n\
         caustic_min_beam_solid_angle = 1e-7\ncaustic_min_weight = 0.5\ncaustic_irradiance = \"constant\"",
    );
    assert_eq!(
        tuned,
        CausticQuality {
            subdivision_limit: 7,
            max_beam_solid_angle: 0.0,
            min_beam_solid_angle: 1e-7,
            irradiance: IrradianceMode::Constant,
            min_weight: 0.5,
        }
    );
}

#[test]
fn a_wrong_caustic_key_is_one_error_naming_the_file_and_the_key() {
    let cases = [
        ("caustic_quality = \"ultra\"", "[render] caustic_quality", "\"low\", \"medium\", \"high\""),
        ("caustic_quality = 0", "[render] caustic_quality", "1..=6"),
        ("caustic_quality = 7", "[render] caustic_quality", "1..=6"),
        ("caustic_subdivision_limit = 17", "[render] caustic_subdivision_limit", "more than 16"),
        ("caustic_max_beam_solid_angle = -1", "[render] caustic_max_beam_solid_angle", "solid angle"),
        ("caustic_min_beam_solid_angle = 13", "[render] caustic_min_beam_solid_angle", "4 pi"),
        ("caustic_min_weight = 1.5", "[render] caustic_min_weight", "0..=1"),
    ];
    for (render, key, problem) in cases {
        let message = error(render);
        for part in ["scene.toml", key, problem] {
            assert!(message.contains(part), "{render:?}: {message:?} should contain {part:?}");
        }
        assert_eq!(message.lines().count(), 1, "{message:?}");
    }
    let message = error("caustic_irradiance = \"smooth\"");
    for part in ["scene.toml", "line 6", "`constant` or `interpolated`"] {
        assert!(message.contains(part), "{message:?} should contain {part:?}");
    }
}

/// The mirror x = -1 (y in [-1, 1], z in [0, 3]) as two triangles, light I = 10 at (0, 0, 1), a floor whose
/// edge is the mirror's foot; the reflected irradiance on the floor is 10 / ((x+2)^2 + y^2 + 1)^1.5.
fn two_triangle_mirror(quality: CausticQuality) -> PreparedScene {
    let mut triangles = wall_mirror(3.0, 1, 1, 0);
    let corners = [Vec3::new(-1.0, -100.0, 0.0), Vec3::new(200.0, 0.0, 0.0), Vec3::new(-1.0, 100.0, 0.0)];
    triangles.push(triangle(corners, 1));
    let mut scene = scene(Vec3::new(0.0, 0.0, 1.0), vec![mirror(), diffuse()], triangles);
    scene.render.caustic_quality = quality;
    PreparedScene::prepare(scene)
}

/// The worst relative error of the caustic at the check points.
fn worst_error(prepared: &PreparedScene) -> f64 {
    let exact = |x: f64, y: f64| 10.0 / ((x + 2.0).powi(2) + y * y + 1.0).powf(1.5);
    [(0.0_f32, 0.0_f32), (1.0, 0.0), (1.0, 1.0), (2.0, 0.5)]
        .into_iter()
        .map(|(x, y)| {
            let value = f64::from(caustic_at(prepared, Vec3::new(x, y, 0.0), Vec3::Z));
            let expected = exact(f64::from(x), f64::from(y));
            (value - expected).abs() / expected
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_finer_preset_makes_more_caustic_triangles_and_a_smaller_error() {
    let mut previous: Option<(u64, f64)> = None;
    for level in 1..=3 {
        let prepared = two_triangle_mirror(CausticQuality::preset(level));
        assert_eq!(prepared.scene().render.caustic_quality, CausticQuality::preset(level), "prepare keeps the quality");
        let triangles = prepared.caustics().stats().caustic_triangles;
        let error = worst_error(&prepared);
        println!("level {level}: {triangles} caustic triangles, worst error {:.3}%", 100.0 * error);
        if let Some((coarser_triangles, coarser_error)) = previous {
            assert!(triangles > 2 * coarser_triangles, "level {level}: {triangles} against {coarser_triangles}");
            assert!(error < coarser_error, "level {level}: {error} against {coarser_error}");
        }
        previous = Some((triangles, error));
    }
}
