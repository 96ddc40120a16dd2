//! The `farm` client's farm commands: `submit`, `jobs`, `watch`, `fetch`, `cancel`, `delete`, `priority`, `pause`
//! and `resume`, each a thin layer over
//! the coordinator's `Farm` service.
//!
//! - [`connect`]: dialling the coordinator, and a gRPC status as one line for the user.
//! - [`submit`]: upload a scene bundle, follow the job, write the image; [`upload_root`]: which files may be
//!   uploaded.
//! - [`progress`]: following a job with a progress bar (tiles done, workers active, the coordinator's time
//!   left), or a line every 5 s when stderr is not a terminal.
//! - [`shown`]: a job's sampling, where an adaptive job's rays went, and its time left, in the words every
//!   command uses.
//! - [`fetch`]: downloading a finished job's image file, or with `--partial` a cancelled job's finished tiles.
//! - [`jobs`]: listing (every page), cancelling and deleting jobs.
//! - [`control`]: a running job's priority, pause and resume (what the web monitor's buttons do too).
//! - [`job_ref`]: how a client names a job (`ID@INSTANCE`), so a restarted coordinator cannot answer for another.

pub mod connect;
pub mod control;
pub mod fetch;
pub mod job_ref;
pub mod jobs;
pub mod progress;
pub mod shown;
pub mod submit;
pub mod upload_root;
