//! What the caustics tests share: the closed-form scenes of issue 4 built in code (I = 10, inverse-square
//! falloff, a diffuse floor z = 0), and the caustic irradiance at a point, looked up as the shader does.

use farm_core::caustics::{CausticParams, CausticQuality, CausticTriangle, IrradianceMode};
use farm_core::geometry::Ray;
use farm_core::octree::RayScratch;
use farm_core::render::PreparedScene;
use farm_core::scene::{
    Camera, CausticsMode, Falloff, Material, PointLight, RenderSettings, Sampling, Scene, ToneMap, Triangle,
};
use farm_core::shading::normal::SurfaceNormals;
use glam::Vec3;

pub use super::{black, triangle};

/// The light's intensity in every check point of the issue.
pub const INTENSITY: f32 = 10.0;

/// Settings of the check points: inverse-square falloff, caustics on, nothing else lighting the image.
pub fn settings() -> RenderSettings {
    RenderSettings {
        camera: Camera {
            eye: Vec3::new(4.0, -3.0, 4.0),
            look_at: Vec3::new(0.5, 0.0, 0.0),
            up: Vec3::Z,
            fov_y_degrees: 60.0,
        },
        width: 48,
        height: 36,
        spp: 1,
        sampling: Sampling::Grid,
        max_depth: 5,
        ambient: Vec3::ZERO,
        background: Vec3::ZERO,
        falloff: Falloff::InverseSquare,
        caustics: CausticsMode::Auto,
        caustic_quality: Default::default(),
        exposure: 0.0,
        tone_map: ToneMap::None,
    }
}

/// A white diffuse receiver.
pub fn diffuse() -> Material {
    Material { name: "floor".into(), kd: Vec3::ONE, ..black() }
}

/// A perfect mirror.
pub fn mirror() -> Material {
    Material { name: "mirror".into(), kr: Vec3::ONE, ..black() }
}

/// Glass of index 1.5: with Fresnel, reflection and refraction split by the Fresnel reflectance; without, all
/// of the light refracted.
pub fn glass(fresnel: bool) -> Material {
    let kr = if fresnel { Vec3::ONE } else { Vec3::ZERO };
    Material { name: "glass".into(), kr, kt: Vec3::ONE, ior: 1.5, fresnel, ..black() }
}

/// The parallelogram `corner + s edge_u + t edge_v` split into `nu` x `nv` cells of two triangles each, wound so
/// the normal is `edge_u x edge_v`.
pub fn grid(corner: Vec3, edge_u: Vec3, edge_v: Vec3, nu: u32, nv: u32, material: u32) -> Vec<Triangle> {
    let at = |i: u32, j: u32| corner + edge_u * (i as f32 / nu as f32) + edge_v * (j as f32 / nv as f32);
    let mut triangles = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            triangles.push(triangle([a, b, c], material));
            triangles.push(triangle([a, c, d], material));
        }
    }
    triangles
}

/// The floor z = 0 over `[x0, x1] x [y0, y1]`, facing up, as two triangles.
pub fn floor(x0: f32, x1: f32, y0: f32, y1: f32, material: u32) -> Vec<Triangle> {
    grid(Vec3::new(x0, y0, 0.0), Vec3::new(x1 - x0, 0.0, 0.0), Vec3::new(0.0, y1 - y0, 0.0), 1, 1, material)
}

/// An axis-aligned box, 12 triangles wound outwards.
pub fn cuboid(min: Vec3, max: Vec3, material: u32) -> Vec<Triangle> {
    let size = max - min;
    let (x, y, z) = (Vec3::X * size.x, Vec3::Y * size.y, Vec3::Z * size.z);
    [
        (min, z, y), // -x
        (min + x, y, z),
        (min, x, z), // -y
        (min + y, z, x),
        (min, y, x), // -z
        (min + z, x, y),
    ]
    .into_iter()
    .flat_map(|(corner, u, v)| grid(corner, u, v, 1, 1, material))
    .collect()
}

/// The vertical mirror x = -1, y in [-1, 1], z in [0, height], facing +x, as `ny` x `nz` cells.
pub fn wall_mirror(height: f32, ny: u32, nz: u32, material: u32) -> Vec<Triangle> {
    grid(Vec3::new(-1.0, -1.0, 0.0), Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.0, 0.0, height), ny, nz, material)
}

