//! A faceted concave mirror focusing onto the floor: a spherical cap (centre (0, 0, 3), radius 3, the part above
//! z = 5) of flat facets, mirrored on the inside, with the light I = 10 at (0, 0, 4) below it. Its beams cross
//! and fold near the focus on the floor: no NaN or infinity anywhere, and the flux is conserved up to the lost
//! flux the pass reports. The same cap with smooth normals (each vertex's pointing at the centre) focuses every
//! beam itself, down to slivers near the focus: the bound on concentration must keep those finite too.

use crate::support::caustics::{caustic_at, diffuse, floor, mirror, params, scene, triangle};
use farm_core::caustics::IrradianceMode;
use farm_core::render::{render_image, LocalOptions, PreparedScene};
use farm_core::scene::{Camera, Triangle};
use glam::Vec3;

/// The cap as rings of facets, each wound to face the sphere's centre (where the light is); `smooth` gives them
/// the sphere's normals at their corners.
fn cap(rings: u32, segments: u32, smooth: bool, material: u32) -> Vec<Triangle> {
    let centre = Vec3::new(0.0, 0.0, 3.0);
    let top = (2.0_f32 / 3.0).acos();
    let at = |ring: u32, segment: u32| {
        let (polar, azimuth) =
            (top * ring as f32 / rings as f32, std::f32::consts::TAU * segment as f32 / segments as f32);
        centre + 3.0 * Vec3::new(polar.sin() * azimuth.cos(), polar.sin() * azimuth.sin(), polar.cos())
    };
    let facing = |[a, b, c]: [Vec3; 3]| {
        let inward = (b - a).cross(c - a).dot(centre - (a + b + c) / 3.0) > 0.0;
        let mut facet = triangle(if inward { [a, b, c] } else { [a, c, b] }, material);
        if smooth {
            facet.normals = Some(facet.positions.map(|p| (centre - p).normalize()));
        }
        facet
    };
    let mut triangles = Vec::new();
    for ring in 0..rings {
        for segment in 0..segments {
            let (a, b) = (at(ring, segment), at(ring, segment + 1));
            let (c, d) = (at(ring + 1, segment + 1), at(ring + 1, segment));
            if ring > 0 {
                triangles.push(facing([a, b, c]));
            }
            triangles.push(facing([a, c, d]));
        }
    }
    triangles
}

#[test]
fn a_focusing_mirror_gives_finite_caustics_and_keeps_its_flux() {
    for (smooth, mode) in [
        (false, IrradianceMode::Constant),
        (false, IrradianceMode::Interpolated),
        (true, IrradianceMode::Constant),
        (true, IrradianceMode::Interpolated),
    ] {
        let mut triangles = cap(12, 32, smooth, 0);
        triangles.extend(floor(-50.0, 50.0, -50.0, 50.0, 1));
        let mut scene = scene(Vec3::new(0.0, 0.0, 4.0), vec![mirror(), diffuse()], triangles);
        scene.render.camera =
            Camera { eye: Vec3::new(0.0, -3.0, 3.5), look_at: Vec3::ZERO, up: Vec3::Z, fov_y_degrees: 50.0 };
        let prepared = PreparedScene::prepare_with(scene, &params(mode, 6));
        let caustics = prepared.caustics();
        let stats = *caustics.stats();
        println!("smooth {smooth}, {mode:?}: {stats:#?}");
        assert!(stats.caustic_triangles > 500);
        let finite = caustics.triangles().iter().all(|t| {
            t.area.is_finite() && t.area > 0.0 && t.irradiance.iter().flatten().all(|e| e.is_finite() && *e >= 0.0)
        });
        assert!(finite, "a caustic triangle has a NaN, infinite or negative value");
        let peak = caustics.triangles().iter().map(|t| t.irradiance[0][0]).fold(0.0, f32::max);
        let focus = caustic_at(&prepared, Vec3::ZERO, Vec3::Z);
        println!("smooth {smooth}, {mode:?}: peak irradiance of one caustic triangle {peak}, {focus} at the focus");
        // The direct light gives the focus 10 / 16; the mirror gathers several times that.
        assert!(focus > 5.0, "{focus}");
        // Every bit of flux is accounted for, and all of it reaches the floor or is reported lost.
        let accounted = stats.deposited_flux
            + stats.lost_flux
            + stats.cut_flux
            + stats.shadowed_flux
            + stats.escaped_flux
            + stats.absorbed_flux;
        assert!((accounted - stats.launched_flux).abs() < 1e-9 * stats.launched_flux, "{accounted}");
        assert_eq!(
            (stats.cut_flux, stats.shadowed_flux, stats.escaped_flux, stats.absorbed_flux),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert!((stats.deposited_flux + stats.lost_flux - stats.launched_flux).abs() < 1e-9 * stats.launched_flux);
        assert!(stats.lost_flux < 0.05 * stats.launched_flux, "lost {} of {}", stats.lost_flux, stats.launched_flux);

        let settings = prepared.scene().render;
        let options = LocalOptions { threads: 2, tile_size: 16 };
        let image = match render_image(&prepared, &settings, options, &|_| {}) {
            Ok(rendered) => rendered.image,
            Err(error) => panic!("{error}"),
        };
        assert!(image.pixels().iter().flatten().all(|value| value.is_finite() && *value >= 0.0));
    }
}
