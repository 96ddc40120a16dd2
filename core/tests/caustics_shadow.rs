//! An opaque box between a mirror and the floor: the mirror x = -1 (y in [-1, 1], z in [0, 3], facing +x) and the
//! light I = 10 at (0, 0, 1) light the floor as the mirrored light at (-2, 0, 1) would, and a diffuse box in front
//! of the mirror casts a shadow into that caustic. Inside the shadow (seen from the mirrored light) the caustic
//! must be exactly zero; outside it, the caustic is there.

use crate::support::caustics::{caustic_at, cuboid, diffuse, mirror, params, scene, triangle, wall_mirror};
use farm_core::caustics::IrradianceMode;
use farm_core::render::PreparedScene;
use glam::{DVec3, Vec3};

const BOX_MIN: Vec3 = Vec3::new(-0.6, -0.3, 0.0);
const BOX_MAX: Vec3 = Vec3::new(-0.2, 0.3, 0.4);
const MIRRORED_LIGHT: DVec3 = DVec3::new(-2.0, 0.0, 1.0);

/// Whether the segment from the floor point `p` to where it meets the mirror on its way to the mirrored light
/// passes through the box grown by `margin` (shrunk for a negative one): the slab test, in f64.
fn shadowed(p: DVec3, margin: f64) -> bool {
    let (lo, hi) = (BOX_MIN.as_dvec3() - margin, BOX_MAX.as_dvec3() + margin);
    let d = MIRRORED_LIGHT - p;
    // Only the part in front of the mirror plane x = -1 can be blocked.
    let t_mirror = (-1.0 - p.x) / d.x;
    let (mut t0, mut t1) = (0.0_f64, t_mirror);
    for axis in 0..3 {
        let (o, v) = (p[axis], d[axis]);
        if v == 0.0 {
            if o < lo[axis] || o > hi[axis] {
                return false;
            }
            continue;
        }
        let (a, b) = ((lo[axis] - o) / v, (hi[axis] - o) / v);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    t0 <= t1
}

#[test]
fn the_caustic_is_exactly_zero_in_the_shadow_of_the_box() {
    let mut triangles = wall_mirror(3.0, 16, 48, 0);
    let corners = [Vec3::new(-1.0, -100.0, 0.0), Vec3::new(200.0, 0.0, 0.0), Vec3::new(-1.0, 100.0, 0.0)];
    triangles.push(triangle(corners, 1));
    triangles.extend(cuboid(BOX_MIN, BOX_MAX, 1));
    let scene = scene(Vec3::new(0.0, 0.0, 1.0), vec![mirror(), diffuse()], triangles);
    let prepared = PreparedScene::prepare_with(scene, &params(IrradianceMode::Interpolated, 6));
    let (mut inside, mut outside) = (0, 0);
    for i in 0..=60 {
        for j in -20..=20 {
            let (x, y) = (-0.15 + 0.05 * i as f64, 0.025 * j as f64);
            let p = DVec3::new(x, y, 0.0);
            // Only points the unshadowed mirror lights, and not under the box.
            if y.abs() > x + 1.9 || (x <= -0.2 + 1e-9 && y.abs() <= 0.3) {
                continue;
            }
            let value = caustic_at(&prepared, p.as_vec3(), Vec3::Z);
            if shadowed(p, -0.05) {
                inside += 1;
                assert_eq!(value, 0.0, "({x}, {y}) is in the box's shadow");
            } else if !shadowed(p, 0.1) {
                outside += 1;
                // The mirror's mesh is coarse for this test, so only roughly the closed form (the mirror test
                // checks it closely); what matters is that the caustic is there.
                let expected = 10.0 / ((x + 2.0).powi(2) + y * y + 1.0).powf(1.5);
                assert!((f64::from(value) - expected).abs() < 0.15 * expected, "({x}, {y}): {value}, {expected}");
            }
        }
    }
    println!("{inside} points inside the shadow, {outside} outside");
    assert!(inside > 400 && outside > 800);
}
