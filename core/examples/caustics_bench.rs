//! The caustic pass's benchmarks: the caustics tables of BENCHMARKS.md come from here.
//!
//! ```sh
//! cargo run --release -p farm-core --example caustics_bench -- passes [--spp N] [SCENE.toml ...]
//! cargo run --release -p farm-core --example caustics_bench -- errors
//! cargo run --release -p farm-core --example caustics_bench -- render SCENE.toml OUT.png [OPTIONS]
//! ```
//! - `passes`: the caustic pass's time against the main render's (640x480, the scene's samples, all cores), for
//!   the default scene (no argument) or the scene files given (`slab` and `mirror` for the check scenes), with
//!   the default parameters and a few others.
//! - `errors`: the speed against error table: the error at the check points of the planar mirror and the glass
//!   slab of issue 4 against the mirror's or slab's mesh, the subdivision limit and the irradiance mode.
//! - `render`: one image with chosen parameters, to look at them: `--limit N`, `--mode constant|interpolated`,
//!   `--solid-angle S` (steradians; 0 for none), `--min-weight W`, `--threads T`, `--off`.
//! - `--json` with `passes` or `errors`: one JSON object per row instead of the markdown table (bench/run.py
//!   reads these).
//!
//! Times are wall times on however many cores the machine lends; every figure is printed with what it was run
//! with.

use std::path::Path;
use std::time::Instant;

use farm_core::caustics::{CausticParams, CausticQuality, CausticStats, IrradianceMode};
use farm_core::geometry::Ray;
use farm_core::octree::RayScratch;
use farm_core::render::{default_scene, render_image, write_image, ImageFormat, LocalOptions, PreparedScene};
use farm_core::scene::{Camera, CausticsMode, Falloff, Material, PointLight, RenderSettings, Scene, ToneMap, Triangle};
use farm_core::shading::normal::SurfaceNormals;
use glam::Vec3;

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    // `--json`: one JSON object per row instead of the markdown table, for bench/run.py.
    let json = args.iter().any(|arg| arg == "--json");
    args.retain(|arg| arg != "--json");
    let result = match args.first().map(String::as_str) {
        Some("passes") => passes(&args[1..], json),
        Some("errors") => {
            errors(json);
            Ok(())
        }
        Some("render") => render(&args[1..]),
        _ => Err(
            "usage: caustics_bench passes [--spp N] [SCENE.toml ...] | errors | render SCENE.toml OUT.png [OPTIONS] \
             (--json: JSON rows)"
                .into(),
        ),
    };
    if let Err(message) = result {
        eprintln!("caustics_bench: {message}");
        std::process::exit(1);
    }
}

