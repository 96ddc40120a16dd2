//! Primary rays shaded a packet at a time: their hits come from one packet query, and their shadow rays towards
//! each light are traced as one packet too (a tile's neighbouring hits and one point light make rays as coherent
//! as the primary rays). Each ray's colour is the one [`Whitted::radiance`] gives it alone, to the bit: the same
//! terms from the same hits, each pixel's lights summed in the lights' order, and a packet's answers are the
//! single rays' answers.

use glam::Vec3;

use super::counts::RayCounts;
use super::whitted::{Shaded, Whitted};
use crate::geometry::{Hit, Ray};
use crate::octree::{RayScratch, PACKET_RAYS};

impl Whitted<'_> {
    /// The colours of up to [`PACKET_RAYS`] primary rays whose nearest hits are `hits` (as
    /// [`crate::octree::Octree::nearest_packet`] gives them), into `colours`; counts their shadow and secondary
    /// rays into `rays`.
    pub fn radiance_of_packet(
        &self,
        primary: &[Ray],
        hits: &[Option<Hit>],
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
        colours: &mut [Vec3],
    ) {
        let count = primary.len().min(hits.len()).min(colours.len()).min(PACKET_RAYS);
        let shaded: [Option<Shaded>; PACKET_RAYS] =
            std::array::from_fn(|k| if k < count { self.shaded(&primary[k], hits[k]) } else { None });
        let mut direct = [Vec3::ZERO; PACKET_RAYS];
        for light in &self.scene().lights {
            let mut shadows = [Ray::default(); PACKET_RAYS];
            let mut distances = [0.0f32; PACKET_RAYS];
            let mut contributions = [(0usize, Vec3::ZERO); PACKET_RAYS];
            let mut waiting = 0;
            for (k, shaded) in shaded.iter().enumerate() {
                let Some(shaded) = shaded else { continue };
                let Some(sample) = self.light_sample(&shaded.surface, -primary[k].direction, shaded.material, light)
                else {
                    continue;
                };
                rays.shadow += 1;
                shadows[waiting] = sample.shadow;
                distances[waiting] = sample.distance;
                contributions[waiting] = (k, sample.contribution);
                waiting += 1;
            }
            let mut occluded = [false; PACKET_RAYS];
            self.octree().occluded_packet(
                &shadows[..waiting],
                &distances[..waiting],
                scratch,
                &mut occluded[..waiting],
            );
            for (&(k, contribution), &blocked) in contributions[..waiting].iter().zip(&occluded) {
                if !blocked {
                    direct[k] += contribution;
                }
            }
        }
        for (k, colour) in colours[..count].iter_mut().enumerate() {
            *colour = match &shaded[k] {
                Some(shaded) => self.finish(&primary[k], shaded, direct[k], 0, scratch, rays),
                None => self.background(),
            };
        }
    }
}
