//! [`Limits`]: every check a submission passes, and how much one request may make the coordinator hold or do,
//! each limit with its `farm-coordinator` flag.
//!
//! Every check runs before the memory it guards is spent: the queue before the upload is read
//! ([`Limits::check_queue`]); everything the job spec alone says (its overrides, tile size, declared files and
//! their names) before a chunk of it is read ([`Limits::check_spec`]); the triangles while the OBJ files are
//! parsed ([`Limits::scene_error`]); the final settings, the renderer's own checks and the coordinator's, before
//! the job (and its image buffer) exists ([`Limits::job_settings`]); the lights, the caustic pass, the time and
//! the blob while the scene is prepared ([`Limits::caustic_budget`], ...); the reply before the job it announces
//! is queued ([`Limits::check_reply`]). A refusal names the flag and its value, so
//! the user knows what to ask the operator for: RESOURCE_EXHAUSTED for sizes, counts and the queue,
//! INVALID_ARGUMENT for settings out of range and malformed specs.
//!
//! Nothing here knows the farm: the callers pass in what is checked.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use farm_core::caustics::{BudgetLimit, CausticBudget};
use farm_core::render::{RenderError, RenderOverrides};
use farm_core::scene::{Adaptive, RenderSettings, Sampling, SamplingKind, SceneBundle, SceneError};
use farm_proto::pb::JobSpec;

use crate::error::FarmError;

/// The coordinator's limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// The most bytes one scene upload may declare (all its files together): what a submission can make the
    /// coordinator buffer before the scene is even parsed.
    pub max_upload_bytes: u64,
    /// The most triangles a scene may have: the triangles, their octree and the blob grow with them.
    pub max_triangles: usize,
    /// The most pixels (width x height) a job's image may have: the coordinator keeps the whole image.
    pub max_pixels: u64,
    /// The most samples per pixel a job may ask for: the work grows with them. With adaptive sampling it bounds
    /// the most a pixel can take, `(2^max_level + 1)^2`.
    pub max_spp: u32,
    /// The deepest reflection and refraction a job may ask for: with glass, rays fan out as 2^depth.
    pub max_depth: u32,
    /// The most unfinished jobs (queued, running or encoding) at once: each holds its image buffer.
    pub max_queued_jobs: usize,
    /// The largest gRPC message the coordinator decodes or encodes: bulk data moves in chunks of
    /// [`farm_proto::CHUNK_BYTES`] and the largest tile result is 3 MiB, so nothing legitimate comes near it.
    pub max_message_bytes: usize,
    /// The most point lights a scene may have: each is a shadow ray per shading point of every job, and a
    /// caustic source per specular triangle it reaches.
    pub max_lights: usize,
    /// The most beams the caustic pass of one scene may trace: its time.
    pub max_caustic_beams: u64,
    /// The most caustic triangles one scene's pass may store: its memory and blob.
    pub max_caustic_triangles: u64,
    /// The largest prepared scene (blob) in bytes: the coordinator caches it and every worker downloads it.
    pub max_scene_blob_bytes: u64,
    /// The longest one scene may take to load and prepare.
    pub max_prepare: Duration,
    /// The most scenes prepared at once: each takes the cores and the memory of a preparation.
    pub max_preparations: usize,
    /// The longest job label: every listing carries every label, so its page size and memory grow with them.
    pub max_label_bytes: usize,
    /// The most bytes all uploads in progress together may declare: `--max-upload-bytes` bounds one upload,
    /// this bounds them all, however many clients upload at once.
    pub upload_budget_bytes: u64,
    /// How long an upload may send nothing before it is dropped and its bytes freed: a stalled client must not
    /// hold its share of the budget (and its place in the queue) for ever.
    pub upload_idle_timeout: Duration,
}