/// All cores.
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Loads a scene file, or the default scene for `None`; `slab` and `mirror` are the check scenes (the slab's
/// top as 40 x 40 cells, the mirror as 32 x 192).
fn load(path: Option<&str>) -> Result<Scene, String> {
    match path {
        Some("slab") => Ok(slab_scene(40)),
        Some("mirror") => Ok(mirror_scene(32, 192)),
        Some(path) => Scene::from_file(Path::new(path)).map_err(|error| error.to_string()),
        None => default_scene().map_err(|error| error.to_string()),
    }
}

/// The caustic pass's figures of one run, as a table row.
fn row(name: &str, params: &CausticParams, stats: &CausticStats, render_s: f64) -> String {
    format!(
        "| {name} | {} | {:?} | {} | {:.3} | {:.3} | {:.2} | {} | {} | {} | {:.3}% |",
        params.quality.subdivision_limit,
        params.quality.irradiance,
        params.quality.min_weight,
        stats.pass_seconds,
        render_s,
        stats.pass_seconds / render_s.max(1e-9),
        stats.beams,
        stats.subdivisions,
        stats.caustic_triangles,
        100.0 * stats.lost_fraction(),
    )
}

/// The same figures as [`row`], as one JSON object.
fn row_json(name: &str, params: &CausticParams, stats: &CausticStats, render_s: f64) -> String {
    format!(
        "{{\"scene\": {name:?}, \"limit\": {}, \"irradiance\": \"{:?}\", \"min_weight\": {}, \"pass_s\": {:.4}, \
         \"render_s\": {:.4}, \"beams\": {}, \"subdivisions\": {}, \"caustic_triangles\": {}, \"lost_fraction\": {:.6}}}",
        params.quality.subdivision_limit,
        params.quality.irradiance,
        params.quality.min_weight,
        stats.pass_seconds,
        render_s,
        stats.beams,
        stats.subdivisions,
        stats.caustic_triangles,
        stats.lost_fraction(),
    )
}

/// The caustic pass against the main pass, for the default scene or the given scene files; `--spp N` renders
/// with `N` samples per pixel instead of the scene's.
fn passes(args: &[String], json: bool) -> Result<(), String> {
    let mut spp = None;
    let mut files = Vec::new();
    let mut args = args.iter();
    while let Some(arg) = args.next() {
        if arg == "--spp" {
            spp = Some(args.next().and_then(|n| n.parse::<u32>().ok()).ok_or("--spp needs a number")?);
        } else {
            files.push(arg.as_str());
        }
    }
    let scenes: Vec<Option<&str>> = if files.is_empty() { vec![None] } else { files.into_iter().map(Some).collect() };
    let threads = cores();
    let samples = spp.map_or("the scene's samples".to_owned(), |n| format!("{n} samples per pixel"));
    if !json {
        println!("{threads} threads for the caustic pass and the render; renders at 640x480 with {samples}");
        println!(
            "| scene | limit | irradiance | min weight | caustic pass s | render s | pass / render | beams | \
             subdivisions | caustic triangles | lost flux |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|");
    }
    for path in scenes {
        let name = path.unwrap_or("default scene");
        let with = |quality| CausticParams { quality, ..CausticParams::default() };
        let variants = [
            CausticParams::default(),
            with(CausticQuality { subdivision_limit: 6, ..CausticQuality::default() }),
            with(CausticQuality { subdivision_limit: 2, ..CausticQuality::default() }),
            with(CausticQuality { irradiance: IrradianceMode::Constant, ..CausticQuality::default() }),
            with(CausticQuality { min_weight: 1.0 / 256.0, ..CausticQuality::default() }),
        ];
        for params in variants {
            let params = CausticParams { threads, ..params };
            let scene = load(path)?;
            let mut settings = scene.render;
            settings.width = 640;
            settings.height = 480;
            settings.spp = spp.unwrap_or(settings.spp);
            let prepared = PreparedScene::prepare_with(scene, &params);
            let options = LocalOptions { threads, tile_size: LocalOptions::DEFAULT_TILE_SIZE };
            let started = Instant::now();
            render_image(&prepared, &settings, options, &|_| {}).map_err(|error| error.to_string())?;
            let render_s = started.elapsed().as_secs_f64();
            let stats = prepared.caustics().stats();
            println!(
                "{}",
                if json { row_json(name, &params, stats, render_s) } else { row(name, &params, stats, render_s) }
            );
        }
    }
    Ok(())
}

/// One image with chosen caustic parameters.
fn render(args: &[String]) -> Result<(), String> {
    let (Some(scene_path), Some(output)) = (args.first(), args.get(1)) else {
        return Err("render needs SCENE.toml (or `default`) and OUT.png".into());
    };
    let mut params = CausticParams { threads: cores(), ..CausticParams::default() };
    let mut off = false;
    let mut options = args[2..].iter();
    while let Some(option) = options.next() {
        let mut value = || options.next().ok_or_else(|| format!("{option} needs a value"));
        match option.as_str() {
            "--limit" => params.quality.subdivision_limit = value()?.parse().map_err(|_| "--limit: not a number")?,
            "--solid-angle" => {
                params.quality.max_beam_solid_angle = value()?.parse().map_err(|_| "--solid-angle: not a number")?
            }
            "--min-weight" => params.quality.min_weight = value()?.parse().map_err(|_| "--min-weight: not a number")?,
            "--threads" => params.threads = value()?.parse().map_err(|_| "--threads: not a number")?,
            "--mode" => {
                params.quality.irradiance = match value()?.as_str() {
                    "constant" => IrradianceMode::Constant,
                    "interpolated" => IrradianceMode::Interpolated,
                    other => return Err(format!("--mode: {other} is not constant or interpolated")),
                }
            }
            "--off" => off = true,
            other => return Err(format!("unknown option {other}")),
        }
    }
    let mut scene = load((scene_path != "default").then_some(scene_path.as_str()))?;
    if off {
        scene.render.caustics = CausticsMode::Off;
    }
    let settings = scene.render;
    let prepared = PreparedScene::prepare_with(scene, &params);
    let options = LocalOptions { threads: params.threads, tile_size: LocalOptions::DEFAULT_TILE_SIZE };
    let started = Instant::now();
    let rendered = render_image(&prepared, &settings, options, &|_| {}).map_err(|error| error.to_string())?;
    let render_s = started.elapsed().as_secs_f64();
    write_image(&rendered.image, ImageFormat::Png8, Path::new(output)).map_err(|error| error.to_string())?;
    println!("| scene | limit | irradiance | min weight | caustic pass s | render s | pass / render | beams | subdivisions | caustic triangles | lost flux |");
    println!("{}", row(scene_path, &params, prepared.caustics().stats(), render_s));
    println!("{:#?}", prepared.caustics().stats());
    Ok(())
}

/// A material with nothing but what the check points set.
fn black() -> Material {
    Material {
        name: "bench".into(),
        ka: Vec3::ZERO,
        kd: Vec3::ZERO,
        ks: Vec3::ZERO,
        ns: 1.0,
        kr: Vec3::ZERO,
        kt: Vec3::ZERO,
        ior: 1.5,
        fresnel: false,
    }
}

/// The parallelogram `corner + s u + t v` as `nu` x `nv` cells of two triangles, wound along `u x v`.
fn grid(corner: Vec3, u: Vec3, v: Vec3, nu: u32, nv: u32, material: u32) -> Vec<Triangle> {
    let at = |i: u32, j: u32| corner + u * (i as f32 / nu as f32) + v * (j as f32 / nv as f32);
    let flat = |positions| Triangle { positions, normals: None, material, object: 0, degenerate: false };
    (0..nv)
        .flat_map(|j| (0..nu).map(move |i| (i, j)))
        .flat_map(|(i, j)| {
            [flat([at(i, j), at(i + 1, j), at(i + 1, j + 1)]), flat([at(i, j), at(i + 1, j + 1), at(i, j + 1)])]
        })
        .collect()
}

/// A check-point scene: I = 10 at `light`, inverse-square falloff, caustics on.
fn check_scene(light: Vec3, materials: Vec<Material>, triangles: Vec<Triangle>) -> Scene {
    Scene {
        anchor: glam::DVec3::ZERO,
        render: RenderSettings {
            camera: Camera { eye: Vec3::new(4.0, -3.0, 4.0), look_at: Vec3::ZERO, up: Vec3::Z, fov_y_degrees: 60.0 },
            width: 64,
            height: 48,
            spp: 1,
            sampling: farm_core::scene::Sampling::Grid,
            max_depth: 5,
            ambient: Vec3::ZERO,
            background: Vec3::ZERO,
            falloff: Falloff::InverseSquare,
            caustics: CausticsMode::Auto,
            caustic_quality: Default::default(),
            exposure: 0.0,
            tone_map: ToneMap::None,
        },
        lights: vec![PointLight { position: light, color: Vec3::ONE, intensity: 10.0 }],
        materials,
        triangles,
        warnings: Vec::new(),
    }
}

/// The caustic irradiance on the floor z = 0 at `(x, y)`, looked up as the shader does.
fn floor_caustic(prepared: &PreparedScene, x: f32, y: f32) -> f64 {
    let mut scratch = RayScratch::new();
    let ray = Ray::new(Vec3::new(x, y, 1e-3), Vec3::NEG_Z);
    let Some(hit) = prepared.octree().nearest_robust(&ray, f32::INFINITY, &mut scratch) else { return f64::NAN };
    let Some(triangle) = prepared.scene().triangles.get(hit.triangle as usize) else { return f64::NAN };
    let front = SurfaceNormals::at(triangle, hit.u, hit.v, ray.direction).front;
    f64::from(prepared.caustics().irradiance(hit.triangle, hit.u.into(), hit.v.into(), front).x)
}

/// The mirror of the pointwise check (x = -1, y in [-1, 1], z in [0, 3]) as `ny` x `nz` cells, over one large
/// floor triangle.
fn mirror_scene(ny: u32, nz: u32) -> Scene {
    let mirror = Material { kr: Vec3::ONE, ..black() };
    let floor = Material { kd: Vec3::ONE, ..black() };
    let mut triangles = grid(Vec3::new(-1.0, -1.0, 0.0), Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.0, 0.0, 3.0), ny, nz, 0);
    let corners = [Vec3::new(-1.0, -100.0, 0.0), Vec3::new(200.0, 0.0, 0.0), Vec3::new(-1.0, 100.0, 0.0)];
    triangles.push(Triangle { positions: corners, normals: None, material: 1, object: 1, degenerate: false });
    check_scene(Vec3::new(0.0, 0.0, 1.0), vec![mirror, floor], triangles)
}

