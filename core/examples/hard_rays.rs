//! The hard cases of `core/tests/octree_hard_cases.rs` as ray files, at the origin and far from it, so that
//! BENCHMARKS.md can count the seed traversal's wrong and missed hits on them beside the robust traversal's
//! (issue 12, point 5).
//!
//! ```sh
//! cargo build --release -p farm-core --example hard_rays
//! target/release/examples/hard_rays OUT_DIR [--offset X,Y,Z]
//! ```
//! Writes `OUT_DIR/{axis,grazing,split}-{origin,far}.{obj,rays}`: each mesh as an OBJ (for `far`, every vertex
//! moved by the offset in f64 and written in full, so it is traced where the file puts it) and its rays in
//! raykit's format, made in f64 relative to the mesh and moved with it:
//! - `axis`: fandisk, rays along the axes (two direction components exactly zero) and with one zero component,
//!   from points inside its bounds and from outside them;
//! - `grazing`: a 16 x 16 grid of quads, rays in its plane and rays grazing it at slopes 1e-3, 1e-6 and 1e-9
//!   from just above it, and rays aimed at it from 4 units away at slopes 1e-1, 1e-3 and 1e-6;
//! - `split`: spot, rays starting on the planes, edges and corners of the first four levels of the default
//!   octree's subdivision (some staying on them), and rays from outside the root box aimed through them.
//!
//! Prints one JSON line per file with its name and ray count; the files are seeded, the same on every machine.

mod bench_rays;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use bench_rays::Rng;
use farm_core::geometry::Ray;
use farm_core::octree::{Octree, OctreeParams};
use glam::{DVec3, Vec3};

fn main() {
    if let Err(message) = run() {
        eprintln!("hard_rays: {message}");
        std::process::exit(1);
    }
}

/// A ray in f64 relative to its mesh, before it is moved and rounded.
struct LocalRay {
    origin: DVec3,
    direction: Vec3,
}

fn ray(origin: Vec3, direction: Vec3) -> LocalRay {
    LocalRay { origin: origin.as_dvec3(), direction }
}

/// The shared models' directory.
fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/models")
}

fn load(name: &str) -> Result<Vec<[Vec3; 3]>, String> {
    bench_rays::load_moved(&models().join(format!("{name}.obj")), Vec3::ZERO)
}

/// Axis-parallel rays on fandisk, as `axis_parallel_rays_with_exactly_zero_direction_components`.
fn axis_rays(triangles: &[[Vec3; 3]]) -> Vec<LocalRay> {
    let b = bench_rays::bounds(triangles);
    let mut rng = Rng(1);
    let mut rays = Vec::new();
    for _ in 0..3000 {
        let p = b.min + b.extent() * Vec3::new(rng.unit(), rng.unit(), rng.unit());
        for axis in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
            rays.push(ray(p - axis * b.extent().length(), axis));
            rays.push(ray(p, axis));
        }
        rays.push(ray(p, Vec3::new(0.0, rng.unit() - 0.5, rng.unit() - 0.5)));
        rays.push(ray(p, Vec3::new(rng.unit() - 0.5, -0.0, rng.unit() - 0.5)));
    }
    rays
}

/// The grid of `rays_in_a_triangles_plane_and_grazing_rays`: 16 x 16 quads over [0, 1]^2 at z = 0.5.
fn grid() -> Vec<[Vec3; 3]> {
    let mut t = Vec::new();
    let step = 1.0 / 16.0;
    for j in 0..16 {
        for i in 0..16 {
            let p = |a: usize, b: usize| Vec3::new(a as f32 * step, b as f32 * step, 0.5);
            t.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
            t.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
        }
    }
    t
}

fn grazing_rays() -> Vec<LocalRay> {
    let mut rng = Rng(2);
    let mut rays = Vec::new();
    for _ in 0..5000 {
        let start = Vec3::new(rng.unit() * 1.4 - 0.2, rng.unit() * 1.4 - 0.2, 0.5);
        let dir = Vec3::new(rng.unit() - 0.5, rng.unit() - 0.5, 0.0);
        rays.push(ray(start, dir));
        for grazing in [1e-3f32, 1e-6, 1e-9] {
            rays.push(ray(start + Vec3::Z * grazing * 0.5, dir + Vec3::new(0.0, 0.0, -grazing)));
        }
        // Aimed at a point of the grid from 4 units away at slopes of 1e-1 to 1e-6: far from the origin, where
        // a ray cannot start within a few thousandths of the plane, these are the grazing ones.
        let target = Vec3::new(rng.unit(), rng.unit(), 0.5);
        let along = dir.normalize_or_zero();
        for slope in [1e-1f32, 1e-3, 1e-6] {
            let direction = (along + Vec3::new(0.0, 0.0, -slope)).normalize_or_zero();
            rays.push(ray(target - direction * 4.0, direction));
        }
    }
    rays
}

