//! Clipping a caustic triangle to a receiver triangle, in their plane's 2D frame: the Sutherland-Hodgman
//! algorithm, the caustic triangle cut by the receiver's three edge lines in turn, leaving a convex polygon of
//! at most six corners (each cut adds at most one).
//!
//! Two caustic triangles sharing an edge must be cut at the same point of it, and two receivers sharing an edge
//! must cut a caustic triangle at the same point too, or their pieces would overlap or leave slivers between
//! them. So every side value and every crossing is computed from its two points in a canonical (lexicographic)
//! order, whichever way the edge is walked: the same edge gives the same bits.

use glam::DVec2;

/// A convex polygon of at most [`Polygon::CAPACITY`] corners, counter-clockwise, kept on the stack.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Polygon {
    /// The corners; only the first `len` are used.
    corners: [DVec2; Polygon::CAPACITY],
    /// How many corners it has.
    len: usize,
}

impl Polygon {
    /// A triangle cut by three lines has at most 6 corners; room for a few more costs nothing.
    const CAPACITY: usize = 8;

    /// The polygon's corners.
    pub fn corners(&self) -> &[DVec2] {
        &self.corners[..self.len]
    }

    /// The polygon as a fan of triangles from its first corner, each counter-clockwise.
    pub fn fan(&self) -> impl Iterator<Item = [DVec2; 3]> + '_ {
        let corners = self.corners();
        (1..corners.len().saturating_sub(1)).map(move |i| [corners[0], corners[i], corners[i + 1]])
    }

    /// A triangle as a polygon.
    fn triangle(corners: &[DVec2; 3]) -> Polygon {
        let mut polygon = Polygon { corners: [DVec2::ZERO; Polygon::CAPACITY], len: 3 };
        polygon.corners[..3].copy_from_slice(corners);
        polygon
    }

    /// Appends a corner; a full polygon (impossible for convex input) keeps its corners.
    fn push(&mut self, corner: DVec2) {
        if let Some(slot) = self.corners.get_mut(self.len) {
            *slot = corner;
            self.len += 1;
        }
    }
}

/// The part of the triangle `subject` inside the counter-clockwise triangle `clip`.
pub(crate) fn clip_triangle(subject: &[DVec2; 3], clip: &[DVec2; 3]) -> Polygon {
    let mut polygon = Polygon::triangle(subject);
    for edge in 0..3 {
        let (from, to) = (clip[edge], clip[(edge + 1) % 3]);
        polygon = cut(&polygon, from, to);
        if polygon.len < 3 {
            break;
        }
    }
    polygon
}

/// The part of a convex polygon on the left of (or on) the line from `from` to `to`.
fn cut(polygon: &Polygon, from: DVec2, to: DVec2) -> Polygon {
    let mut kept = Polygon { corners: [DVec2::ZERO; Polygon::CAPACITY], len: 0 };
    let corners = polygon.corners();
    for (i, &current) in corners.iter().enumerate() {
        let next = corners[(i + 1) % corners.len()];
        let (d_current, d_next) = (side(from, to, current), side(from, to, next));
        if d_current >= 0.0 {
            kept.push(current);
        }
        if (d_current >= 0.0) != (d_next >= 0.0) {
            kept.push(crossing(current, d_current, next, d_next));
        }
    }
    kept
}

/// Twice the signed area of `a b p`, positive when `p` is left of the line `a` to `b`, computed from `a` and `b`
/// in lexicographic order so that walking the edge either way gives exactly opposite values.
pub(crate) fn side(a: DVec2, b: DVec2, p: DVec2) -> f64 {
    if (a.x, a.y) <= (b.x, b.y) {
        (b - a).perp_dot(p - a)
    } else {
        -(a - b).perp_dot(p - b)
    }
}

/// Where the segment from `p` (side value `dp`) to `q` (side value `dq`, of the other sign) crosses the line,
/// from its endpoints in lexicographic order.
fn crossing(p: DVec2, dp: f64, q: DVec2, dq: f64) -> DVec2 {
    let ((p, dp), (q, dq)) = if (p.x, p.y) <= (q.x, q.y) { ((p, dp), (q, dq)) } else { ((q, dq), (p, dp)) };
    p + (q - p) * (dp / (dp - dq))
}

/// The signed area of a triangle, positive when counter-clockwise.
pub(crate) fn signed_area(corners: &[DVec2; 3]) -> f64 {
    let [a, b, c] = *corners;
    0.5 * (b - a).perp_dot(c - a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(polygon: &Polygon) -> f64 {
        polygon.fan().map(|triangle| signed_area(&triangle)).sum()
    }

    #[test]
    fn a_triangle_inside_comes_back_whole() {
        let clip = [DVec2::new(-10.0, -10.0), DVec2::new(10.0, -10.0), DVec2::new(0.0, 10.0)];
        let subject = [DVec2::ZERO, DVec2::X, DVec2::Y];
        let polygon = clip_triangle(&subject, &clip);
        assert_eq!(polygon.corners(), &subject);
    }

    #[test]
    fn the_pieces_on_two_receivers_sharing_an_edge_add_up_to_the_whole() {
        // A unit square split along its diagonal, and a triangle across the diagonal.
        let lower = [DVec2::ZERO, DVec2::X, DVec2::ONE];
        let upper = [DVec2::ZERO, DVec2::ONE, DVec2::Y];
        let subject = [DVec2::new(0.1, 0.2), DVec2::new(0.9, 0.3), DVec2::new(0.4, 0.8)];
        let total = area(&clip_triangle(&subject, &lower)) + area(&clip_triangle(&subject, &upper));
        assert!((total - signed_area(&subject)).abs() < 1e-15);
    }

    #[test]
    fn an_edge_walked_either_way_has_opposite_side_values_and_one_crossing() {
        let (a, b, p) = (DVec2::new(0.3, 0.1), DVec2::new(-0.7, 2.9), DVec2::new(0.11, 0.77));
        assert_eq!(side(a, b, p), -side(b, a, p));
        let (q, r) = (DVec2::new(-1.0, 0.3), DVec2::new(2.0, 0.6));
        assert_eq!(crossing(q, side(a, b, q), r, side(a, b, r)), crossing(r, side(b, a, r), q, side(b, a, q)));
    }
}