impl Limits {
    /// 256 MiB: several times the 1.1-million-triangle bunnies scene (bench/farm-scenes/bunnies.toml).
    pub const DEFAULT_MAX_UPLOAD_BYTES: u64 = 256 << 20;
    /// 2^22 (4,194,304): twice a 2-million-triangle scene.
    pub const DEFAULT_MAX_TRIANGLES: usize = 1 << 22;
    /// 16384 x 16384, the largest image the project renders (805 MB as an 8-bit PNG's samples).
    pub const DEFAULT_MAX_PIXELS: u64 = 16384 * 16384;
    /// 1024 (a 32 x 32 grid): 64 times the spp16 of the project's big runs.
    pub const DEFAULT_MAX_SPP: u32 = 1024;
    /// 16 bounces: more than any scene of the project uses; glass can fan a ray out 2^16 times already.
    pub const DEFAULT_MAX_DEPTH: u32 = 16;
    /// 64 unfinished jobs.
    pub const DEFAULT_MAX_QUEUED_JOBS: usize = 64;
    /// 4 MiB, tonic's own default: four 1 MiB chunks, and more than the 3 MiB of a 512 x 512 float tile.
    pub const DEFAULT_MAX_MESSAGE_BYTES: usize = 4 << 20;
    /// 16 lights: the project's scenes have one; each light costs every job a shadow ray per shading point,
    /// and issue 15's glass scene 0.3 CPU-s and 14 MB of preparation a light (65 lights: 20 s, 1.04 GB).
    pub const DEFAULT_MAX_LIGHTS: usize = 16;
    /// 2^23 (8,388,608) beams: 28 times the 299,665 of bench/caustics/nefertiti-glass.toml, the project's
    /// heaviest caustic pass (5.3 s on all cores, BENCHMARKS.md table 5b).
    pub const DEFAULT_MAX_CAUSTIC_BEAMS: u64 = 1 << 23;
    /// 2^21 (2,097,152) caustic triangles: 45 times nefertiti-glass's 45,771; about 70 bytes each in the blob,
    /// so at most about 150 MB of it.
    pub const DEFAULT_MAX_CAUSTIC_TRIANGLES: u64 = 1 << 21;
    /// 512 MiB: what every worker downloads and holds decoded, and each of the `--scene-cache` entries; the
    /// 1.1-million-triangle bunnies scene, the project's largest, is far below (see README).
    pub const DEFAULT_MAX_SCENE_BLOB_BYTES: u64 = 512 << 20;
    /// 120 s: 23 times nefertiti-glass's caustic pass; a preparation holds cores the running jobs' tiles
    /// would use, and the submitting client waits for it.
    pub const DEFAULT_MAX_PREPARE: Duration = Duration::from_secs(120);
    /// 2 at once: a long preparation leaves room for another scene's, so a small submission does not wait
    /// behind a big one, and the memory of preparations stays at twice one's.
    pub const DEFAULT_MAX_PREPARATIONS: usize = 2;
    /// 1 GiB: four uploads of the largest size `--max-upload-bytes` admits by default at once, or dozens of the
    /// project's scenes; the coordinator's memory for uploads never goes past it.
    pub const DEFAULT_UPLOAD_BUDGET_BYTES: u64 = 1 << 30;
    /// 30 s: a chunk is at most 1 MiB, so only a link slower than 35 KB/s sends nothing for that long while it
    /// works; a stalled client's bytes are freed half a minute after it stops.
    pub const DEFAULT_UPLOAD_IDLE_TIMEOUT: Duration = Duration::from_secs(30);
    /// The smallest `--max-message-bytes` that still carries a 512 x 512 float tile (3 MiB) and its framing.
    pub const MIN_MESSAGE_BYTES: usize = (3 << 20) + (64 << 10);
    /// The largest tile side: a 512 x 512 tile of floats (3 MiB) still fits in one gRPC message.
    pub const MAX_TILE_SIZE: u32 = 512;
    /// 1 KiB: a scene path as a user types it, several times over.
    pub const DEFAULT_MAX_LABEL_BYTES: usize = 1024;
    /// The most jobs on one page of `ListJobs`: a few hundred KiB with labels of typical length; the page is
    /// cut shorter if its statuses would pass half of `--max-message-bytes`.
    pub const LIST_PAGE_JOBS: usize = 500;

