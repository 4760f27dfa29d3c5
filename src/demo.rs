//! `quadsim demo`: starts the service (as `quadsim serve`, on the embedded store by
//! default) and walks through a client session against it over the socket: fetch a shipped
//! scenario, submit it and wait, print the job and its summary, fetch the Parquet result
//! and the HTML report; each step is shown as the `curl` command that does the same. Then
//! it keeps serving until SIGINT/SIGTERM, so the session can go on by hand.
//!
//! The client is a few lines of HTTP/1.0 over a TCP stream (the service's own dependencies
//! hold no HTTP client): one request per connection, the body read to the end.

use std::io::Write;
use std::net::SocketAddr;

use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::server::{ServeArgs, ServeError, shutdown_signal, start};

/// The scenario the demo submits: the report's first experiment (50 s, converges to 2e-9 m).
pub const DEMO_SCENARIO: &str = "report-1-hierarchical-low-gains";

struct Reply {
    status: u16,
    body: Vec<u8>,
}

async fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> std::io::Result<Reply> {
    let mut stream = tokio::net::TcpStream::connect(addr).await?;
    let mut head = format!(
        "{method} {path} HTTP/1.0\r\nHost: {addr}\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes()).await?;
    stream.write_all(body).await?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).await?;
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("malformed HTTP response"))?;
    let status = std::str::from_utf8(&raw[..split])
        .ok()
        .and_then(|h| h.split_whitespace().nth(1))
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| std::io::Error::other("malformed status line"))?;
    Ok(Reply {
        status,
        body: raw[split + 4..].to_vec(),
    })
}

fn say(text: &str) {
    // The demo's output is its purpose; a closed stdout only silences it.
    let _ = writeln!(std::io::stdout().lock(), "{text}");
}

fn json(r: &Reply) -> Value {
    serde_json::from_slice(&r.body).unwrap_or(Value::Null)
}

/// Runs the demo; returns when a signal stops the server.
pub async fn demo(args: ServeArgs) -> Result<(), ServeError> {
    crate::telemetry::init_tracing(args.backend.log_format == crate::server::LogFormat::Json);
    let running = start(&args).await?;
    let addr = running.addr;
    let base = format!("http://{addr}");
    let store = if args.backend.database_url.is_some() {
        "PostgreSQL".to_string()
    } else {
        format!("the embedded store in {}", args.backend.data_dir.display())
    };
    say(&format!("quadsim demo: serving on {base} ({store})\n"));
    let session = async {
        let io = |e: std::io::Error| ServeError::Io(e);
        say(&format!(
            "$ curl -s {base}/v1/scenarios/{DEMO_SCENARIO} > scenario.json"
        ));
        let scenario = http(
            addr,
            "GET",
            &format!("/v1/scenarios/{DEMO_SCENARIO}"),
            &[],
            b"",
        )
        .await
        .map_err(io)?;
        say(&format!(
            "  {} · {} bytes of scenario JSON\n",
            scenario.status,
            scenario.body.len()
        ));
        say(&format!(
            "$ curl -s -X POST {base}/v1/jobs -H 'content-type: application/json' -H 'prefer: wait=30' --data-binary @scenario.json"
        ));
        let mut job = json(
            &http(
                addr,
                "POST",
                "/v1/jobs",
                &[("Content-Type", "application/json"), ("Prefer", "wait=30")],
                &scenario.body,
            )
            .await
            .map_err(io)?,
        );
        let id = job["id"].as_str().unwrap_or_default().to_string();
        while matches!(job["state"].as_str(), Some("queued" | "running")) {
            job = json(
                &http(addr, "GET", &format!("/v1/jobs/{id}?wait=30"), &[], b"")
                    .await
                    .map_err(io)?,
            );
        }
        say(&format!(
            "  job {id}: {}, outcome {}; its summary:",
            job["state"].as_str().unwrap_or("?"),
            job["outcome"].as_str().unwrap_or("?")
        ));
        say(&serde_json::to_string_pretty(&job["summary"]).unwrap_or_default());
        say(&format!(
            "\n$ curl -s -o result.parquet '{base}/v1/jobs/{id}/result?format=parquet'"
        ));
        let parquet = http(
            addr,
            "GET",
            &format!("/v1/jobs/{id}/result?format=parquet"),
            &[],
            b"",
        )
        .await
        .map_err(io)?;
        say(&format!(
            "  {} · {} bytes of Parquet, one row per sample (pandas.read_parquet, polars, pyarrow)\n",
            parquet.status,
            parquet.body.len()
        ));
        say(&format!(
            "$ curl -s -o report.html {base}/v1/jobs/{id}/report"
        ));
        let page = http(addr, "GET", &format!("/v1/jobs/{id}/report"), &[], b"")
            .await
            .map_err(io)?;
        say(&format!(
            "  {} · an HTML page of {} KB: metrics and every figure; one figure alone: {base}/v1/jobs/{id}/plots/trajectory_top.svg\n",
            page.status,
            page.body.len() / 1000
        ));
        say(
            "The server keeps running: go on with curl, or `python tests/python/scientist.py URL`. Ctrl-C stops it.",
        );
        Ok::<(), ServeError>(())
    };
    tokio::select! {
        r = session => {
            if let Err(e) = r {
                tracing::error!(error = %e, "the demo session failed");
            }
            shutdown_signal().await;
        }
        _ = shutdown_signal() => {}
    }
    running.stop().await;
    Ok(())
}
