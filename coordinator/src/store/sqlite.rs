//! [`SqliteStore`]: the [`JobStore`] in an embedded SQLite database, `DIR/farm.sqlite`, in WAL mode.
//!
//! WAL mode lets the reads (a fetch of an old result, a restart) run beside the writer, and makes a commit one
//! append to the log. `synchronous = FULL` syncs the log at every commit, so a tile acknowledged to a worker
//! survives a power cut as well as a crash of the coordinator; the [`Committer`](super::Committer) groups
//! concurrent calls into one commit, which is what keeps that affordable (BENCHMARKS.md, the farm section).
//!
//! Bundle files are stored in chunks of [`FILE_CHUNK`] bytes: a file may be larger (2 GiB) than SQLite's
//! largest value (1 GB).

use std::path::Path;
use std::sync::{Mutex, MutexGuard, PoisonError};

use bytes::Bytes;
use farm_core::scene::SceneBundle;
use rusqlite::types::Value;
use rusqlite::{params, Connection, OptionalExtension};

use super::outage::unwritable;
use super::{new_instance_id, Change, JobRecord, JobStore, StoreError, StoredJob, TileRecord};
use crate::cost::Reported;
use crate::ids::{BundleHash, InstanceId, JobId, JobState};

/// The database's file name inside the data directory.
pub const DATABASE_FILE: &str = "farm.sqlite";
/// The layout version, in `PRAGMA user_version`: a database of another layout is refused, not misread.
/// Version 2 records each job's renderer version; a version 1 database is migrated (its jobs get an empty
/// renderer, "before versions were recorded"). Version 3 records who submitted each job and whether it is paused
/// (the web monitor's and `farm pause`'s); older databases are migrated (their jobs have no submitter, and run).
/// Version 4 records each tile's primary rays and pixels by level (adaptive sampling's), and a done job's rays,
/// primary rays and levels, kept when its tiles go; older databases are migrated (their tiles and done jobs
/// count no primary rays and no levels, which is right for their grid jobs' tiles, and their done jobs' rays
/// were not kept).
const SCHEMA_VERSION: i64 = 4;
/// What version 3 added to version 2, run by a migration from either older layout.
const ADD_VERSION_3: &str = "ALTER TABLE jobs ADD COLUMN submitter TEXT NOT NULL DEFAULT ''; \
                             ALTER TABLE jobs ADD COLUMN paused INTEGER NOT NULL DEFAULT 0;";
/// What version 4 added to version 3, run by a migration from any older layout.
const ADD_VERSION_4: &str = "ALTER TABLE tiles ADD COLUMN primary_rays INTEGER NOT NULL DEFAULT 0; \
                             ALTER TABLE tiles ADD COLUMN levels BLOB NOT NULL DEFAULT x''; \
                             ALTER TABLE jobs ADD COLUMN rays INTEGER NOT NULL DEFAULT 0; \
                             ALTER TABLE jobs ADD COLUMN primary_rays INTEGER NOT NULL DEFAULT 0; \
                             ALTER TABLE jobs ADD COLUMN levels BLOB NOT NULL DEFAULT x'';";
/// The most levels a stored histogram holds: adaptive sampling's levels 0 to its deepest.
const STORED_LEVELS: usize = farm_core::scene::Adaptive::MAX_LEVEL as usize + 1;
/// How long a statement waits for a lock another connection holds.
const BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);
/// The largest piece of a bundle file in one row.
const FILE_CHUNK: usize = 64 << 20;

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS bundles (hash BLOB PRIMARY KEY, scene_name TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS bundle_files (
    hash BLOB NOT NULL, file INTEGER NOT NULL, chunk INTEGER NOT NULL, name TEXT NOT NULL, bytes BLOB NOT NULL,
    PRIMARY KEY (hash, file, chunk));
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY, label TEXT NOT NULL, priority INTEGER NOT NULL, settings BLOB NOT NULL,
    tile_size INTEGER NOT NULL, format INTEGER NOT NULL, bundle BLOB NOT NULL, state TEXT NOT NULL, error TEXT,
    renderer TEXT NOT NULL DEFAULT '', submitter TEXT NOT NULL DEFAULT '', paused INTEGER NOT NULL DEFAULT 0,
    rays INTEGER NOT NULL DEFAULT 0, primary_rays INTEGER NOT NULL DEFAULT 0, levels BLOB NOT NULL DEFAULT x'');
CREATE TABLE IF NOT EXISTS tiles (
    job INTEGER NOT NULL, tile INTEGER NOT NULL, rays INTEGER NOT NULL, samples BLOB NOT NULL,
    primary_rays INTEGER NOT NULL DEFAULT 0, levels BLOB NOT NULL DEFAULT x'', PRIMARY KEY (job, tile));
CREATE TABLE IF NOT EXISTS results (job INTEGER PRIMARY KEY, file BLOB NOT NULL);
";

/// Added to layout 1 without a version change (a database without it gets it, and a new instance id, on open):
/// the coordinator instance whose job ids the database holds.
const META: &str = "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL);";

/// Added to layout 1 the same way: each image file's BLAKE3 hash, checked when the file is read back (a file
/// stored before the table existed has none, and is served unchecked).
const RESULT_HASHES: &str = "CREATE TABLE IF NOT EXISTS result_hashes (job INTEGER PRIMARY KEY, hash BLOB NOT NULL);";

