//! [`Process`]: a child process a test started, which never outlives the test.
//!
//! Dropping it sends SIGCONT (a stopped process cannot die of SIGKILL until it runs again on some systems, and
//! a test that stopped one may have failed before resuming it), then SIGKILL, then reaps it. If the test is
//! failing, the end of the process's log is printed, which is usually the explanation.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A started process and where its stderr goes.
#[derive(Debug)]
pub struct Process {
    /// What the test calls it, for messages.
    name: String,
    /// The child.
    child: Child,
    /// Its stderr, a file in the test's directory.
    log: PathBuf,
}

impl Process {
    /// Starts `command` with stderr to `log` (and stdout to `log.stdout` unless the command set it).
    pub fn spawn(name: &str, mut command: Command, log: &Path) -> Process {
        let stderr = File::create(log).unwrap_or_else(|error| panic!("creating {}: {error}", log.display()));
        command.stderr(Stdio::from(stderr)).stdin(Stdio::null());
        let child = command.spawn().unwrap_or_else(|error| panic!("starting {name}: {error}"));
        Process { name: name.to_owned(), child, log: log.to_path_buf() }
    }

    /// The child, e.g. to read its stdout.
    pub fn child_mut(&mut self) -> &mut Child {
        &mut self.child
    }

    /// Its process id.
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends a signal.
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own child's pid, which stays reserved for us until we reap it.
        let result = unsafe { libc::kill(self.pid(), signal) };
        assert_eq!(result, 0, "sending signal {signal} to {}", self.name);
    }

    /// SIGKILL, and waits for it to be gone.
    pub fn kill(&mut self) {
        self.signal(libc::SIGKILL);
        let _ = self.child.wait();
    }

    /// SIGSTOP: the process freezes with its connections open.
    pub fn stop(&self) {
        self.signal(libc::SIGSTOP);
    }

    /// SIGCONT.
    pub fn resume(&self) {
        self.signal(libc::SIGCONT);
    }

    /// Waits up to `timeout` for it to exit by itself.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            match self.child.try_wait() {
                Ok(Some(status)) => return Some(status),
                Ok(None) => std::thread::sleep(Duration::from_millis(20)),
                Err(error) => panic!("waiting for {}: {error}", self.name),
            }
        }
        None
    }

    /// Its log so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            // SAFETY: as in `signal`; errors (the process is gone already) are of no interest here.
            unsafe {
                libc::kill(self.pid(), libc::SIGCONT);
                libc::kill(self.pid(), libc::SIGKILL);
            }
        }
        let _ = self.child.wait();
        if std::thread::panicking() {
            let log = self.log();
            let lines: Vec<&str> = log.lines().collect();
            let tail = lines[lines.len().saturating_sub(30)..].join("\n");
            eprintln!("--- last lines of {}'s log ({}):\n{tail}\n---", self.name, self.log.display());
        }
    }
}
