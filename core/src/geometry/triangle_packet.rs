//! Four triangles side by side (structure of arrays) and the watertight test's edge functions on all four at
//! once, so an octree leaf's triangles are tested a packet at a time instead of one by one.
//!
//! # The same bits as the scalar test
//! Each lane runs exactly the operations of [`WatertightRay::intersect`] on its triangle, in the same order and
//! precision: the corner's permutation and translation and the shear in f64 ([`WatertightRay::sheared`]), rounded
//! to f32 once, then the three edge functions in f32; a lane with an exactly zero edge function is recomputed
//! as the scalar code's f64 fallback does it, its products in f64 (in AVX for the lanes that need it, so a ray
//! in the plane of a whole leaf of triangles pays a few instructions, not a plain-code pass). IEEE arithmetic gives the same result for the same operation whether
//! it runs in a vector lane or a scalar register (no fused multiply-add, no reciprocal approximation), so a
//! lane passes the edge tests exactly when the scalar test would, with the same `u`, `v` and `w`. What follows
//! (the plane crossing in f64, its range, the barycentric weights) runs for the few lanes that pass, through
//! the scalar code's own [`WatertightRay::finish`]. So a hit found through a packet is the scalar test's hit
//! to the bit, on every SIMD path.
//!
//! A packet holding fewer than four triangles repeats its first triangle in the free lanes, flagged
//! [`PADDING`] in their references, so those lanes compute finite numbers and are then masked out.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::watertight::{exact_edge_functions, passes_edge_tests, WatertightRay};

/// The lanes of a packet.
pub const LANES: usize = 4;

/// In a packet's reference: set on a lane that only repeats the packet's first triangle to fill the packet.
pub const PADDING: u32 = 1 << 31;

/// Four triangles' corners, one array of four per corner and axis, and the references they stand for.
#[repr(C, align(16))]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrianglePacket {
    /// `corners[3 * k + axis][lane]`: coordinate `axis` of corner `k` of each lane's triangle, so the test
    /// loads one axis of one corner of all four triangles with one instruction.
    corners: [[f32; LANES]; 9],
    /// Each lane's reference (the triangle's index in the scene), with [`PADDING`] on the lanes that only fill
    /// the packet.
    references: [u32; LANES],
}

/// The edge functions of a packet's four triangles, and which of them pass the edge tests.
#[derive(Debug, Clone, Copy)]
pub struct PacketEdges {
    /// Per lane, the edge function `u` (those of the triangles the ray passes inside of are as
    /// [`WatertightRay::finish`] takes them).
    u: [f32; LANES],
    /// Per lane, `v`.
    v: [f32; LANES],
    /// Per lane, `w`.
    w: [f32; LANES],
    /// A bit per lane whose triangle the ray passes inside of (padding lanes never set).
    pub passed: u32,
}

impl TrianglePacket {
    /// A packet of 1 to 4 triangles with their references (`triangles` must not be empty); the free lanes
    /// repeat the first triangle, flagged as padding.
    pub fn new(triangles: &[([Vec3; 3], u32)]) -> TrianglePacket {
        let mut packet = TrianglePacket { corners: [[0.0; LANES]; 9], references: [0; LANES] };
        for lane in 0..LANES {
            let (corners, reference) = match triangles.get(lane) {
                Some(&(corners, reference)) => (corners, reference),
                None => {
                    (triangles.first().map_or([Vec3::ZERO; 3], |t| t.0), triangles.first().map_or(0, |t| t.1) | PADDING)
                }
            };
            for (k, corner) in corners.iter().enumerate() {
                for axis in 0..3 {
                    packet.corners[3 * k + axis][lane] = corner[axis];
                }
            }
            packet.references[lane] = reference;
        }
        packet
    }

    /// Lane `lane`'s triangle.
    #[inline(always)]
    pub fn corners(&self, lane: usize) -> [Vec3; 3] {
        let c = &self.corners;
        [0, 1, 2].map(|k| Vec3::new(c[3 * k][lane], c[3 * k + 1][lane], c[3 * k + 2][lane]))
    }

