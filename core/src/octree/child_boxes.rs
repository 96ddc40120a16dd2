//! The 8-wide box test of an inner node: its children's tight boxes decoded from their quantised planes, then
//! the ray's entry into each, 8 lanes at once.
//!
//! The two halves are apart so a packet of rays ([`super::packet`]) decodes a node's boxes once and tests each
//! of its rays against them; a single ray ([`super::robust`]) runs both. Every lane runs the same IEEE
//! operations in the same order as the portable code (`max_ps(a, b)` is `if a > b { a } else { b }`, `min_ps`
//! likewise, so even the zeros' signs agree), hence the same bits on every SIMD path.

use glam::Vec3A;

use super::robust::WIDEN;
use super::wide::{step, InnerNode};

/// The ray as the 8-wide box test reads it.
#[derive(Default)]
pub(super) struct SlabRay {
    pub(super) origin: [f32; 3],
    /// `1 / d` per axis (infinite for an axis the ray does not move along).
    pub(super) inv_dir: [f32; 3],
    /// Per axis, whether the ray runs towards lower coordinates: the upper plane is then the near one.
    pub(super) negative: [bool; 3],
    /// The ray's far end.
    pub(super) t_max: f32,
}

/// One node's children's decoded boxes, kept between nodes so nothing is allocated.
#[derive(Default)]
pub(super) struct ChildBoxes {
    /// Per axis, each child's decoded lower plane: the frame its own children are decoded against.
    pub(super) lo: [[f32; 8]; 3],
    /// Per axis, each child's decoded upper plane.
    pub(super) hi: [[f32; 8]; 3],
}

impl ChildBoxes {
    /// Decodes `node`'s children's boxes against its own box `[frame_lo, frame_hi]`: `dequantize`, spelled out so
    /// the step is computed once per axis.
    #[inline(always)]
    pub(super) fn decode(&mut self, node: &InnerNode, frame_lo: Vec3A, frame_hi: Vec3A) {
        let planes = node.planes();
        for axis in 0..3 {
            let (lo, hi) = (frame_lo[axis], frame_hi[axis]);
            let step = step(lo, hi);
            let (lows, highs) = (&planes[2 * axis], &planes[2 * axis + 1]);
            for c in 0..8 {
                self.lo[axis][c] = lo + f32::from(lows[c]) * step;
                self.hi[axis][c] = if highs[c] == 255 { hi } else { lo + f32::from(highs[c]) * step };
            }
        }
    }

    /// [`Self::decode`] in AVX2 instructions. Only called where AVX2 is enabled; off x86-64 (which has no AVX2
    /// path) it is the portable code.
    #[inline(always)]
    pub(super) fn decode_avx2(&mut self, node: &InnerNode, frame_lo: Vec3A, frame_hi: Vec3A) {
        #[cfg(not(target_arch = "x86_64"))]
        return self.decode(node, frame_lo, frame_hi);
        #[cfg(target_arch = "x86_64")]
        // Safety: only reached from the traversals' AVX2 paths, which run where the CPU has AVX2; every load and
        // store is of an array of exactly the width it moves (8 bytes of planes, 8 floats).
        unsafe {
            use std::arch::x86_64::*;
            let planes = node.planes();
            let full = _mm256_set1_epi32(255);
            for axis in 0..3 {
                let (lo, hi) = (frame_lo[axis], frame_hi[axis]);
                let step = _mm256_set1_ps(step(lo, hi));
                let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
                let lows = _mm256_cvtepu8_epi32(_mm_loadl_epi64(planes[2 * axis].as_ptr().cast()));
                let highs = _mm256_cvtepu8_epi32(_mm_loadl_epi64(planes[2 * axis + 1].as_ptr().cast()));
                let low = _mm256_add_ps(lo, _mm256_mul_ps(_mm256_cvtepi32_ps(lows), step));
                let high = _mm256_add_ps(lo, _mm256_mul_ps(_mm256_cvtepi32_ps(highs), step));
                let high = _mm256_blendv_ps(high, hi, _mm256_castsi256_ps(_mm256_cmpeq_epi32(highs, full)));
                _mm256_storeu_ps(self.lo[axis].as_mut_ptr(), low);
                _mm256_storeu_ps(self.hi[axis].as_mut_ptr(), high);
            }
        }
    }

