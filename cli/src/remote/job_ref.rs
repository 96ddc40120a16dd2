//! [`JobRef`]: how a client names a job, `ID@INSTANCE` (`7@3f09c2a1d4e5b678`), or a bare `ID`.
//!
//! Job ids are unique only within one coordinator instance: a coordinator restarted without `--data-dir` counts
//! from 1 again. The instance part makes a reference name one job for good; every call about the job sends it,
//! and a coordinator of another instance refuses (NOT_FOUND, saying the job is gone) instead of answering about
//! someone else's job. A bare id, as typed from `farm jobs`, names the job of whichever instance answers.

use std::fmt;
use std::str::FromStr;

/// A job, as a client names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JobRef {
    /// The job's id within its coordinator instance.
    pub id: u64,
    /// The coordinator instance the id belongs to; 0 for a bare id, which the coordinator does not check.
    pub instance: u64,
}

impl JobRef {
    /// A job of a known instance (from a submission's answer).
    pub fn new(id: u64, instance: u64) -> JobRef {
        JobRef { id, instance }
    }
}

impl fmt::Display for JobRef {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.instance {
            0 => write!(formatter, "{}", self.id),
            instance => write!(formatter, "{}@{instance:016x}", self.id),
        }
    }
}

impl FromStr for JobRef {
    type Err = String;

    fn from_str(text: &str) -> Result<JobRef, String> {
        let (id, instance) = match text.split_once('@') {
            Some((id, instance)) => (id, Some(instance)),
            None => (text, None),
        };
        let id = id
            .parse()
            .map_err(|_| format!("{text:?} is not a job: expected ID or ID@INSTANCE, e.g. 7@3f09c2a1d4e5b678"))?;
        let instance = match instance {
            None => 0,
            Some(hex) => match u64::from_str_radix(hex, 16) {
                Ok(instance) if instance != 0 && hex.len() <= 16 => instance,
                _ => {
                    return Err(format!(
                        "{text:?}: the part after @ must be the coordinator instance, 1 to 16 hex digits"
                    ))
                }
            },
        };
        Ok(JobRef { id, instance })
    }
}

#[cfg(test)]
mod tests {
    use super::JobRef;

    #[test]
    fn a_reference_prints_as_it_parses() {
        let job = JobRef::new(7, 0x3f09_c2a1_d4e5_b678);
        assert_eq!(job.to_string(), "7@3f09c2a1d4e5b678");
        assert_eq!("7@3f09c2a1d4e5b678".parse::<JobRef>(), Ok(job));
        assert_eq!("12".parse::<JobRef>(), Ok(JobRef::new(12, 0)));
        assert_eq!(JobRef::new(12, 0).to_string(), "12");
        for bad in ["", "x", "7@", "7@0", "7@xyz", "7@12345678901234567", "-1", "7@3f@1"] {
            assert!(bad.parse::<JobRef>().is_err(), "{bad:?} is refused");
        }
    }
}
