//! A planar mirror, pointwise: the mirror x = -1, y in [-1, 1], z in [0, 3] facing +x, light I = 10 at (0, 0, 1).
//! On the floor the reflected irradiance is that of the mirrored light at (-2, 0, 1): 10 / ((x+2)^2 + y^2 + 1)^1.5
//! where |y| <= x + 2, which is 0.8944, 0.3162, 0.2741 and 0.1396 at (0, 0), (1, 0), (1, 1) and (2, 0.5).
//! - Interpolated caustics must reach 1% there; a mirror of 32 x 192 cells (12288 triangles, cells 1/16 wide and
//!   1/64 high) does. The points far from the mirror are the hard ones: (2, 0.5) is lit from z = 0.75 on the
//!   mirror, where a step of 1/64 up the mirror moves the reflection by 0.25 on the floor.
//! - The seed's constant caustic triangles converge only linearly, so each is compared with the exact mean of the
//!   formula over the caustic triangle holding the point (1%).
//!
//! The floor is one large triangle whose edge is the mirror's foot, so no caustic triangle near a check point is
//! cut by a receiver edge and the one holding a point is a whole beam's.
//!
//! With `falloff = "none"` the beam's flux is `Il cos(theta) area` at the mirror, the seed's formula, so the
//! reflection has the irradiance the direct term gives at the mirror, `Il cos(theta_mirror)`, spread by the
//! ratio of the areas: `Il cos(theta_floor) (d_mirror / d_floor)^2` with both distances from the mirrored light.

use crate::support::caustics::{
    caustic_at, covering, diffuse, mirror, params, scene, triangle, triangle_mean, wall_mirror,
};
use farm_core::caustics::IrradianceMode;
use farm_core::render::PreparedScene;
use farm_core::scene::{Falloff, Scene};
use glam::{DVec3, Vec3};

/// The check points and their closed-form irradiance.
const POINTS: [(f32, f32); 4] = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (2.0, 0.5)];

fn exact(x: f64, y: f64) -> f64 {
    10.0 / ((x + 2.0).powi(2) + y * y + 1.0).powf(1.5)
}

fn prepared(ny: u32, nz: u32, mode: IrradianceMode) -> PreparedScene {
    PreparedScene::prepare_with(mirror_scene(ny, nz, Falloff::InverseSquare), &params(mode, 6))
}

fn mirror_scene(ny: u32, nz: u32, falloff: Falloff) -> Scene {
    let mut triangles = wall_mirror(3.0, ny, nz, 0);
    let corners = [Vec3::new(-1.0, -100.0, 0.0), Vec3::new(200.0, 0.0, 0.0), Vec3::new(-1.0, 100.0, 0.0)];
    triangles.push(triangle(corners, 1));
    let mut scene = scene(Vec3::new(0.0, 0.0, 1.0), vec![mirror(), diffuse()], triangles);
    scene.render.falloff = falloff;
    scene
}

#[test]
fn the_formula_values_are_those_of_the_issue() {
    let values = POINTS.map(|(x, y)| exact(f64::from(x), f64::from(y)));
    for (value, expected) in values.iter().zip([0.8944, 0.3162, 0.2741, 0.1396]) {
        assert!((value - expected).abs() < 5e-5, "{value}");
    }
}

#[test]
fn interpolated_caustics_reach_one_percent_at_every_check_point() {
    for (ny, nz, required) in [(8, 48, None), (16, 96, None), (32, 192, Some(0.01))] {
        let prepared = prepared(ny, nz, IrradianceMode::Interpolated);
        for (x, y) in POINTS {
            let value = f64::from(caustic_at(&prepared, Vec3::new(x, y, 0.0), Vec3::Z));
            let expected = exact(f64::from(x), f64::from(y));
            let error = (value - expected).abs() / expected;
            println!("interpolated, mirror {ny}x{nz}: ({x}, {y}) {value:.5} against {expected:.5}, error {error:.3e}");
            if let Some(required) = required {
                assert!(error < required, "mirror {ny}x{nz} at ({x}, {y}): {value}, expected {expected}");
            }
        }
    }
}

#[test]
fn constant_caustic_triangles_hold_the_mean_over_themselves() {
    for (ny, nz) in [(4, 6), (16, 24)] {
        let prepared = prepared(ny, nz, IrradianceMode::Constant);
        for (x, y) in POINTS {
            let point = Vec3::new(x, y, 0.0);
            let found = covering(&prepared, point, Vec3::Z);
            assert_eq!(found.len(), 1, "({x}, {y}) is covered by {} caustic triangles", found.len());
            let (caustic, corners) = found[0];
            let value = f64::from(caustic_at(&prepared, point, Vec3::Z));
            assert!((value - f64::from(caustic.irradiance[0][0])).abs() < 1e-6 * value, "constant over the triangle");
            let mean = triangle_mean(corners, exact);
            let error = (value - mean).abs() / mean;
            println!(
                "constant, mirror {ny}x{nz}: ({x}, {y}) {value:.5} against the mean {mean:.5} over its caustic triangle \
                 (error {error:.2e}); the point value is {:.5}",
                exact(f64::from(x), f64::from(y))
            );
            assert!(error < 0.01, "mirror {ny}x{nz} at ({x}, {y}): {value}, mean {mean}");
        }
    }
}

#[test]
fn without_falloff_the_reflection_follows_the_seeds_formula() {
    let prepared =
        PreparedScene::prepare_with(mirror_scene(32, 192, Falloff::None), &params(IrradianceMode::Interpolated, 6));
    let mirrored = DVec3::new(-2.0, 0.0, 1.0);
    for (x, y) in POINTS {
        let floor = DVec3::new(f64::from(x), f64::from(y), 0.0);
        let to_floor = floor - mirrored;
        // Where the reflected ray leaves the mirror x = -1, and the two distances from the mirrored light.
        let at_mirror = mirrored + to_floor * (1.0 / to_floor.x);
        let (d_mirror, d_floor) = ((at_mirror - mirrored).length(), to_floor.length());
        let expected = 10.0 * (1.0 / d_floor) * (d_mirror / d_floor).powi(2);
        let value = f64::from(caustic_at(&prepared, floor.as_vec3(), Vec3::Z));
        let error = (value - expected).abs() / expected;
        println!("no falloff, mirror 32x192: ({x}, {y}) {value:.5} against {expected:.5}, error {error:.3e}");
        assert!(error < 0.01, "({x}, {y}): {value}, expected {expected}");
    }
}