    /// Which of the boxes the ray meets within `[0, t_max]` and no later than `beyond` (a bit per child, among
    /// `occupied`), with each one's widened entry in `t_enter`. Written lane by lane over arrays of 8 with
    /// compare-and-select only, so the compiler makes it 8-wide where the path allows.
    ///
    /// `PARALLEL` is for rays with an infinite `1 / d` (a direction component zero or subnormal): there a plane
    /// through the origin gives `0 * inf`, NaN, which excludes nothing. Other rays never make a NaN, and take the
    /// near and far plane of each axis from the direction's sign alone.
    #[inline(always)]
    pub(super) fn entered<const PARALLEL: bool>(
        &self,
        ray: &SlabRay,
        beyond: f32,
        occupied: u8,
        t_enter: &mut [f32; 8],
    ) -> u32 {
        let mut enter = [f32::NEG_INFINITY; 8];
        let mut exit = [ray.t_max; 8];
        for axis in 0..3 {
            let (o, inv) = (ray.origin[axis], ray.inv_dir[axis]);
            for c in 0..8 {
                let t0 = (self.lo[axis][c] - o) * inv;
                let t1 = (self.hi[axis][c] - o) * inv;
                let (near, far) = if PARALLEL {
                    let (near0, far0) = if t0.is_nan() { (f32::NEG_INFINITY, f32::INFINITY) } else { (t0, t0) };
                    let (near1, far1) = if t1.is_nan() { (f32::NEG_INFINITY, f32::INFINITY) } else { (t1, t1) };
                    (if near0 < near1 { near0 } else { near1 }, if far0 > far1 { far0 } else { far1 })
                } else if ray.negative[axis] {
                    (t1, t0)
                } else {
                    (t0, t1)
                };
                enter[c] = if near > enter[c] { near } else { enter[c] };
                exit[c] = if far < exit[c] { far } else { exit[c] };
            }
        }
        let mut hits = 0u32;
        for c in 0..8 {
            // Widened like the root's clip: each end is one crossing, off by at most 1.5 ulps of itself.
            let first = enter[c] * (1.0 - WIDEN) - f32::MIN_POSITIVE;
            let first = if first > 0.0 { first } else { 0.0 };
            let last = exit[c] * (1.0 + WIDEN) + f32::MIN_POSITIVE;
            let last = if last < beyond { last } else { beyond };
            t_enter[c] = first;
            hits |= u32::from(first <= last) << c;
        }
        hits & u32::from(occupied)
    }

    /// [`Self::entered`] in AVX2 instructions, lane for lane the same operations (a NaN crossing of a `PARALLEL`
    /// ray widened to the whole line by a blend). Only called where AVX2 is enabled; off x86-64 it is the portable
    /// code.
    #[inline(always)]
    pub(super) fn entered_avx2<const PARALLEL: bool>(
        &self,
        ray: &SlabRay,
        beyond: f32,
        occupied: u8,
        t_enter: &mut [f32; 8],
    ) -> u32 {
        #[cfg(not(target_arch = "x86_64"))]
        return self.entered::<PARALLEL>(ray, beyond, occupied, t_enter);
        #[cfg(target_arch = "x86_64")]
        // Safety: only reached from the traversals' AVX2 paths, which run where the CPU has AVX2; every load and
        // store is of an array of 8 floats.
        unsafe {
            use std::arch::x86_64::*;
            let mut enter = _mm256_set1_ps(f32::NEG_INFINITY);
            let mut exit = _mm256_set1_ps(ray.t_max);
            for axis in 0..3 {
                let origin = _mm256_set1_ps(ray.origin[axis]);
                let inv = _mm256_set1_ps(ray.inv_dir[axis]);
                let low = _mm256_loadu_ps(self.lo[axis].as_ptr());
                let high = _mm256_loadu_ps(self.hi[axis].as_ptr());
                let t0 = _mm256_mul_ps(_mm256_sub_ps(low, origin), inv);
                let t1 = _mm256_mul_ps(_mm256_sub_ps(high, origin), inv);
                let (near, far) = if PARALLEL {
                    // `min_ps(a, b)` is `if a < b { a } else { b }` and `max_ps` likewise, as in the portable code.
                    let (nan0, nan1) = (_mm256_cmp_ps::<_CMP_UNORD_Q>(t0, t0), _mm256_cmp_ps::<_CMP_UNORD_Q>(t1, t1));
                    let (whole_lo, whole_hi) = (_mm256_set1_ps(f32::NEG_INFINITY), _mm256_set1_ps(f32::INFINITY));
                    let near =
                        _mm256_min_ps(_mm256_blendv_ps(t0, whole_lo, nan0), _mm256_blendv_ps(t1, whole_lo, nan1));
                    let far = _mm256_max_ps(_mm256_blendv_ps(t0, whole_hi, nan0), _mm256_blendv_ps(t1, whole_hi, nan1));
                    (near, far)
                } else if ray.negative[axis] {
                    (t1, t0)
                } else {
                    (t0, t1)
                };
                enter = _mm256_max_ps(near, enter);
                exit = _mm256_min_ps(far, exit);
            }
            let first =
                _mm256_sub_ps(_mm256_mul_ps(enter, _mm256_set1_ps(1.0 - WIDEN)), _mm256_set1_ps(f32::MIN_POSITIVE));
            let first = _mm256_max_ps(first, _mm256_setzero_ps());
            let last =
                _mm256_add_ps(_mm256_mul_ps(exit, _mm256_set1_ps(1.0 + WIDEN)), _mm256_set1_ps(f32::MIN_POSITIVE));
            let last = _mm256_min_ps(last, _mm256_set1_ps(beyond));
            _mm256_storeu_ps(t_enter.as_mut_ptr(), first);
            let hits = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(first, last)) as u32;
            hits & u32::from(occupied)
        }
    }

    /// Child `c`'s box, as the frame its own children are decoded against.
    #[inline(always)]
    pub(super) fn child(&self, c: usize) -> (Vec3A, Vec3A) {
        (
            Vec3A::new(self.lo[0][c], self.lo[1][c], self.lo[2][c]),
            Vec3A::new(self.hi[0][c], self.hi[1][c], self.hi[2][c]),
        )
    }
}

