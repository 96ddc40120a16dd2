//! Ray packets: up to 8 coherent rays (neighbouring pixels, consecutive rays of a file) traced down the tree
//! together, each getting exactly the hit [`Octree::nearest_robust`] gives it alone.
//!
//! The packet walks one stack. At an inner node the 8 child boxes are decoded once ([`ChildBoxes::decode`])
//! and each ray still active is tested against them; a child goes on the stack with the rays that meet it
//! (a lane mask) and each one's entry distance, so a ray that has found a hit nearer than a box's entry drops
//! out of that box when it is popped, exactly as the single-ray traversal skips it. Leaves are tested for each
//! ray in the box's mask with the single-ray leaf test.
//!
//! # Why each ray gets its own hit, bit for bit
//! A ray of the packet visits every box the single traversal would not skip: it takes part in a child when its
//! own widened interval meets the child's decoded box (the same bits, since decoding does not depend on the
//! ray) and drops out only when its own entry lies beyond its own nearest hit by the same bound. The packet
//! visits boxes in its own order, which may differ from a ray's, but the nearest hit of the triangles a ray
//! tests does not depend on the order (ties go to the lower triangle index), and every box that could hold a
//! nearer hit is visited: so each lane returns what brute force returns, as the single ray does.
//!
//! Rays that do not share the first ray's octant (the signs of the direction) or that have an infinite `1/d`
//! are traced alone: the packet's front-to-back order and its box test assume the common octant and no NaN.

use glam::{Vec3, Vec3A};

use super::child_boxes::{permute_by_octant, ChildBoxes, SlabRay};
use super::robust::{clip_widened, LeafTest, Nearest, HIT_RELATIVE};
use super::simd::SimdPath;
use super::wide::{NodeRef, LEAF};
use super::{Octree, RayScratch};
use crate::geometry::watertight::WatertightRay;
use crate::geometry::{Hit, Ray, TriangleTest};

/// The most rays a packet holds.
pub const PACKET_RAYS: usize = 8;

/// A box waiting on the packet's stack, with the rays that meet it.
#[derive(Debug, Clone, Copy)]
pub(super) struct PacketPending {
    /// The box's lower corner as decoded: the frame its children's planes are decoded against.
    lo: Vec3A,
    /// Its upper corner.
    hi: Vec3A,
    /// The node (or leaf) the box bounds.
    node: NodeRef,
    /// A bit per ray of the packet that meets the box.
    lanes: u32,
    /// Where each of those rays enters the box, widened.
    t_enter: [f32; PACKET_RAYS],
}

/// What a packet query asks of each ray.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Query {
    /// Its nearest hit.
    Nearest,
    /// Whether anything lies on it (a shadow ray): a ray stops at its first hit.
    Any,
}

impl Octree {
    /// The nearest hit with `0 < t < t_max` of each ray in `rays` (at most [`PACKET_RAYS`]; more are traced a
    /// packet at a time), into `hits`: for each ray exactly what [`Octree::nearest_robust`] returns.
    pub fn nearest_packet(&self, rays: &[Ray], t_max: f32, scratch: &mut RayScratch, hits: &mut [Option<Hit>]) {
        for (rays, hits) in rays.chunks(PACKET_RAYS).zip(hits.chunks_mut(PACKET_RAYS)) {
            self.packet(rays, &[t_max; PACKET_RAYS], Query::Nearest, scratch, hits);
        }
    }

    /// Whether anything lies on each ray of `rays` with `0 < t < t_max[i]` (shadow rays; at most
    /// [`PACKET_RAYS`]), into `occluded`: for each ray exactly what [`Octree::occluded`] returns.
    pub fn occluded_packet(&self, rays: &[Ray], t_max: &[f32], scratch: &mut RayScratch, occluded: &mut [bool]) {
        let mut hits = [None; PACKET_RAYS];
        let count = rays.len().min(t_max.len()).min(occluded.len()).min(PACKET_RAYS);
        let mut limits = [0.0f32; PACKET_RAYS];
        limits[..count].copy_from_slice(&t_max[..count]);
        self.packet(&rays[..count], &limits, Query::Any, scratch, &mut hits[..count]);
        for (blocked, hit) in occluded.iter_mut().zip(&hits[..count]) {
            *blocked = hit.is_some();
        }
    }

