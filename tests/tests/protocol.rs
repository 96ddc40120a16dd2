//! The coordinator as any gRPC client sees it (health, reflection, a worker of another version) and the errors
//! a user can cause, each one clear line from `farm` with the right status.

use std::process::Output;

use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::JoinRequest;
use farm_tests::farm::TestFarm;
use farm_tests::rpc::{block_on, channel};
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

/// A failed `farm` run: exit status 1, one line on stderr starting `farm: ` that contains every `mention`.
fn assert_one_clear_error(output: &Output, mentions: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.starts_with("farm: "), "{stderr:?}");
    for mention in mentions {
        assert!(stderr.contains(mention), "{stderr:?} should mention {mention:?}");
    }
    assert!(!stderr.contains("panicked"), "{stderr:?}");
}

#[test]
fn health_and_reflection_answer_standard_clients() {
    let farm = TestFarm::start("health", 10_000);
    block_on(async {
        let mut health = HealthClient::new(channel(&farm.url).await);
        for service in ["", "tilefarm.v1.Farm", "tilefarm.v1.Worker"] {
            let response = health
                .check(HealthCheckRequest { service: service.to_owned() })
                .await
                .unwrap_or_else(|status| panic!("health of {service:?}: {status}"));
            assert_eq!(response.into_inner().status(), ServingStatus::Serving, "{service:?}");
        }
    });
    let expected = ["tilefarm.v1.Farm", "tilefarm.v1.Worker", "grpc.health.v1.Health"];
    for services in [reflection_v1(&farm.url), reflection_v1alpha(&farm.url)] {
        for service in expected {
            assert!(services.iter().any(|name| name == service), "{service} is listed: {services:?}");
        }
    }
}

/// The services server reflection (v1) lists.
fn reflection_v1(url: &str) -> Vec<String> {
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    block_on(async {
        let mut client = ServerReflectionClient::new(channel(url).await);
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut stream = client
            .server_reflection_info(tokio_stream::iter([request]))
            .await
            .unwrap_or_else(|status| panic!("reflection v1: {status}"))
            .into_inner();
        match stream.message().await.unwrap_or_else(|status| panic!("reflection v1: {status}")) {
            Some(response) => match response.message_response {
                Some(MessageResponse::ListServicesResponse(list)) => list.service.into_iter().map(|s| s.name).collect(),
                other => panic!("reflection v1 answered {other:?}"),
            },
            None => panic!("reflection v1 sent nothing"),
        }
    })
}

/// The services server reflection (v1alpha) lists.
fn reflection_v1alpha(url: &str) -> Vec<String> {
    use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
    block_on(async {
        let mut client = ServerReflectionClient::new(channel(url).await);
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut stream = client
            .server_reflection_info(tokio_stream::iter([request]))
            .await
            .unwrap_or_else(|status| panic!("reflection v1alpha: {status}"))
            .into_inner();
        match stream.message().await.unwrap_or_else(|status| panic!("reflection v1alpha: {status}")) {
            Some(response) => match response.message_response {
                Some(MessageResponse::ListServicesResponse(list)) => list.service.into_iter().map(|s| s.name).collect(),
                other => panic!("reflection v1alpha answered {other:?}"),
            },
            None => panic!("reflection v1alpha sent nothing"),
        }
    })
}

#[test]
fn a_worker_of_another_renderer_version_is_refused_with_the_reason() {
    let farm = TestFarm::start("version", 10_000);
    let status = block_on(async {
        let mut client = WorkerClient::connect(farm.url.clone()).await.unwrap_or_else(|error| panic!("{error}"));
        let join = JoinRequest {
            renderer_version: "0.0.0-elsewhere".to_owned(),
            blob_format: farm_proto::blob::BLOB_FORMAT,
            name: "stranger".to_owned(),
            threads: 1,
            ..JoinRequest::default()
        };
        match client.join(join).await {
            Ok(_) => panic!("a worker of another version was accepted"),
            Err(status) => status,
        }
    });
    assert_eq!(status.code(), tonic::Code::FailedPrecondition);
    assert!(status.message().contains("renderer version mismatch"), "{}", status.message());
    assert!(status.message().contains("0.0.0-elsewhere"), "{}", status.message());
    assert!(farm.coordinator_log().contains("worker refused"));
}

#[test]
fn user_errors_are_one_clear_line_with_their_status() {
    let farm = TestFarm::start("user-errors", 10_000);
    assert_one_clear_error(&farm.farm(&["watch", "42"]), &["no job 42", "(not found)"]);
    assert_one_clear_error(&farm.farm(&["cancel", "42"]), &["no job 42", "(not found)"]);
    assert_one_clear_error(&farm.farm(&["fetch", "42", "-o", "x.png"]), &["no job 42", "(not found)"]);
    // Checked by the coordinator, which loads and validates the uploaded scene.
    assert_one_clear_error(
        &farm.farm(&["submit", "--spp", "3", "--detach"]),
        &["spp", "perfect square", "(invalid argument)"],
    );
    assert_one_clear_error(
        &farm.farm(&["submit", "--tile", "4096", "--detach"]),
        &["tile size 4096", "(invalid argument)"],
    );
    let bad_scene = farm.dir.join("bad.toml");
    let bad_text = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 500\n\n[[mesh]]\nobj = \"missing.obj\"\n";
    std::fs::write(&bad_scene, bad_text).unwrap_or_else(|error| panic!("{error}"));
    let bad = bad_scene.display().to_string();
    // The client reads the files it names before uploading: a missing mesh is found on this side.
    assert_one_clear_error(&farm.farm(&["submit", &bad, "--detach"]), &["missing.obj", "not found"]);
    std::fs::write(farm.dir.join("missing.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        .unwrap_or_else(|error| panic!("{error}"));
    assert_one_clear_error(&farm.farm(&["submit", &bad, "--detach"]), &["bad.toml", "fov_y", "(invalid argument)"]);
    assert_one_clear_error(&farm.farm(&["submit", "-o", "x.jpg"]), &["unknown image format"]);
    let unreachable = std::process::Command::new(farm_tests::bins::binary("farm"))
        .args(["jobs", "--coordinator", "http://127.0.0.1:1"])
        .output()
        .unwrap_or_else(|error| panic!("{error}"));
    assert_one_clear_error(&unreachable, &["cannot reach the coordinator at http://127.0.0.1:1"]);
}