    /// Refuses a job spec for anything it says on its own, before any of its upload is read: overrides out of
    /// range, a tile too large for one message, declared files beyond the limits, and file names no bundle may
    /// have.
    pub fn check_spec(&self, spec: &JobSpec) -> Result<(), FarmError> {
        self.check_overrides(spec)?;
        if spec.label.len() > self.max_label_bytes {
            return Err(FarmError::Limit(format!(
                "the job label is {} bytes, more than --max-label-bytes ({})",
                spec.label.len(),
                self.max_label_bytes
            )));
        }
        // The submitter is a label too, carried by every listing: the same bound.
        if spec.submitter.len() > self.max_label_bytes {
            return Err(FarmError::Limit(format!(
                "the submitter is {} bytes, more than --max-label-bytes ({})",
                spec.submitter.len(),
                self.max_label_bytes
            )));
        }
        if spec.tile_size > Self::MAX_TILE_SIZE {
            return Err(FarmError::Upload(format!(
                "tile size {} is more than {} (a tile's result must fit in one message)",
                spec.tile_size,
                Self::MAX_TILE_SIZE
            )));
        }
        self.check_declared(spec)
    }

    /// The settings a job renders with: the scene file's with the job's overrides, refused if the renderer
    /// cannot render them or they are beyond the limits.
    pub fn job_settings(
        &self,
        overrides: &RenderOverrides,
        base: &RenderSettings,
    ) -> Result<RenderSettings, FarmError> {
        let settings = overrides.apply(base)?;
        self.check_settings(&settings)?;
        Ok(settings)
    }

    /// Refuses a declaration beyond the limits, or with file names no bundle may have.
    fn check_declared(&self, spec: &JobSpec) -> Result<(), FarmError> {
        if spec.files.len() > SceneBundle::MAX_FILES {
            return Err(FarmError::TooLarge(format!(
                "{} files declared, more than the limit of {}",
                spec.files.len(),
                SceneBundle::MAX_FILES
            )));
        }
        if let Some(entry) = spec.files.iter().find(|entry| entry.size > SceneBundle::MAX_FILE_BYTES) {
            return Err(FarmError::TooLarge(format!(
                "{}: {} bytes, more than the per-file limit of {}",
                entry.name,
                entry.size,
                SceneBundle::MAX_FILE_BYTES
            )));
        }
        let total = spec.files.iter().fold(0_u64, |total, entry| total.saturating_add(entry.size));
        self.check_declared_upload(total)?;
        let names: BTreeSet<&str> = spec.files.iter().map(|entry| entry.name.as_str()).collect();
        if names.len() != spec.files.len() {
            return Err(FarmError::Upload("a file name appears twice".into()));
        }
        // The names and the main file, checked on an empty bundle with them.
        let empty = spec.files.iter().map(|entry| (entry.name.clone(), Vec::new()));
        SceneBundle::from_memory(spec.scene_name.clone(), empty)?;
        Ok(())
    }

    /// The refusal of an upload that does not fit in what the uploads in progress leave of the budget.
    pub fn budget_exhausted(&self, declared: u64, held: u64) -> FarmError {
        FarmError::Limit(format!(
            "the uploads in progress hold {held} of --upload-budget-bytes ({}), and this one declares {declared} \
             bytes; try again once they finish (an upload that stalls is dropped after --upload-idle-timeout-ms, \
             {} ms)",
            self.upload_budget_bytes,
            self.upload_idle_timeout.as_millis()
        ))
    }