/// Rays on the split planes of the default octree over `triangles`, as
/// `rays_along_split_planes_edges_and_corners_and_starting_on_voxel_faces`.
fn split_rays(triangles: &[[Vec3; 3]]) -> Vec<LocalRay> {
    let root = Octree::build(triangles, OctreeParams::default()).bounds();
    let (c, e) = (root.center(), root.extent());
    let mut rng = Rng(3);
    let mut rays = Vec::new();
    let coordinate = |axis: usize, rng: &mut Rng| {
        let cells = 1usize << (rng.next_u64() % 4 + 1);
        let k = (rng.next_u64() % (cells as u64 + 1)) as f32;
        root.min[axis] + e[axis] * k / cells as f32
    };
    for _ in 0..6000 {
        let mut origin = root.min + e * Vec3::new(rng.unit(), rng.unit(), rng.unit());
        let pinned = (rng.next_u64() % 4) as usize;
        for axis in 0..=pinned.min(2) {
            origin[axis] = coordinate(axis, &mut rng);
        }
        if pinned == 3 {
            origin = c;
        }
        let mut dir = rng.direction();
        if rng.next_u64().is_multiple_of(2) {
            for axis in 0..=pinned.min(1) {
                dir[axis] = 0.0;
            }
        }
        if dir != Vec3::ZERO {
            rays.push(ray(origin, dir));
        }
        rays.push(ray(origin - rng.direction() * e.length() * 2.0, rng.direction()));
    }
    rays
}

/// The mesh as an OBJ, each vertex moved by `offset` in f64.
fn obj(triangles: &[[Vec3; 3]], offset: DVec3) -> String {
    let mut text = String::new();
    for (i, corners) in triangles.iter().enumerate() {
        for p in corners {
            let p = p.as_dvec3() + offset;
            let _ = writeln!(text, "v {:?} {:?} {:?}", p.x, p.y, p.z);
        }
        let _ = writeln!(text, "f {} {} {}", 3 * i + 1, 3 * i + 2, 3 * i + 3);
    }
    text
}

fn write(dir: &Path, name: &str, triangles: &[[Vec3; 3]], rays: &[LocalRay], offset: DVec3) -> Result<(), String> {
    let mesh = dir.join(format!("{name}.obj"));
    std::fs::write(&mesh, obj(triangles, offset)).map_err(|error| format!("{}: {error}", mesh.display()))?;
    let moved: Vec<Ray> = rays.iter().map(|r| Ray::new((r.origin + offset).as_vec3(), r.direction)).collect();
    let path = dir.join(format!("{name}.rays"));
    farm_core::rays::write_rays(&path, &moved).map_err(|error| error.to_string())?;
    println!("{{\"set\": {name:?}, \"rays\": {}, \"triangles\": {}}}", moved.len(), triangles.len());
    Ok(())
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(args.first().ok_or("usage: hard_rays OUT_DIR [--offset X,Y,Z]")?);
    let offset: String = bench_rays::option(&args, "--offset", "37037.034,-70370.367,103703.673".to_owned())?;
    let parts: Vec<f64> =
        offset.split(',').map(|x| x.parse().map_err(|_| format!("--offset {offset}"))).collect::<Result<_, _>>()?;
    let [x, y, z] = parts.as_slice() else { return Err(format!("--offset {offset}: three numbers")) };
    let far = DVec3::new(*x, *y, *z);
    std::fs::create_dir_all(&dir).map_err(|error| format!("{}: {error}", dir.display()))?;
    let fandisk = load("fandisk")?;
    let spot = load("spot")?;
    let grid = grid();
    for (place, offset) in [("origin", DVec3::ZERO), ("far", far)] {
        write(&dir, &format!("axis-{place}"), &fandisk, &axis_rays(&fandisk), offset)?;
        write(&dir, &format!("grazing-{place}"), &grid, &grazing_rays(), offset)?;
        // The split planes of the octree over the mesh where it is.
        let moved: Vec<[Vec3; 3]> = spot.iter().map(|t| t.map(|p| (p.as_dvec3() + offset).as_vec3())).collect();
        let rays: Vec<LocalRay> = split_rays(&moved)
            .into_iter()
            .map(|r| LocalRay { origin: r.origin - offset, direction: r.direction })
            .collect();
        write(&dir, &format!("split-{place}"), &spot, &rays, offset)?;
    }
    Ok(())
}
