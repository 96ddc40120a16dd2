//! The exact triangle-box overlap test the octree is built with (the separating axis theorem, as in
//! Akenine-Möller, "Fast 3D Triangle-Box Overlap Testing", 2001).
//!
//! Two convex bodies are disjoint exactly when some axis separates their projections; for a triangle and a box
//! it suffices to try the box's three axes, the triangle's normal and the nine cross products of their edges.
//! It runs in f64 on f32 input, and the octree passes a box already grown by its error margin, so a triangle
//! that touches a voxel within rounding is always stored in it: the test errs only towards "overlaps".

use glam::{DVec3, Vec3};

/// Whether the triangle `corners` meets the closed box `[min, max]`.
pub fn triangle_overlaps_box(corners: &[Vec3; 3], min: DVec3, max: DVec3) -> bool {
    let center = (min + max) * 0.5;
    let half = (max - min) * 0.5;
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
    let reach = normal.abs().dot(half);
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

    fn unit_box() -> (DVec3, DVec3) {
        (DVec3::ZERO, DVec3::ONE)
    }

    #[test]
    fn a_triangle_whose_bounds_meet_the_box_but_passes_its_corner_is_outside() {
        // A diagonal triangle near the box corner (1,1,1): its bounding box overlaps, the triangle does not.
        let tri = [Vec3::new(2.0, 0.9, 0.9), Vec3::new(0.9, 2.0, 0.9), Vec3::new(0.9, 0.9, 2.0)];
        let (min, max) = unit_box();
        assert!(!triangle_overlaps_box(&tri, min, max));
        let tri = [Vec3::new(1.3, 0.8, 0.8), Vec3::new(0.8, 1.3, 0.8), Vec3::new(0.8, 0.8, 1.3)];
        assert!(triangle_overlaps_box(&tri, min, max));
    }

    #[test]
    fn a_triangle_lying_on_a_face_overlaps_both_boxes_that_share_it() {
        let tri = [Vec3::new(0.2, 0.2, 1.0), Vec3::new(0.8, 0.2, 1.0), Vec3::new(0.2, 0.8, 1.0)];
        assert!(triangle_overlaps_box(&tri, DVec3::ZERO, DVec3::ONE));
        assert!(triangle_overlaps_box(&tri, DVec3::new(0.0, 0.0, 1.0), DVec3::new(1.0, 1.0, 2.0)));
        assert!(!triangle_overlaps_box(&tri, DVec3::new(0.0, 0.0, 1.0 + 1e-9), DVec3::new(1.0, 1.0, 2.0)));
    }

    #[test]
    fn a_large_triangle_crossing_a_small_box_overlaps_it() {
        let tri = [Vec3::new(-10.0, -10.0, 0.5), Vec3::new(10.0, -10.0, 0.5), Vec3::new(0.0, 10.0, 0.5)];
        assert!(triangle_overlaps_box(&tri, DVec3::ZERO, DVec3::ONE));
    }
}
