//! Flux conservation: a vertical mirror (kr = 1) x = -1, y in [-1, 1], z in [0, 0.9] facing +x, light I = 10 at
//! (0, 0, 1), over a diffuse floor [-1, 8] x [-10, 10] that catches every reflected ray (the mirror's foot
//! stands on the floor's edge, and its top edge reflects onto the floor's far corners). The caustic triangles
//! must hold I times the mirror triangles' solid angles, 9.063617, with no flux lost.

use crate::support::caustics::{diffuse, floor, mirror, params, scene, stored_flux, wall_mirror};
use farm_core::caustics::{IrradianceMode, PassOutcome};
use farm_core::render::PreparedScene;
use glam::Vec3;

/// 10 times the solid angle of the mirror seen from the light.
const EXPECTED: f64 = 9.063_616_776_301_807;

#[test]
fn the_caustic_triangles_hold_the_flux_into_the_mirror() {
    for (ny, nz) in [(1, 1), (20, 9), (7, 13)] {
        let mut triangles = wall_mirror(0.9, ny, nz, 0);
        triangles.extend(floor(-1.0, 8.0, -10.0, 10.0, 1));
        let scene = scene(Vec3::new(0.0, 0.0, 1.0), vec![mirror(), diffuse()], triangles);
        let prepared = PreparedScene::prepare_with(scene, &params(IrradianceMode::Constant, 6));
        let stats = *prepared.caustics().stats();
        assert_eq!(stats.outcome, PassOutcome::Traced);
        let flux = stored_flux(&prepared);
        let error = (flux - EXPECTED).abs() / EXPECTED;
        println!(
            "mirror {ny}x{nz}: stored {flux:.9}, error {error:.2e}; launched {:.9}, lost {:.3e}, {} beams, {} caustic triangles",
            stats.launched_flux, stats.lost_flux, stats.beams, stats.caustic_triangles
        );
        assert!(error < 1e-5, "mirror {ny}x{nz}: {flux} stored, {EXPECTED} expected");
        // The mirror's corners are f32 (0.9 is 0.899999976), which moves the solid angle by about 4e-8.
        assert!((stats.launched_flux - EXPECTED).abs() / EXPECTED < 1e-6);
        assert!((stats.deposited_flux - stats.launched_flux).abs() / EXPECTED < 1e-12);
        assert_eq!(stats.dropped_beams, 0, "mirror {ny}x{nz}");
        assert!(stats.lost_flux.abs() < 1e-9 * EXPECTED, "mirror {ny}x{nz}: lost {}", stats.lost_flux);
        assert_eq!(stats.escaped_flux, 0.0);
    }
}
