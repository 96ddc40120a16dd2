//! [`Whitted`]: the recursive evaluation of the shading formula of [`crate::shading`] along one ray.
//!
//! # At each hit
//! 1. The point is the ray's crossing of the triangle's plane, in f64, with a bound on its error per coordinate
//!    ([`SurfacePoint`]), and its normals are found ([`SurfaceNormals`]). Every ray leaving it (shadow,
//!    reflected, refracted) starts off the surface by that bound's projection on the geometric normal.
//! 2. Ambient: `ka * [render] ambient`.
//! 3. Each light on the viewer's side of the surface (seen against the geometric normal) whose unshadowed
//!    contribution is not zero gets a shadow ray. Light arriving at a surface is `color * intensity`, divided
//!    by the squared distance with `[render] falloff = "inverse_square"`; `R` is the light direction mirrored
//!    about the shading normal and `V` points back along the ray. Every triangle blocks shadow rays, glass
//!    included: light that passes through transparent objects reaches surfaces only through the caustics
//!    pass, not through shadow rays, so a glass ball casts a full shadow here.
//! 4. Caustics: `kd` times the irradiance of the caustic triangles covering the point
//!    ([`crate::caustics::CausticMap::irradiance`]), like direct light, and on the viewer's side only. It is
//!    added at every hit, so a caustic also shows in mirrors and through glass.
//! 5. Below `max_depth` bounces: a reflected ray in the mirror direction about the shading normal, and a
//!    refracted ray by Snell's law. Whether the ray enters (`eta = 1 / ior`) or leaves (`eta = ior`) is decided
//!    by the geometric normal's winding, so closed meshes must be wound outwards. Without `fresnel` the weights
//!    are `kr` and `kt`, and under total internal reflection the refracted ray is dropped and `kt` is added to
//!    the reflection's weight. With `fresnel` they are `kr R` and `kt (1 - R)` with `R` the exact dielectric
//!    reflectance ([`fresnel`]), which is 1 under total internal reflection.
//!
//! Only what contributes is traced: no shadow ray for a light behind the surface or one whose diffuse and
//! specular terms are both zero, no reflected ray when its weight is zero, no refracted ray when `kt` is zero.
//! A ray that hits nothing returns `[render] background`. Each hit costs one stack frame and no allocation.
//! With both reflection and refraction, a ray can fan out into up to `2^max_depth` rays, which is why the
//! default depth is small.

use glam::Vec3;

use super::counts::RayCounts;
use super::directions::{reflect, refract};
use super::fresnel;
use super::normal::SurfaceNormals;
use crate::caustics::CausticMap;
use crate::geometry::{Hit, Ray, SurfacePoint};
use crate::octree::{Octree, RayScratch};
use crate::scene::light::PointLight;
use crate::scene::{CausticsMode, Falloff, Material, RenderSettings, Scene, Triangle};

/// The shader: a scene, its octree and the settings that shading depends on, borrowed for a tile.
#[derive(Debug, Clone, Copy)]
pub struct Whitted<'a> {
    /// The triangles, materials and lights the rays meet.
    scene: &'a Scene,
    /// Answers the nearest-hit and shadow queries over `scene`'s triangles.
    octree: &'a Octree,
    /// Ambient light, background, falloff and the bounce limit.
    settings: &'a RenderSettings,
    /// The caustic triangles on the receivers, when the settings ask for caustics and the scene has some.
    caustics: Option<&'a CausticMap>,
}

/// What a ray met first: the object and material of its nearest triangle, or nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FirstHit {
    /// No triangle: the ray shows the background.
    Background,
    /// A triangle of this [`crate::scene::Triangle::object`] and material.
    Surface {
        /// The triangle's object.
        object: u32,
        /// The triangle's material.
        material: u32,
    },
}

/// Where a ray hit, as the lighting and the secondary rays need it.
pub(super) struct Surface {
    /// The hit point and its error bound, where the rays that leave it start from.
    at: SurfacePoint,
    /// The normals there, turned to the viewer.
    normals: SurfaceNormals,
}

/// A secondary ray to trace and what its colour is multiplied by; the caustic pass follows light the same way.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Branch {
    /// Its unit direction.
    pub(crate) direction: Vec3,
    /// Its weight per channel.
    pub(crate) weight: Vec3,
}