/// The SQLite job store.
#[derive(Debug)]
pub struct SqliteStore {
    /// The connection the writer thread commits through.
    writer: Mutex<Connection>,
    /// A second connection for reads, which WAL mode lets run while a commit is in progress.
    reader: Mutex<Connection>,
    /// The instance id kept in the `meta` table: the same for every coordinator that opens this database.
    instance: InstanceId,
    /// The data directory, which a write that finds the disk full names for the operator.
    dir: String,
}

impl SqliteStore {
    /// Opens (creating if need be) `dir/farm.sqlite`.
    pub fn open(dir: &Path) -> Result<SqliteStore, StoreError> {
        let path = dir.join(DATABASE_FILE);
        let open_error = |reason| StoreError::Open { path: path.display().to_string(), reason };
        std::fs::create_dir_all(dir).map_err(|error| StoreError::Open {
            path: path.display().to_string(),
            reason: rusqlite::Error::InvalidPath(format!("creating {}: {error}", dir.display()).into()),
        })?;
        let writer = Connection::open(&path).map_err(open_error)?;
        // Another coordinator (or a leftover connection) writing at the same moment is waited for, not an error.
        writer.busy_timeout(BUSY_TIMEOUT).map_err(open_error)?;
        let mode: String = writer.query_row("PRAGMA journal_mode = WAL", [], |row| row.get(0)).map_err(open_error)?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(StoreError::Corrupt(format!("a database that refuses WAL mode (journal mode {mode})")));
        }
        writer.execute_batch("PRAGMA synchronous = FULL; PRAGMA foreign_keys = OFF;").map_err(open_error)?;
        let version: i64 = writer.query_row("PRAGMA user_version", [], |row| row.get(0)).map_err(open_error)?;
        match version {
            0 => {
                // Before the first table: only then can SQLite give deleted jobs' pages back to the file system.
                writer.execute_batch("PRAGMA auto_vacuum = INCREMENTAL").map_err(open_error)?;
                writer.execute_batch(SCHEMA).map_err(open_error)?;
                writer.execute_batch(&format!("PRAGMA user_version = {SCHEMA_VERSION}")).map_err(open_error)?;
            }
            1 => {
                writer
                    .execute_batch(&format!(
                        "BEGIN; ALTER TABLE jobs ADD COLUMN renderer TEXT NOT NULL DEFAULT ''; {ADD_VERSION_3} \
                         {ADD_VERSION_4} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;"
                    ))
                    .map_err(open_error)?;
            }
            2 => {
                writer
                    .execute_batch(&format!(
                        "BEGIN; {ADD_VERSION_3} {ADD_VERSION_4} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;"
                    ))
                    .map_err(open_error)?;
            }
            3 => {
                writer
                    .execute_batch(&format!("BEGIN; {ADD_VERSION_4} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;"))
                    .map_err(open_error)?;
            }
            SCHEMA_VERSION => {}
            other => {
                return Err(StoreError::Corrupt(format!(
                    "layout version {other}; this coordinator reads version {SCHEMA_VERSION}"
                )))
            }
        }
        writer.execute_batch(META).map_err(open_error)?;
        writer.execute_batch(RESULT_HASHES).map_err(open_error)?;
        // SQLite integers are signed: the id is stored as the same 64 bits.
        writer
            .execute(
                "INSERT OR IGNORE INTO meta (key, value) VALUES ('instance', ?1)",
                params![new_instance_id() as i64],
            )
            .map_err(open_error)?;
        let stored: i64 = writer
            .query_row("SELECT value FROM meta WHERE key = 'instance'", [], |row| row.get(0))
            .map_err(open_error)?;
        let instance = stored as InstanceId;
        if instance == 0 {
            return Err(StoreError::Corrupt("the coordinator instance id 0, which names no instance".into()));
        }
        let reader = Connection::open(&path).map_err(open_error)?;
        reader.busy_timeout(BUSY_TIMEOUT).map_err(open_error)?;
        let dir = dir.display().to_string();
        Ok(SqliteStore { writer: Mutex::new(writer), reader: Mutex::new(reader), instance, dir })
    }

    /// Applies `changes` in one transaction, failing with SQLite's error as it is.
    fn write(&self, changes: &[&Change]) -> Result<(), StoreError> {
        let mut connection = Self::locked(&self.writer);
        let transaction = connection.transaction()?;
        for change in changes {
            match change {
                Change::Bundle { hash, bundle } => {
                    let inserted = transaction
                        .prepare_cached("INSERT OR IGNORE INTO bundles (hash, scene_name) VALUES (?1, ?2)")?
                        .execute(params![&hash[..], bundle.scene_name])?;
                    if inserted == 0 {
                        continue;
                    }
                    let mut insert = transaction.prepare_cached(
                        "INSERT INTO bundle_files (hash, file, chunk, name, bytes) VALUES (?1, ?2, ?3, ?4, ?5)",
                    )?;
                    for (file, (name, bytes)) in bundle.files.iter().enumerate() {
                        // An empty file still needs its row, so it comes back.
                        let chunks: Vec<&[u8]> =
                            if bytes.is_empty() { vec![&[][..]] } else { bytes.chunks(FILE_CHUNK).collect() };
                        for (chunk, piece) in chunks.into_iter().enumerate() {
                            insert.execute(params![&hash[..], file as i64, chunk as i64, name, piece])?;
                        }
                    }
                }
                Change::Job(job) | Change::Restart(job) => {
                    transaction
                        .prepare_cached(
                            "INSERT OR REPLACE INTO jobs (id, label, priority, settings, tile_size, format, bundle, \
                             state, error, renderer, submitter, paused) \
                             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
                        )?
                        .execute(params![
                            job.id as i64,
                            job.label,
                            job.priority,
                            &job.settings[..],
                            job.tile_size,
                            farm_proto::format::to_wire(job.format),
                            &job.bundle[..],
                            state_name(job.state),
                            job.error,
                            job.renderer,
                            job.submitter,
                            job.paused,
                        ])?;
                    if matches!(change, Change::Restart(_)) {
                        transaction.prepare_cached("DELETE FROM tiles WHERE job = ?1")?.execute([job.id as i64])?;
                    }
                }
                Change::Tile { job, tile } => {
                    transaction
                        .prepare_cached(
                            "INSERT OR IGNORE INTO tiles (job, tile, rays, primary_rays, levels, samples) \
                             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                        )?
                        .execute(params![
                            *job as i64,
                            tile.tile,
                            tile.cost.rays as i64,
                            tile.cost.primary_rays as i64,
                            levels_blob(&tile.cost.levels),
                            &tile.samples[..]
                        ])?;
                }
                Change::State { job, state, error } => {
                    transaction
                        .prepare_cached("UPDATE jobs SET state = ?2, error = ?3 WHERE id = ?1")?
                        .execute(params![*job as i64, state_name(*state), error])?;
                    if state.is_finished() {
                        transaction.prepare_cached("DELETE FROM tiles WHERE job = ?1")?.execute([*job as i64])?;
                    }
                }
                Change::Control { job, priority, paused } => {
                    transaction
                        .prepare_cached("UPDATE jobs SET priority = ?2, paused = ?3 WHERE id = ?1")?
                        .execute(params![*job as i64, priority, paused])?;
                }
                Change::Delete { job } => delete_job(&transaction, *job)?,
                Change::Result { job, file, totals } => {
                    transaction
                        .prepare_cached("INSERT OR REPLACE INTO results (job, file) VALUES (?1, ?2)")?
                        .execute(params![*job as i64, &file[..]])?;
                    transaction
                        .prepare_cached("INSERT OR REPLACE INTO result_hashes (job, hash) VALUES (?1, ?2)")?
                        .execute(params![*job as i64, &blake3::hash(file).as_bytes()[..]])?;
                    transaction
                        .prepare_cached(
                            "UPDATE jobs SET state = ?2, error = NULL, rays = ?3, primary_rays = ?4, levels = ?5 \
                             WHERE id = ?1",
                        )?
                        .execute(params![
                            *job as i64,
                            state_name(JobState::Done),
                            totals.rays as i64,
                            totals.primary_rays as i64,
                            levels_blob(&totals.levels)
                        ])?;
                    transaction.prepare_cached("DELETE FROM tiles WHERE job = ?1")?.execute([*job as i64])?;
                }
            }
        }
        transaction.commit()?;
        if changes.iter().any(|change| matches!(change, Change::Delete { .. })) {
            // Gives the freed pages back (a database made before auto_vacuum keeps them for later rows instead).
            connection.execute_batch("PRAGMA incremental_vacuum")?;
        }
        Ok(())
    }

    /// A connection, taken over if a panic poisoned its lock (SQLite rolls back what the panic left open).
    fn locked(connection: &Mutex<Connection>) -> MutexGuard<'_, Connection> {
        connection.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// A job state's name in the database.
fn state_name(state: JobState) -> &'static str {
    state.name()
}