    /// The refusal of an upload that sent nothing for `--upload-idle-timeout-ms`.
    pub fn upload_idle(&self, received: u64) -> FarmError {
        FarmError::Idle(format!(
            "the upload sent nothing for {} ms (--upload-idle-timeout-ms) after {received} bytes; it was dropped",
            self.upload_idle_timeout.as_millis()
        ))
    }

    /// Refuses an upload whose declared files add up to more than the limit, before any of it is read.
    fn check_declared_upload(&self, declared: u64) -> Result<(), FarmError> {
        if declared > self.max_upload_bytes {
            return Err(FarmError::Limit(format!(
                "scene upload exceeds the coordinator's --max-upload-bytes ({}): {declared} bytes declared",
                self.max_upload_bytes
            )));
        }
        Ok(())
    }

    /// Refuses the overrides of a job spec that are out of range on their own, before its scene is read.
    fn check_overrides(&self, spec: &JobSpec) -> Result<(), FarmError> {
        if let (Some(width), Some(height)) = (spec.width, spec.height) {
            self.check_pixels(width, height)?;
        }
        if let Some(spp) = spec.spp {
            self.check_spp(spp)?;
        }
        // A depth beyond the renderer's is left to its own message, once the scene's settings are known.
        let adaptive = spec.sampling.and_then(farm_proto::sampling::from_wire) == Some(SamplingKind::Adaptive);
        if let Some(max_level) = spec.max_level.filter(|&level| adaptive && level <= Adaptive::MAX_LEVEL) {
            self.check_max_level(max_level)?;
        }
        if let Some(depth) = spec.max_depth {
            self.check_depth(depth)?;
        }
        Ok(())
    }

    /// Refuses a job's final settings (the scene file's, overridden) beyond the limits.
    fn check_settings(&self, settings: &RenderSettings) -> Result<(), FarmError> {
        self.check_pixels(settings.width, settings.height)?;
        match settings.sampling {
            Sampling::Grid => self.check_spp(settings.spp)?,
            Sampling::Adaptive(adaptive) => self.check_max_level(adaptive.max_level)?,
        }
        self.check_depth(settings.max_depth)
    }

    /// Refuses a job of more tiles than a tile index can number (`u32`): possible only with a `--max-pixels`
    /// above 2^32 and tiny tiles.
    pub fn check_tiles(&self, settings: &RenderSettings, tile_size: u32) -> Result<(), FarmError> {
        let tiles = crate::tile_grid::TileGrid::new(settings.width, settings.height, tile_size).count();
        if tiles > u64::from(u32::MAX) {
            return Err(FarmError::Limit(format!(
                "a {}x{} image in tiles of {tile_size} has {tiles} tiles, more than {}; use larger tiles",
                settings.width,
                settings.height,
                u32::MAX
            )));
        }
        Ok(())
    }

    /// Refuses one more job when `unfinished` jobs are already queued, running or encoding (or admitted and on
    /// their way).
    pub fn check_queue(&self, unfinished: usize) -> Result<(), FarmError> {
        if unfinished >= self.max_queued_jobs {
            return Err(FarmError::Limit(format!(
                "the job queue is full: {unfinished} unfinished jobs, the coordinator's --max-queued-jobs ({}); \
                 try again later",
                self.max_queued_jobs
            )));
        }
        Ok(())
    }

    /// The refusal of an upload message tonic found larger than `--max-message-bytes` from its length prefix.
    pub fn message_too_large(&self) -> FarmError {
        FarmError::Limit(format!(
            "a message of the scene upload exceeds the coordinator's --max-message-bytes ({}); send files in chunks of at most {} \
             bytes",
            self.max_message_bytes,
            farm_proto::CHUNK_BYTES
        ))
    }