/// The slab of the slab check (n = 1.5, z in [1, 1.5], 5 x 5, black sides, Fresnel on) with its top face as
/// `n` x `n` cells, over the floor.
fn slab_scene(n: u32) -> Scene {
    let glass = Material { kr: Vec3::ONE, kt: Vec3::ONE, ior: 1.5, fresnel: true, ..black() };
    let floor = Material { kd: Vec3::ONE, ..black() };
    let (s, w) = (2.5, 5.0);
    let (x, y, z) = (Vec3::X * w, Vec3::Y * w, Vec3::Z * 0.5);
    let mut triangles = grid(Vec3::new(-s, -s, 1.5), x, y, n, n, 0);
    triangles.extend(grid(Vec3::new(-s, -s, 1.0), y, x, 1, 1, 0));
    for (corner, u, v) in [
        (Vec3::new(-s, -s, 1.0), z, y),
        (Vec3::new(s, -s, 1.0), y, z),
        (Vec3::new(-s, -s, 1.0), x, z),
        (Vec3::new(-s, s, 1.0), z, x),
    ] {
        triangles.extend(grid(corner, u, v, 1, 1, 2));
    }
    triangles.extend(grid(Vec3::new(-20.0, -20.0, 0.0), Vec3::X * 40.0, Vec3::Y * 40.0, 1, 1, 1));
    check_scene(Vec3::new(0.0, 0.0, 2.5), vec![glass, floor, black()], triangles)
}