impl<'a> Whitted<'a> {
    /// A shader for `scene`, whose triangles `octree` was built over.
    pub fn new(scene: &'a Scene, octree: &'a Octree, settings: &'a RenderSettings) -> Whitted<'a> {
        Whitted { scene, octree, settings, caustics: None }
    }

    /// The same shader adding the caustic irradiance of `caustics` at every hit, unless the settings say
    /// `caustics = "off"`.
    pub fn with_caustics(self, caustics: &'a CausticMap) -> Whitted<'a> {
        let wanted = self.settings.caustics != CausticsMode::Off && !caustics.is_empty();
        Whitted { caustics: wanted.then_some(caustics), ..self }
    }

    /// The colour `ray` brings back; its direction must be a unit vector (shadow ray distances and the
    /// shading dot products rely on it). `depth` is the number of bounces before this ray: 0 for a primary
    /// ray. Counts the shadow and secondary rays it traces (not `ray` itself) into `rays`.
    pub fn radiance(&self, ray: &Ray, depth: u32, scratch: &mut RayScratch, rays: &mut RayCounts) -> Vec3 {
        self.radiance_and_first_hit(ray, depth, scratch, rays).0
    }

    /// [`Whitted::radiance`], and what the ray met first: adaptive sampling compares it between samples.
    pub fn radiance_and_first_hit(
        &self,
        ray: &Ray,
        depth: u32,
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
    ) -> (Vec3, FirstHit) {
        let hit = self.octree.nearest_robust(ray, f32::INFINITY, scratch);
        self.radiance_at(ray, hit, depth, scratch, rays)
    }

    /// The scene being shaded.
    pub(super) fn scene(&self) -> &Scene {
        self.scene
    }

    /// The octree its rays are traced through.
    pub(super) fn octree(&self) -> &Octree {
        self.octree
    }

    /// The colour of a ray that hits nothing.
    pub(super) fn background(&self) -> Vec3 {
        self.settings.background
    }

    /// [`Whitted::radiance_and_first_hit`] for a ray whose nearest hit is already known (`hit`, as
    /// [`Octree::nearest_robust`] gives it).
    fn radiance_at(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        depth: u32,
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
    ) -> (Vec3, FirstHit) {
        let Some(shaded) = self.shaded(ray, hit) else {
            return (self.settings.background, FirstHit::Background);
        };
        let direct = self.direct(&shaded.surface, -ray.direction, shaded.material, scratch, rays);
        (self.finish(ray, &shaded, direct, depth, scratch, rays), shaded.first_hit)
    }

    /// What the shader needs of a ray's hit; `None` for a miss.
    pub(super) fn shaded(&self, ray: &Ray, hit: Option<Hit>) -> Option<Shaded<'a>> {
        let hit = hit?;
        // A prepared scene arrives over the network; indices that do not fit it are shown as a miss rather
        // than trusted.
        let triangle = self.scene.triangles.get(hit.triangle as usize)?;
        let material = self.scene.materials.get(triangle.material as usize)?;
        Some(Shaded {
            hit,
            triangle,
            material,
            first_hit: FirstHit::Surface { object: triangle.object, material: triangle.material },
            surface: Surface {
                at: SurfacePoint::at_hit(ray.origin, ray.direction, &triangle.positions, hit.u, hit.v),
                normals: SurfaceNormals::at(triangle, hit.u, hit.v, ray.direction),
            },
        })
    }

    /// The colour of a hit given its lights' sum `direct` ([`Self::direct`]): ambient, direct, caustics, then the
    /// reflected and refracted rays, added in that order.
    pub(super) fn finish(
        &self,
        ray: &Ray,
        shaded: &Shaded,
        direct: Vec3,
        depth: u32,
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
    ) -> Vec3 {
        let Shaded { hit, triangle, material, ref surface, .. } = *shaded;
        let mut colour = material.ka * self.settings.ambient;
        colour += direct;
        if let Some(caustics) = self.caustics {
            if material.kd != Vec3::ZERO {
                let (u, v) = surface.at.barycentrics(&triangle.positions);
                colour += material.kd * caustics.irradiance(hit.triangle, u, v, surface.normals.front);
            }
        }
        if depth >= self.settings.max_depth {
            return colour;
        }
        let (reflected, refracted) = branches(ray.direction, &surface.normals, material);
        if let Some(branch) = reflected {
            rays.reflected += 1;
            colour += self.follow(surface, &branch, depth, scratch, rays);
        }
        if let Some(branch) = refracted {
            rays.refracted += 1;
            colour += self.follow(surface, &branch, depth, scratch, rays);
        }
        colour
    }

    /// The weighted colour of a secondary ray, started just off the surface on the side it goes to.
    fn follow(
        &self,
        surface: &Surface,
        branch: &Branch,
        depth: u32,
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
    ) -> Vec3 {
        let origin = surface.at.spawn_origin(surface.normals.geometric, branch.direction);
        let ray = Ray::new(origin, branch.direction);
        branch.weight * self.radiance(&ray, depth + 1, scratch, rays)
    }

    /// The lights' diffuse and specular terms at the surface point, each only if its shadow ray reaches the light,
    /// summed in the lights' order.
    fn direct(
        &self,
        surface: &Surface,
        view: Vec3,
        material: &Material,
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
    ) -> Vec3 {
        let mut colour = Vec3::ZERO;
        for light in &self.scene.lights {
            if let Some(sample) = self.light_sample(surface, view, material, light) {
                rays.shadow += 1;
                if !self.octree.occluded(&sample.shadow, sample.distance, scratch) {
                    colour += sample.contribution;
                }
            }
        }
        colour
    }

    /// What `light` adds at the surface point if nothing blocks it, and the shadow ray that decides whether
    /// something does; `None` when it could add nothing (behind the surface, on it, or a zero or overflowing
    /// term).
    pub(super) fn light_sample(
        &self,
        surface: &Surface,
        view: Vec3,
        material: &Material,
        light: &PointLight,
    ) -> Option<LightSample> {
        let (point, normals) = (surface.at.point, &surface.normals);
        let n = normals.shading;
        let to_light = light.position - point;
        let distance = to_light.length();
        // A light exactly on the surface has no direction.
        if !(distance > 0.0 && distance.is_finite()) {
            return None;
        }
        let l = to_light / distance;
        // Behind the surface as the viewer sees it: no light can arrive, whatever the shading normal says.
        if normals.geometric.dot(l) <= 0.0 {
            return None;
        }
        let n_dot_l = n.dot(l);
        let specular = if material.ks == Vec3::ZERO {
            0.0
        } else {
            let r = n * (2.0 * n_dot_l) - l;
            // Clamped above too: rounding can put R.V a hair over 1, which a huge ns would blow up.
            libm::powf(r.dot(view).clamp(0.0, 1.0), material.ns)
        };
        let unshadowed = material.kd * n_dot_l.max(0.0) + material.ks * specular;
        let mut arriving = light.color * light.intensity;
        if self.settings.falloff == Falloff::InverseSquare {
            arriving /= distance * distance;
        }
        let contribution = unshadowed * arriving;
        // Nothing to add, or an overflow (only a light within about 1e-19 of the surface under inverse-square
        // falloff), which is dropped rather than made an infinite or NaN pixel.
        if contribution == Vec3::ZERO || !contribution.is_finite() {
            return None;
        }
        let origin = surface.at.spawn_origin(normals.geometric, l);
        let towards = light.position - origin;
        let shadow_distance = towards.length();
        Some(LightSample {
            contribution,
            shadow: Ray::new(origin, towards / shadow_distance),
            distance: shadow_distance,
        })
    }
}

/// A ray's hit as the shader reads it.
pub(super) struct Shaded<'a> {
    /// The hit.
    pub(super) hit: Hit,
    /// The triangle hit.
    pub(super) triangle: &'a Triangle,
    /// Its material.
    pub(super) material: &'a Material,
    /// Which object and material, for adaptive sampling.
    pub(super) first_hit: FirstHit,
    /// The hit point and its normals.
    pub(super) surface: Surface,
}

