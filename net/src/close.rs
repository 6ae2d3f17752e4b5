//! WebSocket close codes (RFC 6455 §7.4): the ones a host closes with, and
//! whether a client that sees one should come back.
//!
//! The host's session closes with them, `livingspace join` and the page
//! read them (the host writes [`ALL`] into the page's `/protocol.js`), so
//! the three never disagree. A code worth coming back for ([`reconnect`])
//! means the network failed, not the member: a client holding a resume
//! token reconnects while the host holds it (docs/protocol.md, "Resuming").
//! Plain constants; nothing here knows a socket.

/// Said goodbye, or answered a goodbye: done, do not come back.
pub const NORMAL: u16 = 1000;
/// After a `closing` (which says why): the host is shutting down, or a
/// resume took the membership to another connection. Do not come back.
pub const GOING_AWAY: u16 = 1001;
/// Expelled for what the peer sent (too many errors), or the connection
/// broke (a frame over the limit): do not come back.
pub const POLICY: u16 = 1008;
/// Never sent in a close frame: what a peer sees when the connection ended
/// without one (the network, a killed process). Worth coming back.
pub const ABNORMAL: u16 = 1006;
/// Private range: heard nothing within the heartbeat timeout. Worth
/// coming back.
pub const TIMEOUT: u16 = 4000;
/// Private range: hello refused (the reject message says why): do not
/// come back with the same hello.
pub const REJECTED: u16 = 4001;
/// Private range: the connection fell behind what it had to be sent
/// (docs/protocol.md, "Backpressure"). Worth coming back.
pub const BEHIND: u16 = 4002;
/// Private range: the host is stopping for an upgrade (drained) and the
/// zone goes on elsewhere: come back with the resume token, to another
/// host of the zone (a cluster's; docs/cluster.md, "Draining"). Worth
/// coming back.
pub const MOVED: u16 = 4003;
/// Private range: a single host is stopping to start again (SIGTERM, an
/// upgrade), keeping its members: come back with the resume token to the
/// same host once it is up, within the resume window (docs/deploy.md,
/// "Upgrading"). Worth coming back.
pub const RESTARTING: u16 = 4004;

/// One close code, for tables (the page's `/protocol.js`, docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Code {
    /// Its name here and in the page (`TIMEOUT`).
    pub name: &'static str,
    pub code: u16,
    /// Whether a client that sees it should reconnect (and resume).
    pub reconnect: bool,
}

impl Code {
    const fn new(name: &'static str, code: u16, reconnect: bool) -> Self {
        Code {
            name,
            code,
            reconnect,
        }
    }
}

/// Every code above, with whether to come back.
pub const ALL: [Code; 9] = [
    Code::new("NORMAL", NORMAL, false),
    Code::new("GOING_AWAY", GOING_AWAY, false),
    Code::new("ABNORMAL", ABNORMAL, true),
    Code::new("POLICY", POLICY, false),
    Code::new("TIMEOUT", TIMEOUT, true),
    Code::new("REJECTED", REJECTED, false),
    Code::new("BEHIND", BEHIND, true),
    Code::new("MOVED", MOVED, true),
    Code::new("RESTARTING", RESTARTING, true),
];

/// Whether a client whose connection closed with `code` should reconnect:
/// the network's fault (no close at all, dropped for silence or for
/// falling behind) or a host drained or restarting for an upgrade, not a
/// refusal or a goodbye.
#[must_use]
pub fn reconnect(code: u16) -> bool {
    ALL.iter().any(|c| c.code == code && c.reconnect)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_networks_faults_are_worth_coming_back_for() {
        for code in [ABNORMAL, TIMEOUT, BEHIND, MOVED, RESTARTING] {
            assert!(reconnect(code), "{code}");
        }
        for code in [NORMAL, GOING_AWAY, POLICY, REJECTED, 1005, 4005] {
            assert!(!reconnect(code), "{code}");
        }
        let mut codes: Vec<u16> = ALL.iter().map(|c| c.code).collect();
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), ALL.len(), "a code listed twice");
    }
}