/// A scene of these triangles and materials, lit by one white light of [`INTENSITY`].
pub fn scene(light: Vec3, materials: Vec<Material>, triangles: Vec<Triangle>) -> Scene {
    Scene {
        anchor: glam::DVec3::ZERO,
        render: settings(),
        lights: vec![PointLight { position: light, color: Vec3::ONE, intensity: INTENSITY }],
        materials,
        triangles,
        warnings: Vec::new(),
    }
}

/// Caustic parameters for a convergence study: no splitting of wide beams, so the mesh alone sets the size.
pub fn params(irradiance: IrradianceMode, subdivision_limit: u32) -> CausticParams {
    let quality =
        CausticQuality { subdivision_limit, max_beam_solid_angle: 0.0, irradiance, ..CausticQuality::default() };
    CausticParams { quality, ..CausticParams::default() }
}

/// Where a ray from just above `point` straight down (along `-up`) hits, as the shader would see it: the
/// triangle, its barycentrics and the viewer's side.
pub fn hit_below(prepared: &PreparedScene, point: Vec3, up: Vec3) -> Option<(u32, f32, f32, bool)> {
    let mut scratch = RayScratch::new();
    let ray = Ray::new(point + up * 1e-3, -up);
    let hit = prepared.octree().nearest_robust(&ray, f32::INFINITY, &mut scratch)?;
    let triangle = prepared.scene().triangles.get(hit.triangle as usize)?;
    let front = SurfaceNormals::at(triangle, hit.u, hit.v, ray.direction).front;
    Some((hit.triangle, hit.u, hit.v, front))
}

/// The caustic irradiance (red channel; the light is white) at `point`, seen from the side `up` points to.
pub fn caustic_at(prepared: &PreparedScene, point: Vec3, up: Vec3) -> f32 {
    match hit_below(prepared, point, up) {
        Some((triangle, u, v, front)) => prepared.caustics().irradiance(triangle, u.into(), v.into(), front).x,
        None => panic!("nothing below {point}"),
    }
}

/// The caustic triangles covering `point` (seen from the side `up` points to), with their world corners.
pub fn covering(prepared: &PreparedScene, point: Vec3, up: Vec3) -> Vec<(CausticTriangle, [Vec3; 3])> {
    let Some((receiver, u, v, front)) = hit_below(prepared, point, up) else { panic!("nothing below {point}") };
    let Some(triangle) = prepared.scene().triangles.get(receiver as usize) else { panic!("no receiver") };
    let [a, b, c] = triangle.positions.map(|p| p.as_dvec3());
    let caustics = prepared.caustics();
    let world = |corner: [f64; 2]| {
        let [u, v] = caustics.barycentrics(receiver, corner).unwrap_or_else(|| panic!("no receiver entry"));
        (a * (1.0 - u - v) + b * u + c * v).as_vec3()
    };
    caustics
        .covering(receiver, u.into(), v.into())
        .filter(|(caustic, _)| caustic.front == front)
        .map(|(caustic, _)| (*caustic, caustic.corners.map(world)))
        .collect()
}

/// The sum of irradiance times area over every caustic triangle (red channel), in f64: the flux they hold.
pub fn stored_flux(prepared: &PreparedScene) -> f64 {
    prepared.caustics().triangles().iter().map(|t| f64::from(t.irradiance[0][0]) * f64::from(t.area)).sum()
}

/// The mean of `f` over the triangle `corners` (midpoint rule on 4^6 sub-triangles), in f64.
pub fn triangle_mean(corners: [Vec3; 3], f: impl Fn(f64, f64) -> f64) -> f64 {
    let [a, b, c] = corners.map(|p| p.as_dvec3());
    let n = 64;
    let mut sum = 0.0;
    let mut count = 0;
    for i in 0..n {
        for j in 0..n - i {
            // Upward and downward cells of a regular n x n triangular grid, each of equal area.
            let at = |i: f64, j: f64| a + (b - a) * (i / n as f64) + (c - a) * (j / n as f64);
            let (i, j) = (i as f64, j as f64);
            let up = (at(i, j) + at(i + 1.0, j) + at(i, j + 1.0)) / 3.0;
            sum += f(up.x, up.y);
            count += 1;
            if i + j + 1.0 < n as f64 {
                let down = (at(i + 1.0, j) + at(i + 1.0, j + 1.0) + at(i, j + 1.0)) / 3.0;
                sum += f(down.x, down.y);
                count += 1;
            }
        }
    }
    sum / count as f64
}