/// A job state from its name in the database.
fn parse_state(name: &str) -> Result<JobState, StoreError> {
    JobState::from_name(name).ok_or_else(|| StoreError::Corrupt(format!("a job in the unknown state {name:?}")))
}

/// A histogram's counts as stored: each a little-endian 64-bit integer, from level 0.
fn levels_blob(levels: &[u64]) -> Vec<u8> {
    levels.iter().flat_map(|count| count.to_le_bytes()).collect()
}

/// A histogram's counts from their column; `None` for bytes no histogram was stored as (a length that is not a
/// whole number of counts, or more than [`STORED_LEVELS`] of them).
fn parse_levels(bytes: &[u8]) -> Option<Vec<u64>> {
    if !bytes.len().is_multiple_of(8) || bytes.len() > 8 * STORED_LEVELS {
        return None;
    }
    Some(bytes.chunks_exact(8).map(|count| u64::from_le_bytes(count.try_into().unwrap_or_default())).collect())
}

/// A done job's totals from its columns: the rays, primary rays and levels. They are statistics, so a damaged
/// value reads as zero (logged) rather than failing the job.
fn job_totals(id: JobId, columns: &[Value]) -> Reported {
    let count = |index: usize| match columns.get(index) {
        Some(Value::Integer(value)) => Some(*value as u64),
        _ => None,
    };
    let levels = match columns.get(2) {
        Some(Value::Blob(bytes)) => parse_levels(bytes),
        _ => None,
    };
    match (count(0), count(1), levels) {
        (Some(rays), Some(primary_rays), Some(levels)) => Reported { rays, primary_rays, levels },
        _ => {
            tracing::warn!(job = id, "a stored job's rays or levels are damaged; they read as none");
            Reported::default()
        }
    }
}

