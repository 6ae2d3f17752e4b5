//! Who may open a connection before the WebSocket upgrade: the host's
//! limits on connections in all and per address (a [`Ticket`] holds a
//! place until the connection closes), and the Origin check that keeps
//! other sites' pages out. Plain code; it knows no actor.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};

/// Open connections, in total and by remote address, against their caps.
#[derive(Debug)]
pub(crate) struct Connections {
    pub(crate) max_total: usize,
    pub(crate) max_per_address: usize,
    pub(crate) exempt: Vec<IpAddr>,
    pub(crate) open: Mutex<(usize, HashMap<IpAddr, usize>)>,
}

/// Why a connection was turned away before the WebSocket upgrade.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub(crate) enum Turned {
    #[error("this host has {0} connections open, its limit; try again later")]
    Full(usize),
    #[error(
        "{0} connections from your address are open, this host's limit per address; close one first"
    )]
    PerAddress(usize),
    #[error(
        "a page from {origin} may not open this host's WebSocket: only pages the host serves itself{extra} may"
    )]
    Origin { origin: String, extra: String },
}

/// Counts one open connection until dropped.
pub(crate) struct Ticket {
    pub(crate) conns: Arc<Connections>,
    pub(crate) ip: IpAddr,
}

impl Connections {
    pub(crate) fn lock(&self) -> std::sync::MutexGuard<'_, (usize, HashMap<IpAddr, usize>)> {
        // Counts only: always consistent, so a poisoned lock is still good.
        self.open
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    pub(crate) fn admit(self: &Arc<Self>, ip: IpAddr) -> Result<Ticket, Turned> {
        let mut open = self.lock();
        if open.0 >= self.max_total {
            return Err(Turned::Full(self.max_total));
        }
        let mine = open.1.entry(ip).or_insert(0);
        if self.max_per_address > 0 && !self.exempt.contains(&ip) && *mine >= self.max_per_address {
            return Err(Turned::PerAddress(self.max_per_address));
        }
        *mine += 1;
        open.0 += 1;
        Ok(Ticket {
            conns: self.clone(),
            ip,
        })
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut open = self.conns.lock();
        open.0 -= 1;
        if let Some(n) = open.1.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                open.1.remove(&self.ip);
            }
        }
    }
}

/// May a page from `origin` open the WebSocket of the host reached as
/// `host` (the request's Host header)? Pages the host serves itself may,
/// and those of the `allowed` origins; a request without an Origin (not a
/// browser) may.
pub(crate) fn origin_allowed(
    origin: Option<&str>,
    host: Option<&str>,
    allowed: &[String],
) -> Result<(), Turned> {
    let Some(origin) = origin else { return Ok(()) };
    let trimmed = origin.trim_end_matches('/');
    let authority = trimmed.split_once("://").map(|(_, a)| a);
    if let (Some(a), Some(h)) = (authority, host)
        && a.eq_ignore_ascii_case(h)
    {
        return Ok(());
    }
    if allowed
        .iter()
        .any(|o| o == "*" || o.trim_end_matches('/').eq_ignore_ascii_case(trimmed))
    {
        return Ok(());
    }
    Err(Turned::Origin {
        origin: origin.to_string(),
        extra: if allowed.is_empty() {
            " (the host's operator can add others with --allow-origin)".to_string()
        } else {
            format!(" and those of {}", allowed.join(", "))
        },
    })
}
