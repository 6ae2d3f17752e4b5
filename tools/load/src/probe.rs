//! The servers' counters at the window's ends: each host's `GET /stats`
//! (summed over a cluster's hosts), or the floor's process read from
//! `/proc`, and the CPU and memory figures between two readings.

use std::time::Duration;

use crate::config::LoadConfig;
use crate::shared::Server;
use crate::stats::ProcessFigures;

/// A process's CPU over the window and its memory at the end.
pub(crate) fn process_figures(
    b: &actors::HostStats,
    a: &actors::HostStats,
    window_s: f64,
) -> Option<ProcessFigures> {
    let (ub, ua) = (b.usage?, a.usage?);
    Some(ProcessFigures {
        pid: a.pid,
        cpu_percent: 100.0 * (ua.cpu_s - ub.cpu_s) / window_s,
        rss_mib: ua.rss_bytes as f64 / (1 << 20) as f64,
        peak_rss_mib: ua.peak_rss_bytes as f64 / (1 << 20) as f64,
    })
}

/// The servers' counters at one moment: each host's, and their sum (CPU
/// time, memory, mixer ticks and overruns added; the worst latency).
pub(crate) struct Probe {
    pub(crate) each: Vec<actors::HostStats>,
    pub(crate) total: actors::HostStats,
}

fn sum_stats(each: &[actors::HostStats]) -> actors::HostStats {
    let mut total = each.first().cloned().unwrap_or_default();
    for s in each.iter().skip(1) {
        total.usage = match (total.usage, s.usage) {
            (Some(t), Some(u)) => Some(actors::Usage {
                cpu_s: t.cpu_s + u.cpu_s,
                rss_bytes: t.rss_bytes + u.rss_bytes,
                peak_rss_bytes: t.peak_rss_bytes + u.peak_rss_bytes,
            }),
            _ => None,
        };
        total.states_relayed += s.states_relayed;
        let (t, v) = (&mut total.voice, &s.voice);
        t.ticks += v.ticks;
        t.overruns += v.overruns;
        t.overrun_kinds += v.overrun_kinds;
        t.frames_in += v.frames_in;
        t.frames_out += v.frames_out;
        t.bus_frames_in += v.bus_frames_in;
        t.bus_frames_out += v.bus_frames_out;
        t.latency_p50_us = t.latency_p50_us.max(v.latency_p50_us);
        t.latency_p99_us = t.latency_p99_us.max(v.latency_p99_us);
        t.encoder_complexity = t.encoder_complexity.min(v.encoder_complexity);
        t.complexity_steps += v.complexity_steps;
    }
    total
}

/// The servers' counters now: each host's `/stats`, or the floor's
/// process read from `/proc` (it has no counters). `None`, with a warning,
/// when they cannot be read.
pub(crate) async fn probe(cfg: &LoadConfig, urls: &[String], server: Server) -> Option<Probe> {
    match server {
        Server::Host => {
            let mut each = Vec::with_capacity(urls.len());
            for url in urls {
                match host_stats(url).await {
                    Ok(s) => each.push(s),
                    Err(e) => {
                        tracing::warn!(%url, error = %e, "cannot read the host's /stats; no CPU, memory or mixer figures");
                        return None;
                    }
                }
            }
            let total = sum_stats(&each);
            Some(Probe { each, total })
        }
        Server::Floor => {
            let pid = cfg.floor_pid?;
            match actors::usage(pid) {
                Ok(u) => {
                    let total = actors::HostStats {
                        pid,
                        usage: Some(u),
                        ..actors::HostStats::default()
                    };
                    Some(Probe {
                        each: vec![total.clone()],
                        total,
                    })
                }
                Err(e) => {
                    tracing::warn!(error = %e, "cannot read the floor's process");
                    None
                }
            }
        }
    }
}

/// `GET /stats` of the host whose WebSocket is at `ws_url`.
pub async fn host_stats(ws_url: &str) -> Result<actors::HostStats, String> {
    let rest = ws_url.strip_prefix("ws://").unwrap_or(ws_url);
    let authority = rest.split('/').next().unwrap_or(rest);
    let body = http_get(authority, "/stats").await?;
    serde_json::from_str(&body).map_err(|e| format!("GET /stats answered something else: {e}"))
}

/// A plain HTTP/1.1 GET (the host serves `Content-Length` bodies), for
/// the one request the load tool makes besides WebSockets.
async fn http_get(authority: &str, path: &str) -> Result<String, String> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let get = async {
        let mut s = tokio::net::TcpStream::connect(authority)
            .await
            .map_err(|e| format!("cannot connect to {authority}: {e}"))?;
        let req = format!("GET {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n");
        s.write_all(req.as_bytes())
            .await
            .map_err(|e| e.to_string())?;
        let mut buf = Vec::new();
        s.read_to_end(&mut buf).await.map_err(|e| e.to_string())?;
        let text = String::from_utf8_lossy(&buf).into_owned();
        let (head, body) = text
            .split_once("\r\n\r\n")
            .ok_or("no HTTP header in the answer")?;
        let status = head.lines().next().unwrap_or_default();
        if !status.contains(" 200 ") {
            return Err(format!("GET {path}: {status}"));
        }
        Ok(body.to_string())
    };
    tokio::time::timeout(Duration::from_secs(10), get)
        .await
        .map_err(|_| format!("GET {path} on {authority}: no answer within 10 s"))?
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(cpu_s: f64, rss: u64, ticks: u64, p99: u64) -> actors::HostStats {
        let mut s = actors::HostStats {
            usage: Some(actors::Usage {
                cpu_s,
                rss_bytes: rss,
                peak_rss_bytes: 2 * rss,
            }),
            states_relayed: 10,
            ..actors::HostStats::default()
        };
        s.voice.ticks = ticks;
        s.voice.overruns = 1;
        s.voice.latency_p99_us = p99;
        s
    }

    #[test]
    fn several_hosts_figures_add_up_and_keep_the_worst_latency() {
        let total = sum_stats(&[stats(1.0, 100, 50, 900), stats(2.5, 40, 50, 1500)]);
        let u = total.usage.unwrap();
        assert!((u.cpu_s - 3.5).abs() < 1e-9);
        assert_eq!((u.rss_bytes, u.peak_rss_bytes), (140, 280));
        assert_eq!(total.states_relayed, 20);
        assert_eq!((total.voice.ticks, total.voice.overruns), (100, 2));
        assert_eq!(total.voice.latency_p99_us, 1500);
        // A host whose process cannot be read leaves the sum unknown.
        let mut blind = stats(1.0, 1, 1, 1);
        blind.usage = None;
        assert!(sum_stats(&[stats(1.0, 1, 1, 1), blind]).usage.is_none());
    }
}