    /// Lane `lane`'s reference, [`PADDING`] included.
    #[inline(always)]
    pub fn reference(&self, lane: usize) -> u32 {
        self.references[lane]
    }

    /// A bit per lane holding a triangle of its own (not padding).
    #[inline(always)]
    pub fn occupied(&self) -> u32 {
        let mut mask = 0;
        for (lane, &reference) in self.references.iter().enumerate() {
            mask |= u32::from(reference & PADDING == 0) << lane;
        }
        mask
    }
}

impl PacketEdges {
    /// Lane `lane`'s edge functions.
    #[inline(always)]
    pub fn functions(&self, lane: usize) -> [f32; 3] {
        [self.u[lane], self.v[lane], self.w[lane]]
    }
}

impl WatertightRay {
    /// The edge functions of all four triangles of `packet`, lane by lane in plain code (which the compiler
    /// may vectorise as the baseline allows).
    #[inline(always)]
    pub fn packet_edges(&self, packet: &TrianglePacket) -> PacketEdges {
        let mut edges = PacketEdges { u: [0.0; LANES], v: [0.0; LANES], w: [0.0; LANES], passed: 0 };
        for lane in 0..LANES {
            let [a, b, c] = [0, 1, 2].map(|k| self.sheared([0, 1, 2].map(|axis| packet.corners[3 * k + axis][lane])));
            let ((ax, ay), (bx, by), (cx, cy)) = (a, b, c);
            let mut f = [cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax];
            if (f[0] == 0.0) | (f[1] == 0.0) | (f[2] == 0.0) {
                f = exact_edge_functions(a, b, c);
            }
            [edges.u[lane], edges.v[lane], edges.w[lane]] = f;
            edges.passed |= u32::from(passes_edge_tests(f)) << lane;
        }
        edges.passed &= packet.occupied();
        edges
    }