    /// A scene loading error, with the triangle limit named by its flag (and RESOURCE_EXHAUSTED) when it is
    /// the one crossed.
    pub fn scene_error(&self, error: SceneError) -> FarmError {
        match error {
            SceneError::TooManyTriangles { file, limit } if limit == self.max_triangles => FarmError::Limit(format!(
                "{file}: the scene has more triangles than the coordinator's --max-triangles ({})",
                self.max_triangles
            )),
            SceneError::TooManyTriangles { .. } => FarmError::Limit(error.to_string()),
            error => FarmError::Scene(error),
        }
    }

    /// The caustic pass's budget for a preparation that must end by `deadline`.
    pub fn caustic_budget(&self, deadline: Instant) -> CausticBudget {
        CausticBudget {
            max_beams: self.max_caustic_beams,
            max_caustic_triangles: self.max_caustic_triangles,
            deadline: Some(deadline),
        }
    }

    /// The lights of a loaded scene against `--max-lights`.
    pub fn check_lights(&self, file: &str, lights: usize) -> Result<(), FarmError> {
        if lights > self.max_lights {
            return Err(FarmError::Limit(format!(
                "{file}: the scene has {lights} lights, more than --max-lights ({})",
                self.max_lights
            )));
        }
        Ok(())
    }

    /// The refusal of a scene whose caustic pass crossed a limit of its budget.
    pub fn caustics_error(&self, file: &str, limit: BudgetLimit) -> FarmError {
        FarmError::Limit(match limit {
            BudgetLimit::Beams => format!(
                "{file}: the caustic pass needs more than --max-caustic-beams ({}) beams",
                self.max_caustic_beams
            ),
            BudgetLimit::CausticTriangles => format!(
                "{file}: the caustic pass makes more than --max-caustic-triangles ({}) caustic triangles",
                self.max_caustic_triangles
            ),
            BudgetLimit::Time => return self.prepare_time_error(file),
        })
    }

    /// The refusal of a scene whose preparation took longer than `--max-prepare-seconds`.
    pub fn prepare_time_error(&self, file: &str) -> FarmError {
        FarmError::Limit(format!(
            "{file}: preparing the scene takes longer than --max-prepare-seconds ({})",
            self.max_prepare.as_secs()
        ))
    }

    /// A prepared scene's size against `--max-scene-blob-bytes`.
    pub fn check_blob(&self, file: &str, bytes: usize) -> Result<(), FarmError> {
        if bytes as u64 > self.max_scene_blob_bytes {
            return Err(FarmError::Limit(format!(
                "{file}: the prepared scene is {bytes} bytes, more than --max-scene-blob-bytes ({})",
                self.max_scene_blob_bytes
            )));
        }
        Ok(())
    }

    /// The refusal of a new scene when `--max-preparations` scenes are being prepared already.
    pub fn preparations_busy(&self) -> FarmError {
        FarmError::Limit(format!(
            "{} other scenes are being prepared, --max-preparations ({}); try again later",
            self.max_preparations, self.max_preparations
        ))
    }

    /// A reply of `bytes` against `--max-message-bytes`: checked before the job it announces is queued, so a
    /// client never misses hearing of a job that exists.
    pub fn check_reply(&self, bytes: usize) -> Result<(), FarmError> {
        if bytes > self.max_message_bytes {
            return Err(FarmError::Limit(format!(
                "the reply to this submission would be {bytes} bytes, more than --max-message-bytes ({}); \
                 nothing was queued (a shorter label makes it smaller)",
                self.max_message_bytes
            )));
        }
        Ok(())
    }

    /// The image size against `--max-pixels`.
    fn check_pixels(&self, width: u32, height: u32) -> Result<(), FarmError> {
        let pixels = u64::from(width) * u64::from(height);
        if pixels > self.max_pixels {
            return Err(FarmError::Limit(format!(
                "a {width}x{height} image has {pixels} pixels, more than the coordinator's --max-pixels ({})",
                self.max_pixels
            )));
        }
        Ok(())
    }