/// A bundle hash from its column.
fn parse_hash(bytes: &[u8]) -> Result<BundleHash, StoreError> {
    bytes.try_into().map_err(|_| StoreError::Corrupt(format!("a bundle hash of {} bytes", bytes.len())))
}

impl JobStore for SqliteStore {
    fn durable(&self) -> bool {
        true
    }

    fn instance(&self) -> InstanceId {
        self.instance
    }

    fn apply(&self, changes: &[&Change]) -> Result<(), StoreError> {
        // Only the writes that a full disk or a read-only file system fail are the outage's; the others stay
        // as they are.
        self.write(changes).map_err(|error| match &error {
            StoreError::Sqlite(sqlite) => unwritable(&self.dir, sqlite).map_or(error, StoreError::Unwritable),
            _ => error,
        })
    }

    fn jobs(&self) -> Result<Vec<StoredJob>, StoreError> {
        let connection = Self::locked(&self.reader);
        let mut select = connection.prepare(
            "SELECT id, label, priority, settings, tile_size, format, bundle, state, error, renderer, submitter, \
             paused, rays, primary_rays, levels FROM jobs ORDER BY id",
        )?;
        let mut rows = select.query([])?;
        let mut jobs = Vec::new();
        while let Some(row) = rows.next()? {
            // Each column as whatever it holds: a bad value fails its job, not the store.
            let columns: Vec<Value> = (0..15).map(|column| row.get(column)).collect::<Result<_, _>>()?;
            let (record, totals) = columns.split_at(12);
            match job_record(record) {
                Ok(record) => {
                    let totals = if record.state == JobState::Done {
                        job_totals(record.id, totals)
                    } else {
                        Reported::default()
                    };
                    jobs.push(StoredJob { record, tiles: Vec::new(), totals });
                }
                Err(reason) => tracing::error!(row = ?columns.first(), %reason, "a stored job row is skipped"),
            }
        }
        let mut tiles =
            connection.prepare("SELECT tile, rays, primary_rays, levels, samples FROM tiles WHERE job = ?1")?;
        for job in jobs.iter_mut().filter(|job| !job.record.state.is_finished()) {
            let rows = tiles.query_map([job.record.id as i64], |row| {
                let tile: u32 = row.get(0)?;
                let (rays, primary_rays) = (row.get::<_, i64>(1)? as u64, row.get::<_, i64>(2)? as u64);
                let levels = parse_levels(&row.get::<_, Vec<u8>>(3)?);
                let cost = levels.map(|levels| Reported { rays, primary_rays, levels });
                Ok((tile, cost, row.get::<_, Vec<u8>>(4)?))
            })?;
            for row in rows {
                let (tile, cost, samples) = row?;
                match cost {
                    Some(cost) => job.tiles.push(TileRecord { tile, cost, samples: Bytes::from(samples) }),
                    None => {
                        tracing::warn!(
                            job = job.record.id,
                            tile,
                            "a stored tile's levels are damaged; it is rendered again"
                        );
                    }
                }
            }
        }
        Ok(jobs)
    }

    fn bundle(&self, hash: &BundleHash) -> Result<Option<SceneBundle>, StoreError> {
        let connection = Self::locked(&self.reader);
        let scene_name: Option<String> = connection
            .query_row("SELECT scene_name FROM bundles WHERE hash = ?1", [&hash[..]], |row| row.get(0))
            .optional()?;
        let Some(scene_name) = scene_name else { return Ok(None) };
        let mut select =
            connection.prepare("SELECT file, name, bytes FROM bundle_files WHERE hash = ?1 ORDER BY file, chunk")?;
        let mut files: Vec<(i64, String, Vec<u8>)> = Vec::new();
        let rows = select.query_map([&hash[..]], |row| Ok((row.get(0)?, row.get(1)?, row.get::<_, Vec<u8>>(2)?)))?;
        for row in rows {
            let (file, name, bytes): (i64, String, Vec<u8>) = row?;
            match files.last_mut() {
                Some((last, _, collected)) if *last == file => collected.extend_from_slice(&bytes),
                _ => files.push((file, name, bytes)),
            }
        }
        let bundle = SceneBundle::from_memory(scene_name, files.into_iter().map(|(_, name, bytes)| (name, bytes)))
            .map_err(|error| StoreError::Corrupt(format!("a scene bundle that no longer loads: {error}")))?;
        Ok(Some(bundle))
    }

    fn result(&self, job: JobId) -> Result<Option<Vec<u8>>, StoreError> {
        let connection = Self::locked(&self.reader);
        let stored: Option<(Vec<u8>, Option<Vec<u8>>)> = connection
            .query_row(
                "SELECT file, hash FROM results LEFT JOIN result_hashes USING (job) WHERE job = ?1",
                [job as i64],
                |row| Ok((row.get(0)?, row.get(1)?)),
            )
            .optional()?;
        let Some((file, hash)) = stored else { return Ok(None) };
        if hash.is_some_and(|hash| hash[..] != blake3::hash(&file).as_bytes()[..]) {
            return Err(StoreError::Corrupt(format!(
                "an image file of job {job} that no longer matches its hash (the store was changed)"
            )));
        }
        Ok(Some(file))
    }