    /// [`Self::packet_edges`] in AVX instructions: the shear of four corners in one 256-bit f64 register per
    /// coordinate, the edge functions and their sign tests in 128-bit f32 registers, the same operations per
    /// lane as the scalar code (`_mm_cmpneq_ps` is unordered, as `!=` is). Inlined into callers compiled with
    /// AVX2 (the traversal's AVX2 path), which implies AVX.
    ///
    /// # Safety
    /// Only where the CPU has AVX: a caller compiled with AVX2 enabled, or one that checked for AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    pub fn packet_edges_avx(&self, packet: &TrianglePacket) -> PacketEdges {
        use std::arch::x86_64::*;
        let [kx, ky, kz] = self.axes;
        let [ox, oy, oz] = self.origin;
        let [sx, sy] = self.shear;
        let (ox, oy, oz) = (_mm256_set1_pd(ox), _mm256_set1_pd(oy), _mm256_set1_pd(oz));
        let (sx, sy) = (_mm256_set1_pd(sx), _mm256_set1_pd(sy));
        let rows = &packet.corners;
        let mut xs = [_mm_setzero_ps(); 3];
        let mut ys = [_mm_setzero_ps(); 3];
        for k in 0..3 {
            // Safety: each row is an array of 4 f32, which is what a 128-bit load reads.
            let (x, y, z) = unsafe {
                (
                    _mm256_cvtps_pd(_mm_loadu_ps(rows[3 * k + kx].as_ptr())),
                    _mm256_cvtps_pd(_mm_loadu_ps(rows[3 * k + ky].as_ptr())),
                    _mm256_cvtps_pd(_mm_loadu_ps(rows[3 * k + kz].as_ptr())),
                )
            };
            let (x, y, z) = (_mm256_sub_pd(x, ox), _mm256_sub_pd(y, oy), _mm256_sub_pd(z, oz));
            xs[k] = _mm256_cvtpd_ps(_mm256_sub_pd(x, _mm256_mul_pd(sx, z)));
            ys[k] = _mm256_cvtpd_ps(_mm256_sub_pd(y, _mm256_mul_pd(sy, z)));
        }
        let [ax, bx, cx] = xs;
        let [ay, by, cy] = ys;
        let mut u = _mm_sub_ps(_mm_mul_ps(cx, by), _mm_mul_ps(cy, bx));
        let mut v = _mm_sub_ps(_mm_mul_ps(ax, cy), _mm_mul_ps(ay, cx));
        let mut w = _mm_sub_ps(_mm_mul_ps(bx, ay), _mm_mul_ps(by, ax));
        let zero = _mm_setzero_ps();
        let zeros = _mm_or_ps(_mm_or_ps(_mm_cmpeq_ps(u, zero), _mm_cmpeq_ps(v, zero)), _mm_cmpeq_ps(w, zero));
        if _mm_movemask_ps(zeros) != 0 {
            // A ray exactly through an edge or a corner in f32, or in a triangle's plane (where every lane is
            // zero): those lanes take `exact_edge_functions`, the products in f64, in one 256-bit register each.
            // `p q - r s` with f64 products (a macro, so it is compiled with this function's AVX).
            macro_rules! exact {
                ($p:expr, $q:expr, $r:expr, $s:expr) => {
                    _mm256_cvtpd_ps(_mm256_sub_pd(
                        _mm256_mul_pd(_mm256_cvtps_pd($p), _mm256_cvtps_pd($q)),
                        _mm256_mul_pd(_mm256_cvtps_pd($r), _mm256_cvtps_pd($s)),
                    ))
                };
            }
            u = _mm_blendv_ps(u, exact!(cx, by, cy, bx), zeros);
            v = _mm_blendv_ps(v, exact!(ax, cy, ay, cx), zeros);
            w = _mm_blendv_ps(w, exact!(bx, ay, by, ax), zeros);
        }
        // Safety: the references are an array of 4 u32; their top bits are the padding flags.
        let padding = unsafe { _mm_movemask_ps(_mm_loadu_ps(packet.references.as_ptr().cast())) } as u32;
        let mut edges = PacketEdges { u: [0.0; LANES], v: [0.0; LANES], w: [0.0; LANES], passed: 0 };
        // Safety: each destination is an array of 4 f32.
        unsafe {
            _mm_storeu_ps(edges.u.as_mut_ptr(), u);
            _mm_storeu_ps(edges.v.as_mut_ptr(), v);
            _mm_storeu_ps(edges.w.as_mut_ptr(), w);
        }
        let negative = _mm_or_ps(_mm_or_ps(_mm_cmplt_ps(u, zero), _mm_cmplt_ps(v, zero)), _mm_cmplt_ps(w, zero));
        let positive = _mm_or_ps(_mm_or_ps(_mm_cmpgt_ps(u, zero), _mm_cmpgt_ps(v, zero)), _mm_cmpgt_ps(w, zero));
        let not_edge_on = _mm_cmpneq_ps(_mm_add_ps(_mm_add_ps(u, v), w), zero);
        let passed = _mm_andnot_ps(_mm_and_ps(negative, positive), not_edge_on);
        edges.passed = _mm_movemask_ps(passed) as u32 & !padding & 0xf;
        edges
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Ray;

