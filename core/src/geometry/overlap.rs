//! The exact triangle-box overlap test the octree is built with (the separating axis theorem, as in
//! Akenine-Möller, "Fast 3D Triangle-Box Overlap Testing", 2001).
//!
//! Two convex bodies are disjoint exactly when some axis separates their projections; for a triangle and a box
//! it suffices to try the box's three axes, the triangle's normal and the nine cross products of their edges.
//! It runs in f64 on f32 input, with the box grown by the triangle test's error margin
//! ([`crate::geometry::Margin`]), so a triangle that touches a voxel within rounding is always stored in it: the
//! test errs only towards "overlaps". The margin along the triangle's plane grows the box for every axis but the
//! triangle's normal; the one across the plane only for the normal: a hit the watertight test reports lies on
//! the triangle's plane (its distance is the plane crossing), only possibly a little beside the triangle, so a
//! huge floor is not stored in every voxel within its (large) margin above and below it.

use glam::{DVec3, Vec3};

use super::Margin;

/// Whether the triangle `corners`, within `margin`, meets the closed box `[min, max]`.
pub fn triangle_overlaps_box(corners: &[Vec3; 3], min: DVec3, max: DVec3, margin: Margin) -> bool {
    let center = (min + max) * 0.5;
    let half = (max - min) * 0.5 + DVec3::splat(margin.along_plane);
    let v = corners.map(|p| p.as_dvec3() - center);

    // The box's own axes: the triangle's bounds against the box.
    for axis in 0..3 {
        let lo = v[0][axis].min(v[1][axis]).min(v[2][axis]);
        let hi = v[0][axis].max(v[1][axis]).max(v[2][axis]);
        if lo > half[axis] || hi < -half[axis] {
            return false;
        }
    }

    let edges = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];

    // The triangle's plane against the box's nearest and farthest corners.
    let normal = edges[0].cross(edges[1]);
    let reach = normal.abs().dot((max - min) * 0.5 + DVec3::splat(margin.across_plane));
    let offset = normal.dot(v[0]);
    if offset > reach || offset < -reach {
        return false;
    }

    // Edge-by-axis cross products.
    for edge in edges {
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            let separating = edge.cross(axis);
            if separating == DVec3::ZERO {
                continue;
            }
            let p = v.map(|corner| corner.dot(separating));
            let lo = p[0].min(p[1]).min(p[2]);
            let hi = p[0].max(p[1]).max(p[2]);
            let radius = separating.abs().dot(half);
            if lo > radius || hi < -radius {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXACT: Margin = Margin { along_plane: 0.0, across_plane: 0.0 };

    fn unit_box() -> (DVec3, DVec3) {
        (DVec3::ZERO, DVec3::ONE)
    }

    #[test]
    fn a_triangle_whose_bounds_meet_the_box_but_passes_its_corner_is_outside() {
        // A diagonal triangle near the box corner (1,1,1): its bounding box overlaps, the triangle does not.
        let tri = [Vec3::new(2.0, 0.9, 0.9), Vec3::new(0.9, 2.0, 0.9), Vec3::new(0.9, 0.9, 2.0)];
        let (min, max) = unit_box();
        assert!(!triangle_overlaps_box(&tri, min, max, EXACT));
        let tri = [Vec3::new(1.3, 0.8, 0.8), Vec3::new(0.8, 1.3, 0.8), Vec3::new(0.8, 0.8, 1.3)];
        assert!(triangle_overlaps_box(&tri, min, max, EXACT));
    }

    #[test]
    fn a_triangle_lying_on_a_face_overlaps_both_boxes_that_share_it() {
        let tri = [Vec3::new(0.2, 0.2, 1.0), Vec3::new(0.8, 0.2, 1.0), Vec3::new(0.2, 0.8, 1.0)];
        assert!(triangle_overlaps_box(&tri, DVec3::ZERO, DVec3::ONE, EXACT));
        assert!(triangle_overlaps_box(&tri, DVec3::new(0.0, 0.0, 1.0), DVec3::new(1.0, 1.0, 2.0), EXACT));
        assert!(!triangle_overlaps_box(&tri, DVec3::new(0.0, 0.0, 1.0 + 1e-9), DVec3::new(1.0, 1.0, 2.0), EXACT));
    }

    #[test]
    fn a_large_triangle_crossing_a_small_box_overlaps_it() {
        let tri = [Vec3::new(-10.0, -10.0, 0.5), Vec3::new(10.0, -10.0, 0.5), Vec3::new(0.0, 10.0, 0.5)];
        assert!(triangle_overlaps_box(&tri, DVec3::ZERO, DVec3::ONE, EXACT));
    }

    #[test]
    fn a_margin_along_the_plane_does_not_reach_across_it() {
        // A floor at z = 0 and a box just above it, within the margin but not touching the plane.
        let floor = [Vec3::new(-10.0, -10.0, 0.0), Vec3::new(10.0, -10.0, 0.0), Vec3::new(0.0, 10.0, 0.0)];
        let above = (DVec3::new(0.0, 0.0, 0.1), DVec3::new(1.0, 1.0, 1.0));
        let along = Margin { along_plane: 0.5, across_plane: 0.0 };
        assert!(!triangle_overlaps_box(&floor, above.0, above.1, along));
        assert!(triangle_overlaps_box(&floor, above.0, above.1, Margin { along_plane: 0.5, across_plane: 0.5 }));
        // Beside the floor's edge, within the margin along its plane.
        assert!(triangle_overlaps_box(&floor, DVec3::new(10.2, -10.0, -0.5), DVec3::new(11.0, -9.0, 0.5), along));
    }
}
