//! How the farm commands show what a job's status says about its sampling and its time left, so `farm submit`,
//! `farm watch` and `farm jobs` say it alike and in `farm render`'s words: `spp 16`, or
//! `adaptive (threshold 0.1, max level 4)` and where its rays went, `2.41 rays a pixel; levels 0: 91.2%, ...`.

use farm_core::render::LevelHistogram;
use farm_proto::pb::{JobStatus, Sampling};

/// Whether the job samples adaptively.
pub fn is_adaptive(status: &JobStatus) -> bool {
    status.sampling() == Sampling::Adaptive
}

/// The sampling as `farm render` names it: `spp 16`, or adaptive with its knobs (a coordinator older than the
/// label sent only `spp`).
pub fn sampling(status: &JobStatus) -> String {
    if status.sampling_label.is_empty() {
        format!("spp {}", status.spp)
    } else {
        status.sampling_label.clone()
    }
}

/// With adaptive sampling and some pixels done, the primary rays a pixel so far.
pub fn rays_per_pixel(status: &JobStatus) -> Option<f64> {
    (is_adaptive(status) && status.pixels_done > 0).then(|| status.primary_rays as f64 / status.pixels_done as f64)
}

/// With adaptive sampling and some pixels done, where the rays went: `2.41 rays a pixel; levels 0: 91.2%, 1: 3.0%`.
pub fn rays_spent(status: &JobStatus) -> Option<String> {
    rays_per_pixel(status).map(|per_pixel| LevelHistogram::from_counts(&status.levels).summary(per_pixel))
}

/// The sampling, and for an adaptive job where its rays went: `adaptive (...): 2.41 rays a pixel; levels ...`.
pub fn sampling_and_rays(status: &JobStatus) -> String {
    match rays_spent(status) {
        Some(spent) => format!("{}: {spent}", sampling(status)),
        None => sampling(status),
    }
}

/// The coordinator's estimate of the time left, `about 1 min 5 s left`; `None` while it has none.
pub fn time_left(status: &JobStatus) -> Option<String> {
    (status.eta_s.is_finite() && status.eta_s > 0.0).then(|| format!("about {} left", duration(status.eta_s)))
}

/// Seconds as people read them: `42 s`, `3 min 5 s`, `2 h 10 min`.
fn duration(seconds: f64) -> String {
    let whole = seconds.ceil().min(u64::MAX as f64) as u64;
    match whole {
        0..60 => format!("{whole} s"),
        60..3600 => format!("{} min {} s", whole / 60, whole % 60),
        _ => format!("{} h {} min", whole / 3600, whole % 3600 / 60),
    }
}

#[cfg(test)]
mod tests {
    use farm_proto::pb::{JobStatus, Sampling};

    use super::{duration, rays_spent, sampling, sampling_and_rays, time_left};

    #[test]
    fn a_grid_job_shows_its_spp_and_an_adaptive_one_its_knobs_and_rays() {
        let grid = JobStatus { spp: 16, sampling_label: "spp 16".into(), pixels_done: 10, ..JobStatus::default() };
        assert_eq!((sampling(&grid), rays_spent(&grid)), ("spp 16".to_owned(), None));
        let older = JobStatus { spp: 4, ..JobStatus::default() };
        assert_eq!(sampling(&older), "spp 4", "a coordinator without the label");
        let mut adaptive = JobStatus {
            sampling: Sampling::Adaptive.into(),
            sampling_label: "adaptive (threshold 0.1, max level 4)".into(),
            ..JobStatus::default()
        };
        assert_eq!(sampling_and_rays(&adaptive), "adaptive (threshold 0.1, max level 4)", "nothing done yet");
        (adaptive.primary_rays, adaptive.pixels_done, adaptive.levels) = (241, 100, vec![90, 0, 10]);
        assert_eq!(
            sampling_and_rays(&adaptive),
            "adaptive (threshold 0.1, max level 4): 2.41 rays a pixel; levels 0: 90.0%, 1: 0.0%, 2: 10.0%"
        );
    }

    #[test]
    fn the_time_left_is_shown_only_when_the_coordinator_has_one() {
        let left = |eta_s| time_left(&JobStatus { eta_s, ..JobStatus::default() });
        assert_eq!(left(0.0), None);
        assert_eq!(left(f64::NAN), None);
        assert_eq!(left(41.2).as_deref(), Some("about 42 s left"));
        assert_eq!((duration(185.0), duration(7800.0)), ("3 min 5 s".to_owned(), "2 h 10 min".to_owned()));
    }
}