    /// The samples per pixel against `--max-spp`.
    fn check_spp(&self, spp: u32) -> Result<(), FarmError> {
        if spp > self.max_spp {
            let message = format!("{spp} is more than the coordinator's --max-spp ({})", self.max_spp);
            return Err(RenderError::InvalidSetting { setting: "spp", message }.into());
        }
        Ok(())
    }

    /// Adaptive sampling's depth against `--max-spp`: the most samples a pixel can take at that depth.
    fn check_max_level(&self, max_level: u32) -> Result<(), FarmError> {
        let samples = Adaptive { max_level, ..Adaptive::default() }.max_samples();
        if samples > self.max_spp {
            let message = format!(
                "{max_level} takes up to {samples} samples a pixel ((2^{max_level} + 1)^2), more than the \
                 coordinator's --max-spp ({}); ask for a lower max_level",
                self.max_spp
            );
            return Err(RenderError::InvalidSetting { setting: "max_level", message }.into());
        }
        Ok(())
    }

    /// The bounce limit against `--max-depth`.
    fn check_depth(&self, depth: u32) -> Result<(), FarmError> {
        if depth > self.max_depth {
            let message = format!("{depth} is more than the coordinator's --max-depth ({})", self.max_depth);
            return Err(RenderError::InvalidSetting { setting: "max_depth", message }.into());
        }
        Ok(())
    }
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            max_upload_bytes: Self::DEFAULT_MAX_UPLOAD_BYTES,
            max_triangles: Self::DEFAULT_MAX_TRIANGLES,
            max_pixels: Self::DEFAULT_MAX_PIXELS,
            max_spp: Self::DEFAULT_MAX_SPP,
            max_depth: Self::DEFAULT_MAX_DEPTH,
            max_queued_jobs: Self::DEFAULT_MAX_QUEUED_JOBS,
            max_message_bytes: Self::DEFAULT_MAX_MESSAGE_BYTES,
            max_lights: Self::DEFAULT_MAX_LIGHTS,
            max_caustic_beams: Self::DEFAULT_MAX_CAUSTIC_BEAMS,
            max_caustic_triangles: Self::DEFAULT_MAX_CAUSTIC_TRIANGLES,
            max_scene_blob_bytes: Self::DEFAULT_MAX_SCENE_BLOB_BYTES,
            max_prepare: Self::DEFAULT_MAX_PREPARE,
            max_preparations: Self::DEFAULT_MAX_PREPARATIONS,
            max_label_bytes: Self::DEFAULT_MAX_LABEL_BYTES,
            upload_budget_bytes: Self::DEFAULT_UPLOAD_BUDGET_BYTES,
            upload_idle_timeout: Self::DEFAULT_UPLOAD_IDLE_TIMEOUT,
        }
    }
}

#[cfg(test)]
mod tests {
    use farm_core::scene::{Adaptive, Camera, CausticsMode, Falloff, RenderSettings, Sampling, ToneMap};
    use farm_proto::pb::JobSpec;
    use glam::Vec3;
    use tonic::{Code, Status};

    use super::Limits;

    /// The status a check's error travels as, and its message.
    fn status(result: Result<(), crate::error::FarmError>) -> (Code, String) {
        let status = Status::from(result.err().unwrap_or_else(|| panic!("the check passed")));
        (status.code(), status.message().to_owned())
    }

    /// Settings with this size, samples and depth.
    fn settings(width: u32, height: u32, spp: u32, max_depth: u32) -> RenderSettings {
        RenderSettings {
            camera: Camera { eye: Vec3::ZERO, look_at: Vec3::Z, up: Vec3::Y, fov_y_degrees: 40.0 },
            width,
            height,
            spp,
            sampling: farm_core::scene::Sampling::Grid,
            max_depth,
            ambient: Vec3::ZERO,
            background: Vec3::ZERO,
            falloff: Falloff::None,
            caustics: CausticsMode::Off,
            caustic_quality: Default::default(),
            exposure: 0.0,
            tone_map: ToneMap::None,
        }
    }

