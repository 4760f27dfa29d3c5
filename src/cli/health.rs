//! `quadsim healthcheck`: the container's health probe without curl in the image. For a
//! `serve` process it asks `GET /readyz` over loopback (exit 0 on 200, 1 otherwise); for a
//! `worker` process, which serves no HTTP, it reads the health file the worker refreshes
//! while its threads live and its store takes a write (exit 0 while the file is fresh).
//! One command for both, chosen by `QUADSIM_HEALTH_FILE`, so the Dockerfile's one
//! HEALTHCHECK line serves either role and Kubernetes uses the same command as an exec probe.

use std::io::{Read, Write};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use clap::Args;

use super::error::CliError;

/// `quadsim healthcheck` options.
#[derive(Debug, Args)]
pub struct HealthcheckArgs {
    /// The `serve` address to ask (an unspecified address such as 0.0.0.0 is asked on
    /// loopback): the same variable `serve` listens by.
    #[arg(long, env = "QUADSIM_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// The path asked: `/readyz` (takes work) or `/healthz` (the process answers).
    #[arg(long, default_value = "/readyz")]
    pub path: String,
    /// Connect-and-answer budget, s.
    #[arg(long, default_value_t = 3.0)]
    pub timeout_s: f64,
    /// A worker's health file (`quadsim worker --health-file`): when given, it is read
    /// instead of asking HTTP.
    #[arg(long, env = "QUADSIM_HEALTH_FILE")]
    pub file: Option<PathBuf>,
    /// Oldest health file that still passes, s (the worker refreshes it every
    /// 5 s, so the default tolerates five missed refreshes).
    #[arg(long, default_value_t = 30.0)]
    pub max_age_s: f64,
}

/// Runs the probe: `Ok` is healthy (exit 0), `Failed` unhealthy (exit 1, the reason on
/// stderr), `Usage` a bad argument (exit 2).
pub fn cmd_healthcheck(args: &HealthcheckArgs) -> Result<(), CliError> {
    let budget = |name: &str, s: f64| {
        if s.is_finite() && s > 0.0 && s <= 3600.0 {
            Ok(Duration::from_secs_f64(s))
        } else {
            Err(CliError::Usage(format!(
                "--{name} must be > 0 and at most 3600, got {s}"
            )))
        }
    };
    let max_age = budget("max-age-s", args.max_age_s)?;
    let timeout = budget("timeout-s", args.timeout_s)?;
    let said = match &args.file {
        Some(file) => file_is_fresh(file, max_age, wall_clock()),
        None => {
            if !args.path.starts_with('/') || args.path.contains(char::is_whitespace) {
                return Err(CliError::Usage(format!(
                    "--path must be an absolute path without spaces, got {:?}",
                    args.path
                )));
            }
            ask(loopback(args.addr), &args.path, timeout)
        }
    };
    match said {
        Ok(line) => {
            #[allow(
                clippy::print_stdout,
                reason = "a healthcheck's output is what Docker records"
            )]
            {
                println!("{line}");
            }
            Ok(())
        }
        Err(why) => Err(CliError::Failed(why)),
    }
}

/// Now, from the package's one wall clock.
fn wall_clock() -> SystemTime {
    let ms = u64::try_from(crate::timefmt::now_ms()).unwrap_or(0);
    SystemTime::UNIX_EPOCH + Duration::from_millis(ms)
}

/// The address a probe on this host reaches `addr` by: a server bound to every interface
/// is asked on loopback.
fn loopback(addr: SocketAddr) -> SocketAddr {
    match addr.ip() {
        IpAddr::V4(ip) if ip.is_unspecified() => {
            SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), addr.port())
        }
        IpAddr::V6(ip) if ip.is_unspecified() => {
            SocketAddr::new(IpAddr::V6(Ipv6Addr::LOCALHOST), addr.port())
        }
        _ => addr,
    }
}

/// `GET path` on `addr` over HTTP/1.1 with `Connection: close`: `Ok` with the status line
/// and body on 200, `Err` with what was seen otherwise.
fn ask(addr: SocketAddr, path: &str, timeout: Duration) -> Result<String, String> {
    let mut stream = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|e| format!("{addr}: cannot connect: {e}"))?;
    stream
        .set_read_timeout(Some(timeout))
        .and_then(|()| stream.set_write_timeout(Some(timeout)))
        .map_err(|e| format!("{addr}: {e}"))?;
    write!(
        stream,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nAccept: application/json\r\nConnection: close\r\n\r\n"
    )
    .map_err(|e| format!("{addr}: cannot send: {e}"))?;
    // A readiness answer is a few hundred bytes; more is not read.
    let mut answer = Vec::new();
    (&mut stream)
        .take(64 << 10)
        .read_to_end(&mut answer)
        .map_err(|e| format!("{addr}{path}: no answer within the timeout: {e}"))?;
    let text = String::from_utf8_lossy(&answer);
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status_line = head.lines().next().unwrap_or_default();
    let code = status_line.split_whitespace().nth(1).unwrap_or_default();
    let said = format!("{addr}{path}: {status_line} {}", body.trim());
    if code == "200" { Ok(said) } else { Err(said) }
}

/// Whether the health file at `path` was refreshed within `max_age` of `now`.
fn file_is_fresh(path: &Path, max_age: Duration, now: SystemTime) -> Result<String, String> {
    let modified = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    // A clock stepped back makes the file look newer than now: fresh.
    let age = now.duration_since(modified).unwrap_or_default();
    if age <= max_age {
        Ok(format!(
            "{}: refreshed {:.1} s ago",
            path.display(),
            age.as_secs_f64()
        ))
    } else {
        Err(format!(
            "{}: last refreshed {:.1} s ago (more than {:.1} s): the worker's threads or its store are not answering",
            path.display(),
            age.as_secs_f64(),
            max_age.as_secs_f64()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unspecified_address_is_asked_on_loopback() {
        let any4: SocketAddr = "0.0.0.0:8080".parse().unwrap();
        let any6: SocketAddr = "[::]:9".parse().unwrap();
        let there: SocketAddr = "10.1.2.3:80".parse().unwrap();
        assert_eq!(loopback(any4), "127.0.0.1:8080".parse().unwrap());
        assert_eq!(loopback(any6), "[::1]:9".parse().unwrap());
        assert_eq!(loopback(there), there);
    }

    #[test]
    fn a_health_file_passes_while_fresh_and_fails_when_stale_or_missing() {
        let dir = std::env::temp_dir().join(format!("quadsim-health-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("health");
        assert!(file_is_fresh(&file, Duration::from_secs(30), wall_clock()).is_err());
        std::fs::write(&file, "1").unwrap();
        let now = wall_clock();
        assert!(file_is_fresh(&file, Duration::from_secs(30), now).is_ok());
        let later = now + Duration::from_secs(31);
        let stale = file_is_fresh(&file, Duration::from_secs(30), later).unwrap_err();
        assert!(stale.contains("more than 30.0 s"), "{stale}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_closed_port_is_unhealthy() {
        // Bind then drop: the port was free a moment ago and nothing listens on it now.
        let addr = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let e = ask(addr, "/readyz", Duration::from_secs(1)).unwrap_err();
        assert!(e.contains("cannot connect"), "{e}");
    }
}