/// One light's term at a surface point before its shadow ray is traced.
pub(super) struct LightSample {
    /// What the light adds if the shadow ray reaches it.
    pub(super) contribution: Vec3,
    /// The shadow ray, from just off the surface towards the light.
    pub(super) shadow: Ray,
    /// How far along it the light is.
    pub(super) distance: f32,
}

/// The reflected and refracted rays a hit spawns, with their weights; `None` for one that is not traced. The
/// caustic pass uses it too, so light beams reflect and refract by exactly the shader's rules.
pub(crate) fn branches(
    direction: Vec3,
    normals: &SurfaceNormals,
    material: &Material,
) -> (Option<Branch>, Option<Branch>) {
    let n = normals.shading;
    let transparent = material.kt != Vec3::ZERO;
    let mut reflect_weight = material.kr;
    let mut refracted = None;
    if transparent || material.fresnel {
        let eta = if normals.front { 1.0 / material.ior } else { material.ior };
        let cos_i = -direction.dot(n);
        let transmitted = if transparent { refract(direction, n, eta) } else { None };
        let r = if material.fresnel { fresnel::dielectric(cos_i, eta).unpolarized() } else { 0.0 };
        match (transmitted, material.fresnel) {
            (Some(t), true) => {
                reflect_weight = material.kr * r;
                refracted = Some(Branch { direction: t, weight: material.kt * (1.0 - r) });
            }
            (Some(t), false) => {
                refracted = Some(Branch { direction: t, weight: material.kt });
            }
            // Fresnel without transparency, or total internal reflection with Fresnel (where r = 1): the
            // reflection alone, weighted kr R.
            (None, true) => reflect_weight = material.kr * r,
            // Total internal reflection without Fresnel: the light that could not leave is reflected.
            (None, false) => reflect_weight = material.kr + material.kt,
        }
    }
    let reflected =
        (reflect_weight != Vec3::ZERO).then(|| Branch { direction: reflect(direction, n), weight: reflect_weight });
    let refracted = refracted.filter(|branch| branch.weight != Vec3::ZERO);
    (reflected, refracted)
}
