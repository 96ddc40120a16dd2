//! The directions and weights of secondary rays: the mirror direction, Snell's law at several angles, total
//! internal reflection past the critical angle, and the Fresnel reflectance against tabulated values.

use farm_core::shading::directions::{reflect, refract};
use farm_core::shading::fresnel::{dielectric, Reflectance};
use glam::Vec3;

/// The surface is the plane y = 0 with its normal +y; rays come from above unless said otherwise.
const NORMAL: Vec3 = Vec3::Y;

/// A unit ray travelling down onto the plane at `degrees` from the normal, in the x-y plane.
fn incident(degrees: f64) -> Vec3 {
    let radians = degrees.to_radians();
    Vec3::new(radians.sin() as f32, -radians.cos() as f32, 0.0)
}

fn close(a: Vec3, b: Vec3, tolerance: f32) -> bool {
    (a - b).length() <= tolerance
}

#[test]
fn reflection_is_the_mirror_direction() {
    for degrees in [0.0, 10.0, 45.0, 70.0, 89.0] {
        let d = incident(degrees);
        let r = reflect(d, NORMAL);
        let mirrored = Vec3::new(d.x, -d.y, d.z);
        assert!(close(r, mirrored, 1e-6), "{degrees} degrees: {r}");
        assert!((r.length() - 1.0).abs() < 1e-6);
    }
    // Any orientation of the plane: the angle to the normal is kept and the tangential part is unchanged.
    let n = Vec3::new(1.0, 2.0, -2.0).normalize();
    let d = Vec3::new(-0.3, -1.0, 0.4).normalize();
    let r = reflect(d, n);
    assert!((r.dot(n) + d.dot(n)).abs() < 1e-6);
    assert!(close(r - n * r.dot(n), d - n * d.dot(n), 1e-6));
}

#[test]
fn refraction_follows_snells_law() {
    for (eta, angles) in [
        (1.0 / 1.5, [0.0, 15.0, 30.0, 45.0, 60.0, 80.0, 89.5]),
        (1.5, [0.0, 10.0, 20.0, 30.0, 35.0, 40.0, 41.5]),
        (1.0 / 2.4, [0.0, 5.0, 25.0, 50.0, 75.0, 85.0, 89.0]),
    ] {
        for degrees in angles {
            let d = incident(degrees);
            let Some(t) = refract(d, NORMAL, eta) else {
                panic!("eta {eta}, {degrees} degrees: no refracted ray");
            };
            assert!((t.length() - 1.0).abs() < 1e-6);
            let sin_i = (degrees as f32).to_radians().sin();
            // sin t = eta sin i, in the plane of incidence, on the far side of the surface.
            assert!((t.x - eta * sin_i).abs() < 2e-6, "eta {eta}, {degrees}: {t}");
            assert!(t.y < 0.0 || degrees == 90.0, "eta {eta}, {degrees}: {t}");
            assert_eq!(t.z, 0.0);
        }
    }
    // Normal incidence goes straight through.
    assert_eq!(refract(-NORMAL, NORMAL, 1.0 / 1.5), Some(-NORMAL));
}

#[test]
fn total_internal_reflection_past_the_critical_angle() {
    // Glass to air: the critical angle is asin(1 / 1.5) = 41.81 degrees.
    let critical = (1.0f64 / 1.5).asin().to_degrees();
    assert!((critical - 41.8103).abs() < 1e-3);
    for degrees in [critical - 0.05, 41.0, 30.0] {
        assert!(refract(incident(degrees), NORMAL, 1.5).is_some(), "{degrees}");
        assert!(dielectric(incident(degrees).dot(-NORMAL), 1.5).unpolarized() < 1.0);
    }
    for degrees in [critical + 0.05, 45.0, 60.0, 89.9] {
        assert_eq!(refract(incident(degrees), NORMAL, 1.5), None, "{degrees}");
        assert_eq!(dielectric(incident(degrees).dot(-NORMAL), 1.5), Reflectance::TOTAL);
    }
}

/// The reflectance at `degrees` for light going from index 1 into index `n`.
fn entering(degrees: f64, n: f32) -> Reflectance {
    dielectric(degrees.to_radians().cos() as f32, 1.0 / n)
}

#[test]
fn fresnel_matches_tabulated_values() {
    // Normal incidence, n = 1.5: ((n - 1) / (n + 1))^2 = 0.04, the same from either side.
    let normal = entering(0.0, 1.5);
    assert!((normal.s - 0.04).abs() < 1e-6 && (normal.p - 0.04).abs() < 1e-6);
    assert!((dielectric(1.0, 1.5).unpolarized() - 0.04).abs() < 1e-6);
    // Water (n = 1.333) at normal incidence: 0.0204.
    assert!((entering(0.0, 1.333).unpolarized() - 0.020_4).abs() < 1e-4);
    // 45 degrees into n = 1.5: Rs = 0.0920, Rp = 0.0085, unpolarised 0.0503.
    let at_45 = entering(45.0, 1.5);
    assert!((at_45.s - 0.092_0).abs() < 1e-4, "{at_45:?}");
    assert!((at_45.p - 0.008_5).abs() < 1e-4, "{at_45:?}");
    assert!((at_45.unpolarized() - 0.050_3).abs() < 1e-4);
    // Brewster's angle atan(1.5) = 56.31 degrees: Rp vanishes, Rs = ((n^2 - 1) / (n^2 + 1))^2 = 0.1479.
    let brewster = entering(1.5f64.atan().to_degrees(), 1.5);
    assert!(brewster.p < 1e-7, "{brewster:?}");
    assert!((brewster.s - 0.147_9).abs() < 1e-4, "{brewster:?}");
    // From inside, at Brewster's angle for glass to air, atan(1 / 1.5) = 33.69 degrees: Rp vanishes too.
    let inside = dielectric(1.5f64.recip().atan().cos() as f32, 1.5);
    assert!(inside.p < 1e-7, "{inside:?}");
    // 80 degrees into n = 1.5: Rs = 0.5386, Rp = 0.2368 (the steep rise towards grazing).
    let at_80 = entering(80.0, 1.5);
    assert!((at_80.s - 0.538_6).abs() < 1e-3, "{at_80:?}");
    assert!((at_80.p - 0.236_8).abs() < 1e-3, "{at_80:?}");
    // Grazing incidence reflects everything.
    assert!((entering(90.0, 1.5).unpolarized() - 1.0).abs() < 1e-5);
}

#[test]
fn fresnel_is_reciprocal_and_between_zero_and_one() {
    // Light crossing the same boundary backwards sees the same reflectance (Stokes relations).
    for degrees in [5.0f64, 20.0, 40.0, 60.0, 85.0] {
        let outside = entering(degrees, 1.5).unpolarized();
        let sin_t = degrees.to_radians().sin() / 1.5;
        let inside = dielectric(sin_t.asin().cos() as f32, 1.5).unpolarized();
        assert!((outside - inside).abs() < 1e-5, "{degrees}: {outside} {inside}");
        assert!((0.0..=1.0).contains(&outside));
    }
}
