//! A glass slab: n = 1.5, z in [1, 1.5], light I = 10 at (0, 0, 2.5), Fresnel on. Below it, on the floor, the light
//! that refracted in and out has the irradiance 1.6927, 1.5933, 1.3442 and 0.7713 at r = 0, 0.5, 1 and 2 (1.8367
//! at r = 0 without Fresnel): the closed form of a ray refracted twice (the distance it seems to come from, and
//! the Fresnel transmission at both faces). Within 2%.
//!
//! The closed form is for an infinite slab. A finite one with glass sides is a light guide: light entering near
//! an edge is totally reflected by the sides and leaves through the bottom at grazing angles, adding a third
//! more under the middle of a 5 x 5 slab. So the sides here are black (they absorb what reaches them), which
//! is what an infinite slab does with that light: carries it away.
//!
//! The slab's top face, where the beams start, is a grid of `n` x `n` cells; its bottom face is two triangles,
//! so beams refracted into the slab land across its diagonal (coplanar neighbours, one surface for a beam).

use crate::support::caustics::{black, caustic_at, diffuse, floor, glass, grid, params, scene};
use farm_core::caustics::IrradianceMode;
use farm_core::render::PreparedScene;
use farm_core::scene::Triangle;
use glam::Vec3;

/// Half the slab's side: wide enough that every check point is lit through the top face.
const HALF: f32 = 2.5;

/// The closed box of the slab, wound outwards, its top face split into `n` x `n` cells, its sides of material
/// `sides`.
fn slab(n: u32, material: u32, sides: u32) -> Vec<Triangle> {
    let (s, w) = (HALF, 2.0 * HALF);
    let (x, y, z) = (Vec3::X * w, Vec3::Y * w, Vec3::Z * 0.5);
    let mut triangles = grid(Vec3::new(-s, -s, 1.5), x, y, n, n, material);
    triangles.extend(grid(Vec3::new(-s, -s, 1.0), y, x, 1, 1, material));
    for (corner, u, v) in [
        (Vec3::new(-s, -s, 1.0), z, y),
        (Vec3::new(s, -s, 1.0), y, z),
        (Vec3::new(-s, -s, 1.0), x, z),
        (Vec3::new(-s, s, 1.0), z, x),
    ] {
        triangles.extend(grid(corner, u, v, 1, 1, sides));
    }
    triangles
}

fn prepared(n: u32, fresnel: bool) -> PreparedScene {
    let mut triangles = slab(n, 0, 2);
    triangles.extend(floor(-20.0, 20.0, -20.0, 20.0, 1));
    let scene = scene(Vec3::new(0.0, 0.0, 2.5), vec![glass(fresnel), diffuse(), black()], triangles);
    PreparedScene::prepare_with(scene, &params(IrradianceMode::Interpolated, 6))
}

#[test]
fn the_irradiance_below_the_slab_is_the_closed_form() {
    for (n, required) in [(10, None), (20, None), (40, Some(0.02))] {
        let prepared = prepared(n, true);
        let stats = prepared.caustics().stats();
        println!(
            "slab {n}x{n}: {} beams, {} caustic triangles, lost {:.2e} of {:.4}",
            stats.beams, stats.caustic_triangles, stats.lost_flux, stats.launched_flux
        );
        for (r, expected) in [(0.0, 1.6927), (0.5, 1.5933), (1.0, 1.3442), (2.0, 0.7713)] {
            let value = caustic_at(&prepared, Vec3::new(r, 0.0, 0.0), Vec3::Z);
            let error = (value - expected).abs() / expected;
            println!("slab {n}x{n}, Fresnel: r = {r}: {value:.4} against {expected}, error {error:.2e}");
            if let Some(required) = required {
                assert!(error < required, "slab {n}x{n}, r = {r}: {value}, expected {expected}");
            }
        }
    }
}

#[test]
fn without_fresnel_all_the_light_goes_through() {
    let prepared = prepared(40, false);
    let value = caustic_at(&prepared, Vec3::ZERO, Vec3::Z);
    println!("slab 40x40 without Fresnel: r = 0: {value:.4} against 1.8367");
    assert!((value - 1.8367).abs() / 1.8367 < 0.02, "{value}");
}