    fn data_bytes(&self) -> Result<u64, StoreError> {
        let connection = Self::locked(&self.reader);
        let used: i64 = connection.query_row(
            "SELECT (page_count - freelist_count) * page_size FROM pragma_page_count, pragma_freelist_count, \
             pragma_page_size",
            [],
            |row| row.get(0),
        )?;
        Ok(used.max(0) as u64)
    }

    fn tile(&self, job: JobId, tile: u32) -> Result<Option<Vec<u8>>, StoreError> {
        let connection = Self::locked(&self.reader);
        Ok(connection
            .query_row("SELECT samples FROM tiles WHERE job = ?1 AND tile = ?2", params![job as i64, tile], |row| {
                row.get(0)
            })
            .optional()?)
    }
}

/// The largest job id read back: later ids count up from the largest, and must stay positive as SQLite's
/// signed integers for as long as a farm could submit jobs (2^62 of them).
const MAX_STORED_ID: i64 = 1 << 62;

/// A job row's record. A value that cannot be what its column should hold makes the job failed, with the
/// reason, so `farm jobs` shows it and `farm delete` can remove it; only a row without a usable id (one that
/// is not a positive integer up to [`MAX_STORED_ID`], which later ids would wrap from) is refused outright.
fn job_record(columns: &[Value]) -> Result<JobRecord, String> {
    let id = match columns.first() {
        Some(Value::Integer(id)) if (1..=MAX_STORED_ID).contains(id) => *id as JobId,
        other => {
            let id = describe(other.unwrap_or(&Value::Null));
            return Err(format!("the job id {id} is not in 1..={MAX_STORED_ID}, so later ids would wrap"));
        }
    };
    let mut problems = Vec::new();
    let mut wrong = |index: usize, name: &str, kind: &str| {
        let value = describe(columns.get(index).unwrap_or(&Value::Null));
        problems.push(format!("its {name} column holds {value}, not {kind}"));
    };
    let text = |index: usize| match columns.get(index) {
        Some(Value::Text(text)) => Some(text.clone()),
        _ => None,
    };
    let integer = |index: usize| match columns.get(index) {
        Some(Value::Integer(value)) => Some(*value),
        _ => None,
    };
    let blob = |index: usize| match columns.get(index) {
        Some(Value::Blob(bytes)) => Some(bytes.clone()),
        _ => None,
    };
    let label = text(1).unwrap_or_else(|| {
        wrong(1, "label", "text");
        String::new()
    });
    let priority = integer(2).and_then(|value| i32::try_from(value).ok()).unwrap_or_else(|| {
        wrong(2, "priority", "a 32-bit integer");
        0
    });
    let settings = blob(3).unwrap_or_else(|| {
        wrong(3, "settings", "bytes");
        Vec::new()
    });
    let tile_size = integer(4).and_then(|value| u32::try_from(value).ok()).unwrap_or_else(|| {
        wrong(4, "tile_size", "a tile size");
        1
    });
    let format = integer(5).and_then(|value| i32::try_from(value).ok()).and_then(farm_proto::format::from_wire);
    let format = format.unwrap_or_else(|| {
        wrong(5, "format", "an output format");
        farm_core::render::ImageFormat::Png8
    });
    let bundle = blob(6).and_then(|bytes| parse_hash(&bytes).ok()).unwrap_or_else(|| {
        wrong(6, "bundle", "a 32-byte hash");
        [0; 32]
    });
    let state = text(7).and_then(|name| parse_state(&name).ok()).unwrap_or_else(|| {
        wrong(7, "state", "a job state");
        JobState::Failed
    });
    let error = text(8);
    let renderer = text(9).unwrap_or_else(|| {
        wrong(9, "renderer", "text");
        String::new()
    });
    let submitter = text(10).unwrap_or_else(|| {
        wrong(10, "submitter", "text");
        String::new()
    });
    // Anything but 0 pauses: a damaged flag holds the job back rather than running it unasked.
    let paused = integer(11) != Some(0);
    let record = JobRecord {
        id,
        submitter,
        paused,
        label,
        priority,
        settings: Bytes::from(settings),
        tile_size,
        format,
        bundle,
        state,
        error,
        renderer,
    };
    if problems.is_empty() {
        return Ok(record);
    }
    let reason = format!("its stored row is damaged: {}", problems.join("; "));
    tracing::error!(job = id, %reason, "a stored job is marked failed");
    Ok(JobRecord { state: JobState::Failed, error: Some(reason), ..record })
}

/// A stored value as an error message shows it: short, whatever it holds.
fn describe(value: &Value) -> String {
    match value {
        Value::Null => "NULL".into(),
        Value::Integer(value) => value.to_string(),
        Value::Real(value) => value.to_string(),
        Value::Text(text) if text.len() <= 32 => format!("{text:?}"),
        Value::Text(text) => format!("a text of {} bytes", text.len()),
        Value::Blob(bytes) => format!("{} bytes", bytes.len()),
    }
}