    /// One packet of at most [`PACKET_RAYS`] rays on the scratch's SIMD path (the seed's test: one ray at a time).
    fn packet(
        &self,
        rays: &[Ray],
        t_max: &[f32; PACKET_RAYS],
        query: Query,
        scratch: &mut RayScratch,
        hits: &mut [Option<Hit>],
    ) {
        if self.test != TriangleTest::Watertight {
            for ((ray, hit), &t_max) in rays.iter().zip(hits.iter_mut()).zip(t_max) {
                *hit = self.single(ray, t_max, query, scratch);
            }
            return;
        }
        match scratch.simd {
            #[cfg(target_arch = "x86_64")]
            // Safety: a scratch is only given the AVX2 path where the CPU has it (`SimdPath::is_available`).
            SimdPath::Avx2 => unsafe { self.packet_avx2(rays, t_max, query, scratch, hits) },
            _ => self.packet_on_path::<false>(rays, t_max, query, scratch, hits),
        }
    }

    /// One ray alone, as the packet's query asks (an any-hit answers with the hit it stopped at).
    fn single(&self, ray: &Ray, t_max: f32, query: Query, scratch: &mut RayScratch) -> Option<Hit> {
        match query {
            Query::Nearest => self.nearest_robust(ray, t_max, scratch),
            Query::Any => self.any_hit(ray, t_max, scratch),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn packet_avx2(
        &self,
        rays: &[Ray],
        t_max: &[f32; PACKET_RAYS],
        query: Query,
        scratch: &mut RayScratch,
        hits: &mut [Option<Hit>],
    ) {
        self.packet_on_path::<true>(rays, t_max, query, scratch, hits)
    }

    /// One packet of at most [`PACKET_RAYS`] rays; `AVX2` says the caller runs with AVX2 enabled.
    #[inline(always)]
    fn packet_on_path<const AVX2: bool>(
        &self,
        rays: &[Ray],
        t_max: &[f32; PACKET_RAYS],
        query: Query,
        scratch: &mut RayScratch,
        hits: &mut [Option<Hit>],
    ) {
        let any_hit = query == Query::Any;
        let count = rays.len().min(PACKET_RAYS).min(hits.len());
        let octant = rays.first().map_or(0, |ray| ray.direction.cmplt(Vec3::ZERO).bitmask());
        let mut lanes = 0u32;
        let mut t_enter = [0.0f32; PACKET_RAYS];
        let mut slabs: [SlabRay; PACKET_RAYS] = std::array::from_fn(|_| SlabRay::default());
        let mut tests: [WatertightRay; PACKET_RAYS] = [WatertightRay::new(&Ray::new(Vec3::ZERO, Vec3::X)); PACKET_RAYS];
        for lane in 0..count {
            let ray = &rays[lane];
            hits[lane] = None;
            let negative = ray.direction.cmplt(Vec3::ZERO);
            let inv_dir = Vec3A::from(ray.direction.recip());
            let alone = !ray.is_traceable() || negative.bitmask() != octant || !inv_dir.is_finite();
            if alone {
                hits[lane] = self.single(ray, t_max[lane], query, scratch);
                continue;
            }
            let Some((enter, _)) =
                clip_widened(ray, inv_dir, self.root_box.min.into(), self.root_box.max.into(), t_max[lane])
            else {
                continue;
            };
            t_enter[lane] = enter;
            slabs[lane] = SlabRay {
                origin: ray.origin.to_array(),
                inv_dir: inv_dir.to_array(),
                negative: negative.into(),
                t_max: t_max[lane],
            };
            tests[lane] = WatertightRay::new(ray);
            lanes |= 1 << lane;
        }
        if lanes == 0 || self.root_box.is_empty() {
            return;
        }

        let mut nearest: [Nearest; PACKET_RAYS] = std::array::from_fn(|lane| Nearest::new(t_max[lane]));
        // Per ray: a box entered beyond this cannot hold a hit before its best one (the watertight test's `t`
        // needs no slack beyond the relative bound).
        let mut beyond = [f32::INFINITY; PACKET_RAYS];
        let stack = &mut scratch.packet_stack;
        stack.clear();
        let mut next = Some(PacketPending {
            lo: self.root_box.min.into(),
            hi: self.root_box.max.into(),
            node: self.root,
            lanes,
            t_enter,
        });
        let mut boxes = ChildBoxes::default();
        // Per ray, where it enters each child of the node being visited.
        let mut entries = [[0.0f32; 8]; PACKET_RAYS];
        while let Some(pending) = next.take().or_else(|| stack.pop()) {
            let mut active = still_before(&pending.t_enter, &beyond, AVX2) & pending.lanes;
            if active == 0 {
                continue;
            }
            scratch.stats.voxels_visited += u64::from(active.count_ones());
            if pending.node & LEAF != 0 {
                let Some(&leaf) = self.leaves.get((pending.node & !LEAF) as usize) else { continue };
                while active != 0 {
                    let lane = active.trailing_zeros() as usize;
                    active &= active - 1;
                    if tests[lane].test_leaf::<AVX2>(self, leaf, &mut nearest[lane], any_hit, &mut scratch.stats) {
                        // A shadow ray is answered: it takes no further part.
                        beyond[lane] = f32::NEG_INFINITY;
                    } else if nearest[lane].found {
                        let t = nearest[lane].best.t;
                        beyond[lane] = t + t * HIT_RELATIVE;
                    }
                }
                continue;
            }
            let Some(node) = self.inner.get(pending.node as usize) else { continue };
            if AVX2 {
                boxes.decode_avx2(node, pending.lo, pending.hi);
            } else {
                boxes.decode(node, pending.lo, pending.hi);
            }
            // Byte `lane` holds the children ray `lane` meets.
            let mut met_by_lane = 0u64;
            let mut met = 0u32;
            while active != 0 {
                let lane = active.trailing_zeros() as usize;
                active &= active - 1;
                let hit = if AVX2 {
                    boxes.entered_avx2::<false>(&slabs[lane], beyond[lane], node.occupied(), &mut entries[lane])
                } else {
                    boxes.entered::<false>(&slabs[lane], beyond[lane], node.occupied(), &mut entries[lane])
                };
                met_by_lane |= u64::from(hit) << (8 * lane);
                met |= hit;
            }
            // Byte `child` holds the rays that meet that child.
            let lanes_by_child = transpose_bits(met_by_lane);
            let order = permute_by_octant(met, octant);
            if order == 0 {
                continue;
            }
            let pending_child = |rank: u32| {
                let child = rank ^ octant;
                let c = child as usize;
                let (lo, hi) = boxes.child(c);
                let lanes = (lanes_by_child >> (8 * c)) as u32 & 0xff;
                let t_enter = std::array::from_fn(|lane| entries[lane][c]);
                PacketPending { lo, hi, node: node.child(child), lanes, t_enter }
            };
            let first = order.trailing_zeros();
            let mut later = order ^ (1 << first);
            while later != 0 {
                let rank = 31 - later.leading_zeros();
                later ^= 1 << rank;
                stack.push(pending_child(rank));
            }
            next = Some(pending_child(first));
        }
        for lane in 0..count {
            if lanes & (1 << lane) != 0 && nearest[lane].found {
                hits[lane] = Some(nearest[lane].best);
            }
        }
    }
}

/// A bit per ray whose entry into a box is no later than its `beyond` (the same comparison on every path).
#[inline(always)]
fn still_before(t_enter: &[f32; PACKET_RAYS], beyond: &[f32; PACKET_RAYS], avx2: bool) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // Safety: `avx2` is only set on the packet's AVX2 path, which runs where the CPU has it; both loads are
        // of arrays of 8 floats.
        unsafe {
            use std::arch::x86_64::*;
            let (t, b) = (_mm256_loadu_ps(t_enter.as_ptr()), _mm256_loadu_ps(beyond.as_ptr()));
            return _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t, b)) as u32;
        }
    }
    let _ = avx2;
    let mut before = 0u32;
    for lane in 0..PACKET_RAYS {
        before |= u32::from(t_enter[lane] <= beyond[lane]) << lane;
    }
    before
}

/// An 8 x 8 bit matrix, row `r` in byte `r`, transposed: bit `c` of byte `r` goes to bit `r` of byte `c`
/// (three rounds of swapping the off-diagonal blocks of 1, 2 and 4 bits).
#[inline(always)]
fn transpose_bits(mut m: u64) -> u64 {
    let t = (m ^ (m >> 7)) & 0x00aa_00aa_00aa_00aa;
    m ^= t ^ (t << 7);
    let t = (m ^ (m >> 14)) & 0x0000_cccc_0000_cccc;
    m ^= t ^ (t << 14);
    let t = (m ^ (m >> 28)) & 0x0000_0000_f0f0_f0f0;
    m ^ t ^ (t << 28)
}

#[cfg(test)]
mod tests {
    use super::transpose_bits;

    #[test]
    fn the_bit_matrix_transpose_moves_each_bit_across_the_diagonal() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..1000 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let m = state;
            let t = transpose_bits(m);
            for r in 0..8 {
                for c in 0..8 {
                    assert_eq!((m >> (8 * r + c)) & 1, (t >> (8 * c + r)) & 1, "{m:016x}: row {r}, column {c}");
                }
            }
        }
    }
}