    #[test]
    fn the_defaults_admit_the_projects_big_runs() {
        let limits = Limits::default();
        assert!(limits.check_settings(&settings(16384, 16384, 16, 5)).is_ok());
        assert!(limits.max_triangles >= 2_000_000);
        assert!(limits.check_declared_upload(64 << 20).is_ok());
    }

    #[test]
    fn each_refusal_names_its_flag_and_value_with_the_right_code() {
        let limits = Limits { max_pixels: 100, max_spp: 4, max_depth: 3, max_queued_jobs: 2, ..Limits::default() };
        assert_eq!(
            status(limits.check_settings(&settings(11, 10, 1, 1))),
            (
                Code::ResourceExhausted,
                "a 11x10 image has 110 pixels, more than the coordinator's --max-pixels (100)".into()
            )
        );
        assert!(limits.check_settings(&settings(10, 10, 4, 3)).is_ok(), "the limits themselves are allowed");
        assert_eq!(
            status(limits.check_settings(&settings(1, 1, 9, 1))),
            (Code::InvalidArgument, "spp: 9 is more than the coordinator's --max-spp (4)".into())
        );
        assert_eq!(
            status(limits.check_settings(&settings(1, 1, 1, 4))),
            (Code::InvalidArgument, "max_depth: 4 is more than the coordinator's --max-depth (3)".into())
        );
        let deep = RenderSettings {
            sampling: Sampling::Adaptive(Adaptive { max_level: 1, ..Adaptive::default() }),
            ..settings(1, 1, 1, 1)
        };
        assert_eq!(
            status(limits.check_settings(&deep)),
            (
                Code::InvalidArgument,
                "max_level: 1 takes up to 9 samples a pixel ((2^1 + 1)^2), more than the coordinator's --max-spp \
                 (4); ask for a lower max_level"
                    .into()
            )
        );
        let (code, message) = status(limits.check_queue(2));
        assert_eq!(code, Code::ResourceExhausted);
        assert!(message.contains("the coordinator's --max-queued-jobs (2)"), "{message}");
        assert!(limits.check_queue(1).is_ok());
        let (code, message) = status(limits.check_declared_upload(limits.max_upload_bytes + 1));
        assert_eq!(code, Code::ResourceExhausted);
        assert!(message.contains("exceeds the coordinator's --max-upload-bytes (268435456)"), "{message}");
    }

    #[test]
    fn an_adaptive_depth_beyond_max_spp_is_refused_from_the_spec_alone() {
        let limits = Limits::default();
        let five = Adaptive { max_level: 5, ..Adaptive::default() };
        let adaptive = RenderSettings { sampling: Sampling::Adaptive(five), ..settings(8, 8, 1, 1) };
        let (code, message) = status(limits.check_settings(&adaptive));
        assert_eq!(code, Code::InvalidArgument);
        assert!(
            message.starts_with("max_level: 5 takes up to 1089 samples") && message.contains("(1024)"),
            "{message}"
        );
        assert!(limits
            .check_settings(&RenderSettings {
                sampling: Sampling::Adaptive(Adaptive { max_level: 4, ..five }),
                ..adaptive
            })
            .is_ok());
        let spec = |sampling, max_level| JobSpec { sampling, max_level, ..JobSpec::default() };
        let adaptive_wire = Some(farm_proto::sampling::to_wire(farm_core::scene::SamplingKind::Adaptive));
        let (code, message) = status(limits.check_overrides(&spec(adaptive_wire, Some(5))));
        assert_eq!(code, Code::InvalidArgument, "{message}");
        assert!(limits.check_overrides(&spec(adaptive_wire, Some(4))).is_ok());
        assert!(
            limits.check_overrides(&spec(adaptive_wire, Some(6))).is_ok(),
            "past the renderer's depth: its message, later"
        );
        assert!(limits.check_overrides(&spec(None, Some(5))).is_ok(), "without adaptive: the renderer says why, later");
    }
}