/// `mask` with bit `k` moved to bit `k ^ octant`: the children in the order a ray of that octant meets them.
#[inline(always)]
pub(super) fn permute_by_octant(mut mask: u32, octant: u32) -> u32 {
    if octant & 1 != 0 {
        mask = ((mask & 0x55) << 1) | ((mask >> 1) & 0x55);
    }
    if octant & 2 != 0 {
        mask = ((mask & 0x33) << 2) | ((mask >> 2) & 0x33);
    }
    if octant & 4 != 0 {
        mask = ((mask & 0x0f) << 4) | (mask >> 4);
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::{ChildBoxes, SlabRay};

    /// A small xorshift generator: the test's boxes and rays, the same on every run.
    struct Numbers(u64);

    impl Numbers {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 24) as f32 * 4.0 - 2.0
        }
    }

    /// Boxes of which some planes pass exactly through the ray's origin, and rays with zero, subnormal and
    /// ordinary direction components: where `PARALLEL` meets `0 * inf`.
    fn case(numbers: &mut Numbers) -> (ChildBoxes, SlabRay) {
        let origin = [0; 3].map(|_| (numbers.next() * 4.0).round() / 4.0);
        let mut boxes = ChildBoxes::default();
        for axis in 0..3 {
            for c in 0..8 {
                let (a, b) = ((numbers.next() * 4.0).round() / 4.0, (numbers.next() * 4.0).round() / 4.0);
                boxes.lo[axis][c] = a.min(b);
                boxes.hi[axis][c] = a.max(b);
            }
        }
        let direction = [0; 3].map(|_| match (numbers.next() * 2.0) as i32 {
            -4..=-2 => 0.0,
            -1 => -1e-40,
            0 => numbers.next(),
            _ => -0.0,
        });
        let inv_dir = direction.map(|d: f32| d.recip());
        let ray = SlabRay { origin, inv_dir, negative: direction.map(|d| d < 0.0), t_max: 3.0 };
        (boxes, ray)
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_entry_test_gives_the_portable_bits_on_parallel_and_ordinary_rays() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut numbers = Numbers(0x2545_f491_4f6c_dd1d);
        let mut parallel = 0;
        for _ in 0..20_000 {
            let (boxes, ray) = case(&mut numbers);
            let beyond = numbers.next().abs() * 2.0;
            let (mut portable, mut avx2) = ([0.0f32; 8], [0.0f32; 8]);
            let (expected, got) = if ray.inv_dir.iter().all(|x| x.is_finite()) {
                (
                    boxes.entered::<false>(&ray, beyond, 0xff, &mut portable),
                    boxes.entered_avx2::<false>(&ray, beyond, 0xff, &mut avx2),
                )
            } else {
                parallel += 1;
                (
                    boxes.entered::<true>(&ray, beyond, 0xff, &mut portable),
                    boxes.entered_avx2::<true>(&ray, beyond, 0xff, &mut avx2),
                )
            };
            assert_eq!(expected, got, "children met: {:?} {:?}", ray.origin, ray.inv_dir);
            for c in 0..8 {
                if expected & (1 << c) != 0 {
                    assert_eq!(
                        portable[c].to_bits(),
                        avx2[c].to_bits(),
                        "child {c}: {:?} {:?}",
                        ray.origin,
                        ray.inv_dir
                    );
                }
            }
        }
        assert!(parallel > 5_000, "only {parallel} parallel rays");
    }
}