/// Deletes a finished job's rows, and its bundle once no other job refers to it.
fn delete_job(transaction: &rusqlite::Transaction<'_>, job: JobId) -> Result<(), StoreError> {
    let rows = [
        "DELETE FROM tiles WHERE job = ?1",
        "DELETE FROM results WHERE job = ?1",
        "DELETE FROM result_hashes WHERE job = ?1",
    ];
    for table in rows {
        transaction.prepare_cached(table)?.execute([job as i64])?;
    }
    let bundle: Option<Vec<u8>> = transaction
        .prepare_cached("DELETE FROM jobs WHERE id = ?1 RETURNING bundle")?
        .query_row([job as i64], |row| row.get(0))
        .optional()?;
    let Some(bundle) = bundle else { return Ok(()) };
    let used: bool = transaction
        .prepare_cached("SELECT EXISTS (SELECT 1 FROM jobs WHERE bundle = ?1)")?
        .query_row([&bundle], |row| row.get(0))?;
    if !used {
        transaction.prepare_cached("DELETE FROM bundle_files WHERE hash = ?1")?.execute([&bundle])?;
        transaction.prepare_cached("DELETE FROM bundles WHERE hash = ?1")?.execute([&bundle])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use bytes::Bytes;
    use farm_core::render::ImageFormat;
    use farm_core::scene::SceneBundle;

    use super::SqliteStore;
    use crate::cost::Reported;
    use crate::ids::JobState;
    use crate::store::{Change, JobRecord, JobStore, NullStore, TileRecord};

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("farm-store-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn jobs_tiles_bundles_and_results_come_back_after_reopening() {
        let dir = temp_dir("roundtrip");
        let files = [("scene.toml".to_owned(), b"x = 1".to_vec()), ("empty.obj".to_owned(), Vec::new())];
        let bundle = SceneBundle::from_memory("scene.toml", files).unwrap_or_else(|error| panic!("{error}"));
        let hash = [7; 32];
        let record = |id, state| JobRecord {
            id,
            submitter: format!("user{id}@host"),
            paused: id == 2,
            label: format!("job {id}"),
            priority: -1,
            settings: Bytes::from_static(b"settings"),
            tile_size: 16,
            format: ImageFormat::Png16,
            bundle: hash,
            state,
            error: None,
            renderer: "0.2.0".to_owned(),
        };
        let cost = |tile| Reported { rays: 99, primary_rays: 9 + u64::from(tile), levels: vec![1, u64::from(tile)] };
        let tile = |tile| TileRecord { tile, cost: cost(tile), samples: Bytes::from(vec![tile as u8; 6]) };
        let totals = Reported { rays: 12_345, primary_rays: 678, levels: vec![9, 0, 0, 0, 0, 1] };
        {
            let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
            let changes = [
                Change::Bundle { hash, bundle: Arc::new(bundle.clone()) },
                Change::Bundle { hash, bundle: Arc::new(bundle.clone()) },
                Change::Job(record(1, JobState::Queued)),
                Change::Job(record(2, JobState::Queued)),
                Change::Tile { job: 1, tile: tile(3) },
                Change::Tile { job: 1, tile: tile(3) },
                Change::Tile { job: 1, tile: tile(5) },
                Change::Tile { job: 2, tile: tile(0) },
                Change::Result { job: 2, file: Bytes::from_static(b"PNG"), totals: totals.clone() },
                Change::Control { job: 1, priority: 7, paused: true },
            ];
            store.apply(&changes.iter().collect::<Vec<_>>()).unwrap_or_else(|error| panic!("{error}"));
        }
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let jobs = store.jobs().unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(jobs.len(), 2);
        assert_eq!(jobs[0].record.format, ImageFormat::Png16);
        assert_eq!(jobs[0].record.renderer, "0.2.0");
        assert_eq!(jobs[0].record.state, JobState::Queued);
        let mut tiles: Vec<(u32, Reported)> = jobs[0].tiles.iter().map(|tile| (tile.tile, tile.cost.clone())).collect();
        tiles.sort_unstable_by_key(|(tile, _)| *tile);
        assert_eq!(tiles, [(3, cost(3)), (5, cost(5))], "a second copy of tile 3 is ignored; the figures come back");
        assert_eq!(jobs[0].totals, Reported::default(), "an unfinished job's totals are its tiles'");
        assert_eq!(jobs[1].record.state, JobState::Done);
        assert!(jobs[1].tiles.is_empty(), "a done job's tiles are replaced by its file");
        assert_eq!(jobs[1].totals, totals, "and its totals are kept with it");
        let controls: Vec<(&str, i32, bool)> =
            jobs.iter().map(|job| (job.record.submitter.as_str(), job.record.priority, job.record.paused)).collect();
        assert_eq!(controls, [("user1@host", 7, true), ("user2@host", -1, true)], "submitters and controls are kept");
        assert_eq!(store.result(2).ok().flatten().as_deref(), Some(&b"PNG"[..]));
        assert_eq!(store.tile(1, 5).ok().flatten(), Some(vec![5; 6]));
        assert_eq!(store.tile(2, 0).ok().flatten(), None);
        let restored = store.bundle(&hash).ok().flatten().unwrap_or_else(|| panic!("the bundle is stored"));
        assert_eq!(restored.files, bundle.files);
        assert!(store.bundle(&[0; 32]).ok().flatten().is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_deleted_job_takes_its_rows_and_its_last_bundle_and_frees_their_pages() {
        let dir = temp_dir("delete");
        let bytes: Vec<u8> = (0..4 << 20).map(|index: u32| (index.wrapping_mul(2_654_435_761) >> 24) as u8).collect();
        let files = [("scene.toml".to_owned(), b"x = 1".to_vec()), ("big.obj".to_owned(), bytes)];
        let bundle = Arc::new(SceneBundle::from_memory("scene.toml", files).unwrap_or_else(|error| panic!("{error}")));
        let record = |id| JobRecord {
            id,
            submitter: String::new(),
            paused: false,
            label: format!("job {id}"),
            priority: 0,
            settings: Bytes::from_static(b"settings"),
            tile_size: 16,
            format: ImageFormat::Png8,
            bundle: [3; 32],
            state: JobState::Queued,
            error: None,
            renderer: "0.2.0".to_owned(),
        };
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let empty = store.data_bytes().unwrap_or_else(|error| panic!("{error}"));
        let changes = [
            Change::Bundle { hash: [3; 32], bundle },
            Change::Job(record(1)),
            Change::Job(record(2)),
            Change::Result { job: 1, file: Bytes::from_static(b"PNG"), totals: Reported::default() },
        ];
        store.apply(&changes.iter().collect::<Vec<_>>()).unwrap_or_else(|error| panic!("{error}"));
        let full = store.data_bytes().unwrap_or_else(|error| panic!("{error}"));
        assert!(full > empty + (4 << 20), "{empty} bytes empty, {full} with the bundle");
        let apply = |change: Change| store.apply(&[&change]).unwrap_or_else(|error| panic!("{error}"));
        apply(Change::Delete { job: 1 });
        assert!(store.result(1).ok().flatten().is_none(), "the image file is gone");
        assert!(store.bundle(&[3; 32]).ok().flatten().is_some(), "job 2 still needs the bundle");
        apply(Change::Delete { job: 2 });
        assert!(store.bundle(&[3; 32]).ok().flatten().is_none(), "the last job took its bundle with it");
        assert!(store.jobs().unwrap_or_default().is_empty());
        let after = store.data_bytes().unwrap_or_else(|error| panic!("{error}"));
        assert!(after < empty + (64 << 10), "{after} bytes used after the deletes, {empty} empty");
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_instance_id_is_kept_by_the_database_and_new_for_a_new_one() {
        let (dir, other) = (temp_dir("instance"), temp_dir("instance-other"));
        let first = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}")).instance();
        let again = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}")).instance();
        let fresh = SqliteStore::open(&other).unwrap_or_else(|error| panic!("{error}")).instance();
        assert_ne!(first, 0, "0 names no instance on the wire");
        assert_eq!(first, again, "a restarted coordinator keeps its jobs' instance");
        assert_ne!(first, fresh, "another database is another instance");
        assert_ne!(NullStore::new().instance(), NullStore::new().instance(), "each run without a store is new");
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&other);
    }

    /// A store directory `name` whose database has an earlier layout: the jobs table's columns end with
    /// `last_columns`, and `rows` fills it and sets the layout's version.
    fn old_store(name: &str, last_columns: &str, rows: &str) -> std::path::PathBuf {
        let dir = temp_dir(name);
        std::fs::create_dir_all(&dir).unwrap_or_else(|error| panic!("{error}"));
        let old = rusqlite::Connection::open(dir.join(super::DATABASE_FILE)).unwrap_or_else(|error| panic!("{error}"));
        old.execute_batch(&format!(
            "CREATE TABLE jobs (id INTEGER PRIMARY KEY, label TEXT NOT NULL, priority INTEGER NOT NULL, \
             settings BLOB NOT NULL, tile_size INTEGER NOT NULL, format INTEGER NOT NULL, bundle BLOB NOT NULL, \
             {last_columns}); \
             CREATE TABLE tiles (job INTEGER NOT NULL, tile INTEGER NOT NULL, rays INTEGER NOT NULL, \
             samples BLOB NOT NULL, PRIMARY KEY (job, tile)); {rows}"
        ))
        .unwrap_or_else(|error| panic!("{error}"));
        dir
    }

    #[test]
    fn a_store_of_the_previous_layout_is_migrated_and_its_jobs_have_no_renderer() {
        let dir = old_store(
            "migrate",
            "state TEXT NOT NULL, error TEXT",
            "INSERT INTO jobs VALUES (1, 'old', 0, x'00', 16, 0, zeroblob(32), 'running', NULL); \
             PRAGMA user_version = 1;",
        );
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let jobs = store.jobs().unwrap_or_else(|error| panic!("{error}"));
        assert_eq!((jobs.len(), jobs[0].record.renderer.as_str()), (1, ""), "stored before renderers were recorded");
        drop(store);
        assert!(SqliteStore::open(&dir).is_ok(), "and opens again at the new layout");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_store_of_layout_2_is_migrated_and_its_jobs_have_no_submitter_and_run() {
        let dir = old_store(
            "migrate-2",
            "state TEXT NOT NULL, error TEXT, renderer TEXT NOT NULL DEFAULT ''",
            "INSERT INTO jobs VALUES (1, 'old', 3, x'00', 16, 0, zeroblob(32), 'running', NULL, 'r1'); \
             PRAGMA user_version = 2;",
        );
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let jobs = store.jobs().unwrap_or_else(|error| panic!("{error}"));
        let record = &jobs[0].record;
        assert_eq!(
            (jobs.len(), record.label.as_str(), record.priority, record.renderer.as_str()),
            (1, "old", 3, "r1"),
            "the old job is read as it was"
        );
        assert_eq!((record.submitter.as_str(), record.paused), ("", false), "stored before submitters and pauses");
        drop(store);
        assert!(SqliteStore::open(&dir).is_ok(), "and opens again at the new layout");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_store_of_layout_3_is_migrated_and_its_tiles_and_done_jobs_count_no_primary_rays_or_levels() {
        let dir = old_store(
            "migrate-3",
            "state TEXT NOT NULL, error TEXT, renderer TEXT NOT NULL DEFAULT '', \
             submitter TEXT NOT NULL DEFAULT '', paused INTEGER NOT NULL DEFAULT 0",
            "INSERT INTO jobs VALUES (1, 'running', 0, x'00', 16, 0, zeroblob(32), 'running', NULL, 'r', 'me', 1); \
             INSERT INTO jobs VALUES (2, 'done', 0, x'00', 16, 0, zeroblob(32), 'done', NULL, 'r', 'me', 0); \
             INSERT INTO tiles VALUES (1, 4, 77, x'010203'); \
             CREATE TABLE results (job INTEGER PRIMARY KEY, file BLOB NOT NULL); \
             PRAGMA user_version = 3;",
        );
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let jobs = store.jobs().unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(jobs.len(), 2);
        let (record, tiles) = (&jobs[0].record, &jobs[0].tiles);
        assert_eq!((record.submitter.as_str(), record.paused), ("me", true), "the old job is read as it was");
        assert_eq!(tiles.len(), 1);
        assert_eq!(tiles[0].cost, Reported { rays: 77, primary_rays: 0, levels: Vec::new() }, "a grid tile's figures");
        assert_eq!(&tiles[0].samples[..], [1, 2, 3]);
        assert_eq!(jobs[1].totals, Reported::default(), "a job done before totals were kept has none");
        // The new columns take new rows.
        let totals = Reported { rays: 5, primary_rays: 4, levels: vec![4] };
        let tile = TileRecord { tile: 6, cost: totals.clone(), samples: Bytes::from_static(b"abc") };
        let changes =
            [Change::Tile { job: 1, tile }, Change::Result { job: 2, file: Bytes::new(), totals: totals.clone() }];
        store.apply(&changes.iter().collect::<Vec<_>>()).unwrap_or_else(|error| panic!("{error}"));
        drop(store);
        let store =
            SqliteStore::open(&dir).unwrap_or_else(|error| panic!("and opens again at the new layout: {error}"));
        let jobs = store.jobs().unwrap_or_else(|error| panic!("{error}"));
        assert!(jobs[0].tiles.iter().any(|tile| tile.tile == 6 && tile.cost == totals), "{:?}", jobs[0].tiles);
        assert_eq!(jobs[1].totals, totals);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_damaged_level_column_renders_its_tile_again_and_zeroes_a_done_jobs_totals() {
        let dir = temp_dir("damaged-levels");
        let record = |id, state| JobRecord {
            id,
            submitter: String::new(),
            paused: false,
            label: String::new(),
            priority: 0,
            settings: Bytes::from_static(b"settings"),
            tile_size: 16,
            format: ImageFormat::Png8,
            bundle: [1; 32],
            state,
            error: None,
            renderer: "r".to_owned(),
        };
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let cost = Reported { rays: 3, primary_rays: 2, levels: vec![1] };
        let tile = |tile| TileRecord { tile, cost: cost.clone(), samples: Bytes::from_static(b"abc") };
        let changes = [
            Change::Job(record(1, JobState::Running)),
            Change::Job(record(2, JobState::Queued)),
            Change::Tile { job: 1, tile: tile(0) },
            Change::Tile { job: 1, tile: tile(1) },
            Change::Result { job: 2, file: Bytes::new(), totals: cost.clone() },
        ];
        store.apply(&changes.iter().collect::<Vec<_>>()).unwrap_or_else(|error| panic!("{error}"));
        drop(store);
        let raw = rusqlite::Connection::open(dir.join(super::DATABASE_FILE)).unwrap_or_else(|error| panic!("{error}"));
        raw.execute_batch("UPDATE tiles SET levels = x'0102' WHERE tile = 1; UPDATE jobs SET levels = 7 WHERE id = 2;")
            .unwrap_or_else(|error| panic!("{error}"));
        drop(raw);
        let store = SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
        let jobs = store.jobs().unwrap_or_else(|error| panic!("{error}"));
        let tiles: Vec<u32> = jobs[0].tiles.iter().map(|tile| tile.tile).collect();
        assert_eq!(tiles, [0], "the damaged tile is left out, so it is rendered again");
        assert_eq!(jobs[1].totals, Reported::default(), "damaged totals read as none; the job stays done");
        assert_eq!(jobs[1].record.state, JobState::Done);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