    /// A small deterministic generator, so the test needs no crate.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        }
        fn point(&mut self, scale: f32, offset: f32) -> Vec3 {
            Vec3::new(self.next(), self.next(), self.next()) * scale + Vec3::splat(offset)
        }
    }

    /// The packet's edge tests on the plain path and, where the CPU has AVX, on the AVX path.
    fn edges_on_every_path(test: &WatertightRay, packet: &TrianglePacket) -> Vec<PacketEdges> {
        let mut paths = vec![test.packet_edges(packet)];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // Safety: AVX was just detected.
            paths.push(unsafe { test.packet_edges_avx(packet) });
        }
        paths
    }

    /// Every lane's edge tests and hit, on every path this CPU has, against the scalar test: random triangles,
    /// rays through their corners and edges (where the f64 fallback runs), near and far from the origin.
    #[test]
    fn every_lane_gives_the_scalar_tests_hit_to_the_bit() {
        let mut rng = Lcg(7);
        let mut hits = 0;
        for round in 0..4000 {
            let offset = [0.0, 1e4, -3e6][round % 3];
            let count = 1 + round % LANES;
            let triangles: Vec<([Vec3; 3], u32)> = (0..count)
                .map(|i| ([rng.point(1.0, offset), rng.point(1.0, offset), rng.point(1.0, offset)], i as u32 * 3))
                .collect();
            let packet = TrianglePacket::new(&triangles);
            let origin = rng.point(3.0, offset);
            // Aim at a corner, an edge's midpoint or inside the first triangle.
            let [a, b, c] = triangles[0].0;
            let target = match round % 4 {
                0 => a,
                1 => (a + b) * 0.5,
                _ => (a + b + c) / 3.0 + rng.point(0.3, 0.0),
            };
            let ray = Ray::new(origin, target - origin);
            let test = WatertightRay::new(&ray);
            for edges in edges_on_every_path(&test, &packet) {
                for lane in 0..LANES {
                    let Some(&(corners, reference)) = triangles.get(lane) else {
                        assert_eq!(edges.passed & (1 << lane), 0, "a padding lane passed");
                        assert_eq!(packet.reference(lane), triangles[0].1 | PADDING);
                        continue;
                    };
                    assert_eq!(packet.corners(lane), corners);
                    assert_eq!(packet.reference(lane), reference);
                    let scalar = test.intersect(&corners, f32::INFINITY);
                    let passed = edges.passed & (1 << lane) != 0;
                    let through_packet =
                        passed.then(|| test.finish(&corners, edges.functions(lane), f32::INFINITY)).flatten();
                    assert_eq!(
                        scalar.map(|(t, u, v)| (t.to_bits(), u.to_bits(), v.to_bits())),
                        through_packet.map(|(t, u, v)| (t.to_bits(), u.to_bits(), v.to_bits())),
                        "round {round}, lane {lane}"
                    );
                    hits += usize::from(scalar.is_some());
                }
            }
        }
        assert!(hits > 2000, "too few hits to mean anything: {hits}");
    }

    /// Rays straight down onto the shared edges and corners of a grid of triangles, where an edge function is
    /// exactly zero in f32 and the f64 fallback decides: the packet agrees with the scalar test, and the rays
    /// through the inner edges hit (no crack).
    #[test]
    fn exactly_zero_edge_functions_fall_back_as_in_the_scalar_test() {
        let quad = |x: f32, y: f32| {
            let p = |dx: f32, dy: f32| Vec3::new(x + dx, y + dy, 0.0);
            [[p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0)], [p(0.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)]]
        };
        let triangles: Vec<([Vec3; 3], u32)> = [quad(0.0, 0.0), quad(1.0, 0.0)].concat().into_iter().zip(0..).collect();
        let packet = TrianglePacket::new(&triangles);
        for i in 1..16 {
            for target in [Vec3::new(i as f32 / 8.0, 0.5, 0.0), Vec3::new(1.0, i as f32 / 16.0, 0.0)] {
                let ray = Ray::new(target + Vec3::Z, -Vec3::Z);
                let test = WatertightRay::new(&ray);
                for edges in edges_on_every_path(&test, &packet) {
                    let mut hit = false;
                    for (lane, (corners, _)) in triangles.iter().enumerate() {
                        let scalar = test.intersect(corners, f32::INFINITY);
                        let passed = edges.passed & (1 << lane) != 0;
                        let through_packet =
                            passed.then(|| test.finish(corners, edges.functions(lane), f32::INFINITY)).flatten();
                        assert_eq!(scalar, through_packet, "target {target}, lane {lane}");
                        hit |= scalar.is_some();
                    }
                    assert!(hit, "a crack at {target}");
                }
            }
        }
    }
}
