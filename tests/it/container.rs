//! The container's side of the service, through the real executable and the committed
//! files: `quadsim healthcheck` against a live `serve` and a `worker`'s health file (the
//! image's HEALTHCHECK and the Kubernetes probes), and the Dockerfile and `.dockerignore`
//! held to what the README says of them (the compose file is checked in `.ci/run`, against
//! the compose specification's schema, by tests/python/compose_check.py).

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use crate::support::{Proc, pg_schema_url, scratch};

fn healthcheck(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_quadsim"))
        .arg("healthcheck")
        .args(args)
        .env_remove("QUADSIM_HEALTH_FILE")
        .env_remove("QUADSIM_ADDR")
        .output()
        .unwrap()
}

fn repo_file(name: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(name)).unwrap()
}

/// A `serve` that is ready passes (exit 0, the readiness answer on stdout), on `/readyz`
/// and `/healthz`; the same address with nothing listening fails with exit 1.
#[test]
fn healthcheck_passes_on_a_ready_server_and_fails_once_it_is_gone() {
    let dir = scratch("healthcheck-serve");
    let mut server = Proc::spawn(
        &[
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--data-dir",
            dir.to_str().unwrap(),
            "--workers",
            "1",
        ],
        "quadsim listening",
    );
    let addr = server.base().trim_start_matches("http://").to_string();
    for path in ["/readyz", "/healthz"] {
        let out = healthcheck(&["--addr", &addr, "--path", path]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{path}: {out:?}");
        assert!(stdout.contains("200"), "{stdout}");
    }
    // Port 0 of every interface is asked on loopback, as the image's 0.0.0.0 is.
    let port = addr.rsplit(':').next().unwrap();
    let any = format!("0.0.0.0:{port}");
    assert!(healthcheck(&["--addr", &any]).status.success());
    server.kill9();
    let out = healthcheck(&["--addr", &addr, "--timeout-s", "1"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot connect"));
    // A bad argument is a usage error, not an unhealthy process.
    assert_eq!(
        healthcheck(&["--addr", &addr, "--timeout-s", "0"])
            .status
            .code(),
        Some(2)
    );
}

/// A worker on PostgreSQL writes its health file within one refresh; `quadsim healthcheck`
/// reads it through `QUADSIM_HEALTH_FILE` (as the image does) and passes; once the worker
/// is killed the file goes stale and the check fails.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_workers_health_file_is_fresh_while_it_lives_and_stale_after() {
    let Some(url) = pg_schema_url("healthcheck_worker").await else {
        return;
    };
    let dir = scratch("healthcheck-worker");
    let file = dir.join("health");
    let mut worker = Proc::spawn(
        &[
            "worker",
            "--database-url",
            &url,
            "--workers",
            "1",
            "--health-file",
            file.to_str().unwrap(),
        ],
        "quadsim worker running",
    );
    let started = Instant::now();
    while !file.exists() {
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "no health file after 10 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let check = |max_age: &str| {
        Command::new(env!("CARGO_BIN_EXE_quadsim"))
            .args(["healthcheck", "--max-age-s", max_age])
            .env("QUADSIM_HEALTH_FILE", &file)
            .output()
            .unwrap()
    };
    let out = check("30");
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("refreshed"));
    // Refreshed: the stamp changes within two refresh periods.
    let first = std::fs::read_to_string(&file).unwrap();
    let deadline = Instant::now() + quadsim::server::HEALTH_EVERY * 2 + Duration::from_secs(1);
    while std::fs::read_to_string(&file).unwrap() == first {
        assert!(
            Instant::now() < deadline,
            "the health file is not refreshed"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    worker.kill9();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let out = check("1");
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("last refreshed"));
}

/// The image probes itself with `quadsim healthcheck` (no curl in it), builds with the
/// toolchain its base has (no rustup fetch of the file's components), and labels itself.
#[test]
fn the_dockerfile_probes_with_the_binary_and_fetches_no_toolchain() {
    let dockerfile = repo_file("Dockerfile");
    let healthcheck = dockerfile
        .lines()
        .skip_while(|l| !l.starts_with("HEALTHCHECK"))
        .take(2)
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        healthcheck.contains(r#"CMD ["quadsim", "healthcheck"]"#),
        "{healthcheck}"
    );
    let instructions: Vec<&str> = dockerfile
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .collect();
    assert!(
        !instructions.iter().any(|l| l.contains("curl")),
        "curl is back in the image"
    );
    assert!(dockerfile.contains("ENV RUSTUP_TOOLCHAIN="));
    let toolchain = repo_file("rust-toolchain.toml");
    let channel = toolchain
        .lines()
        .find_map(|l| l.strip_prefix("channel = "))
        .unwrap()
        .trim_matches('"');
    let minor = channel.rsplit_once('.').map_or(channel, |(m, _)| m);
    assert!(
        dockerfile.contains(&format!("ARG RUST_IMAGE=rust:{minor}-")),
        "the build stage's Rust is not rust-toolchain.toml's {channel}"
    );
    let version = repo_file("Cargo.toml")
        .lines()
        .find_map(|l| l.strip_prefix("version = "))
        .unwrap()
        .trim_matches('"')
        .to_string();
    assert!(
        dockerfile.contains(&format!("ARG VERSION={version}")),
        "the image's version label is not Cargo.toml's {version}"
    );
    assert!(dockerfile.contains(&format!("ENV RUSTUP_TOOLCHAIN={channel}")));
    for label in ["source", "version", "revision", "licenses"] {
        assert!(
            dockerfile.contains(&format!("org.opencontainers.image.{label}=")),
            "no OCI label {label}"
        );
    }
}

/// `.dockerignore` leaves out everything `.gitignore` does (the build context is what a
/// clone has), and the VCS directory.
#[test]
fn the_dockerignore_covers_the_gitignore() {
    let ignore = repo_file(".dockerignore");
    let docker: Vec<&str> = ignore
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect();
    let git = repo_file(".gitignore");
    for pattern in git
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
    {
        // Git's leading slash anchors to the root, which is how Docker reads every pattern.
        let want = pattern.trim_start_matches('/');
        assert!(
            docker.contains(&want),
            ".dockerignore lacks {want:?} (from .gitignore's {pattern:?})"
        );
    }
    assert!(docker.contains(&".git"));
}