/// The speed against error tables of the mirror and the slab.
fn errors(json: bool) {
    let mirror_exact = |x: f64, y: f64| 10.0 / ((x + 2.0).powi(2) + y * y + 1.0).powf(1.5);
    let mirror_points = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (2.0, 0.5)];
    let slab_points = [(0.0, 1.6927), (0.5, 1.5933), (1.0, 1.3442), (2.0, 0.7713)];
    let threads = cores();
    if !json {
        println!("{threads} threads; errors are (caustic - closed form) / closed form at each check point");
        println!("| case | mesh | limit | irradiance | pass s | beams | caustic triangles | lost flux | errors at the check points | worst |");
        println!("|---|---|---|---|---|---|---|---|---|---|");
    }
    let case = |name: &str,
                mesh: String,
                scene: Scene,
                limit: u32,
                mode: IrradianceMode,
                check: &dyn Fn(&PreparedScene) -> Vec<f64>| {
        let quality = CausticQuality {
            subdivision_limit: limit,
            irradiance: mode,
            max_beam_solid_angle: 0.0,
            ..CausticQuality::default()
        };
        let params = CausticParams { quality, threads, ..CausticParams::default() };
        let prepared = PreparedScene::prepare_with(scene, &params);
        let stats = prepared.caustics().stats();
        let errors = check(&prepared);
        let worst = errors.iter().map(|e| e.abs()).fold(0.0, f64::max);
        if json {
            let listed: Vec<String> = errors.iter().map(|e| format!("{e:.6e}")).collect();
            println!(
                "{{\"case\": {name:?}, \"mesh\": {mesh:?}, \"limit\": {limit}, \"irradiance\": \"{mode:?}\", \
                 \"pass_s\": {:.4}, \"beams\": {}, \"caustic_triangles\": {}, \"lost_fraction\": {:.6}, \
                 \"errors\": [{}], \"worst\": {worst:.6e}, \"threads\": {threads}}}",
                stats.pass_seconds,
                stats.beams,
                stats.caustic_triangles,
                stats.lost_fraction(),
                listed.join(", "),
            );
            return;
        }
        let listed: Vec<String> = errors.iter().map(|e| format!("{:+.2}%", 100.0 * e)).collect();
        println!(
            "| {name} | {mesh} | {limit} | {mode:?} | {:.3} | {} | {} | {:.3}% | {} | {:.2}% |",
            stats.pass_seconds,
            stats.beams,
            stats.caustic_triangles,
            100.0 * stats.lost_fraction(),
            listed.join(", "),
            100.0 * worst
        );
    };
    let mirror_check = |prepared: &PreparedScene| {
        mirror_points
            .iter()
            .map(|&(x, y)| floor_caustic(prepared, x as f32, y as f32) / mirror_exact(x, y) - 1.0)
            .collect()
    };
    let slab_check = |prepared: &PreparedScene| {
        slab_points.iter().map(|&(r, e)| floor_caustic(prepared, r as f32, 0.0) / e - 1.0).collect()
    };
    for mode in [IrradianceMode::Constant, IrradianceMode::Interpolated] {
        for (ny, nz) in [(4, 12), (8, 48), (16, 96), (32, 192)] {
            for limit in [2, 4, 6] {
                case("mirror", format!("{ny}x{nz}"), mirror_scene(ny, nz), limit, mode, &mirror_check);
            }
        }
    }
    for mode in [IrradianceMode::Constant, IrradianceMode::Interpolated] {
        for n in [10, 20, 40, 80] {
            for limit in [2, 4, 6] {
                case("slab", format!("{n}x{n}"), slab_scene(n), limit, mode, &slab_check);
            }
        }
    }
}
