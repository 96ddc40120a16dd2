//! Which caustic triangles cover a point, so that a point on an edge shared by two of them is counted once.
//!
//! A point is inside a counter-clockwise triangle when it is strictly left of all three edges, or on an edge
//! that the triangle owns: of the two directions an edge is walked in by the two triangles sharing it, exactly
//! one is owned (pointing down, or exactly right), the rasterisers' "top-left" rule. That needs the two
//! triangles to find the point exactly on the edge both, so each edge value is computed from the edge's
//! endpoints in lexicographic order whichever way the triangle walks it: the same edge and point give the same
//! value, negated.

/// The barycentric weights of `p` in the counter-clockwise triangle `corners` (each corner's, in order), when
/// the triangle covers it by the rule above; `None` otherwise, and for a triangle without area.
pub(crate) fn weights(corners: &[[f64; 2]; 3], p: [f64; 2]) -> Option<[f32; 3]> {
    let [a, b, c] = *corners;
    // Each corner's weight is the edge value of the edge opposite it. Most triangles a lookup tests do not
    // cover the point, so each edge is tested as soon as it is known.
    let wa = edge(b, c, p);
    if !covers(wa, b, c) {
        return None;
    }
    let wb = edge(c, a, p);
    if !covers(wb, c, a) {
        return None;
    }
    let wc = edge(a, b, p);
    if !covers(wc, a, b) {
        return None;
    }
    let sum = wa + wb + wc;
    (sum > 0.0).then(|| [wa / sum, wb / sum, wc / sum].map(|w| w as f32))
}

/// Twice the signed area of `a b p`, positive when `p` is left of `a` to `b`, from `a` and `b` in lexicographic
/// order.
fn edge(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let value = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    if (a[0], a[1]) <= (b[0], b[1]) {
        value(a, b)
    } else {
        -value(b, a)
    }
}

/// Whether a point whose value for the edge `a` to `b` is `value` counts as inside that edge.
fn covers(value: f64, a: [f64; 2], b: [f64; 2]) -> bool {
    value > 0.0 || (value == 0.0 && owns(a, b))
}

/// Whether a triangle walking its edge from `a` to `b` owns the points on it: exactly one of the two directions
/// does, since `a - b` is exactly `-(b - a)`.
fn owns(a: [f64; 2], b: [f64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    dy < 0.0 || (dy == 0.0 && dx > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four triangles of a square cut along both diagonals, around its centre, counter-clockwise.
    fn fan() -> [[[f64; 2]; 3]; 4] {
        let (o, a, b, c, d) = ([0.5, 0.5], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]);
        [[o, a, b], [o, b, c], [o, c, d], [o, d, a]]
    }

    #[test]
    fn points_on_shared_edges_and_the_shared_corner_count_once() {
        let triangles = fan();
        let mut points = vec![[0.5, 0.5]];
        for i in 1..8 {
            let t = i as f64 / 16.0;
            points.extend([[t, t], [1.0 - t, t], [0.25 + t, 0.1], [0.3, 0.2 + t]]);
        }
        for p in points {
            let count = triangles.iter().filter(|corners| weights(corners, p).is_some()).count();
            assert_eq!(count, 1, "{p:?}");
        }
    }

    #[test]
    fn the_weights_rebuild_the_point() {
        let corners = [[0.1, 0.2], [0.9, 0.3], [0.4, 0.8]];
        let p = [0.45, 0.4];
        let Some(w) = weights(&corners, p) else { panic!("not covered") };
        let x: f64 = (0..3).map(|i| f64::from(w[i]) * corners[i][0]).sum();
        let y: f64 = (0..3).map(|i| f64::from(w[i]) * corners[i][1]).sum();
        assert!((x - p[0]).abs() < 1e-6 && (y - p[1]).abs() < 1e-6);
        assert!(weights(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], [1.0, 1.0]).is_none(), "no area");
    }
}
