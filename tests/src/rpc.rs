//! Reading a live coordinator over gRPC, as any client could, waiting for conditions, and checking refusals.

use std::future::Future;
use std::time::{Duration, Instant};

use farm_proto::dial::Dial;
use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::{ListJobsRequest, ListJobsResponse};
use tonic::{Code, Status};

/// Runs a future to completion on a fresh single-threaded runtime.
pub fn block_on<T>(future: impl Future<Output = T>) -> T {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap_or_else(|error| panic!("starting a runtime: {error}"));
    runtime.block_on(future)
}

/// The coordinator's jobs, workers and counters.
pub fn list(url: &str) -> ListJobsResponse {
    list_with(&Dial::plain(url))
}

/// The jobs (every page), workers and counters of a coordinator that may want a token or TLS.
pub fn list_with(dial: &Dial) -> ListJobsResponse {
    block_on(async {
        let url = &dial.url;
        let channel = dial.connect().await.unwrap_or_else(|error| panic!("connecting to {url}: {error}"));
        let mut client = FarmClient::new(channel);
        let mut jobs = Vec::new();
        let mut after_job_id = 0;
        loop {
            let mut page = client
                .list_jobs(ListJobsRequest { after_job_id, max_jobs: 0 })
                .await
                .unwrap_or_else(|status| panic!("listing jobs: {status}"))
                .into_inner();
            jobs.append(&mut page.jobs);
            if page.next_after_job_id <= after_job_id {
                page.jobs = jobs;
                return page;
            }
            after_job_id = page.next_after_job_id;
        }
    })
}

/// Polls the coordinator's listing every 20 ms until `condition` holds; panics with `what` after `timeout`.
pub fn wait_for(
    url: &str,
    what: &str,
    timeout: Duration,
    condition: impl Fn(&ListJobsResponse) -> bool,
) -> ListJobsResponse {
    wait_for_with(&Dial::plain(url), what, timeout, condition)
}

/// [`wait_for`] on a coordinator that may want a token or TLS.
pub fn wait_for_with(
    dial: &Dial,
    what: &str,
    timeout: Duration,
    condition: impl Fn(&ListJobsResponse) -> bool,
) -> ListJobsResponse {
    let deadline = Instant::now() + timeout;
    loop {
        let listing = list_with(dial);
        if condition(&listing) {
            return listing;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}; last listing: {listing:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A connected channel to `url`, for any generated client.
pub async fn channel(url: &str) -> tonic::transport::Channel {
    let endpoint = tonic::transport::Endpoint::from_shared(url.to_owned())
        .unwrap_or_else(|error| panic!("{url} is not a URL: {error}"));
    endpoint.connect().await.unwrap_or_else(|error| panic!("connecting to {url}: {error}"))
}

/// Asserts that `result` failed with `code` and a message containing every one of `mentions`; the message.
#[track_caller]
pub fn assert_status<T: std::fmt::Debug>(result: Result<T, Status>, code: Code, mentions: &[&str]) -> String {
    let status = match result {
        Ok(value) => panic!("expected {code:?} mentioning {mentions:?}, got {value:?}"),
        Err(status) => status,
    };
    assert_eq!(status.code(), code, "{}", status.message());
    for mention in mentions {
        assert!(status.message().contains(mention), "{:?} should mention {mention:?}", status.message());
    }
    status.message().to_owned()
}
