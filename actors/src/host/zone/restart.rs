//! A single host's restart, keeping its members: at the stop, every member
//! kept in the store (its resume token's SHA-256, never the token; where
//! it stood, at rest; its avatar) and its connection closed with
//! `net::close::RESTARTING`, nobody told anyone left; at the next start,
//! the kept members back in the roster as away, resumable with their
//! tokens for what is left of the resume window since the stop, on their
//! seats (the room's changes are in the store), and gone for good after
//! it. The meeting goes with them (hands, the floor, the lock, mutes,
//! each listener's own mix). Uses the zone, the roster, the store, the
//! meeting and the crate's `avatars`.

use std::time::Duration;

use actix::prelude::*;
use net::LeaveReason;

use crate::cluster::members::unix_ms;
use crate::host::avatar::AvatarHandle;
use crate::host::meeting::KeptMeeting;
use crate::host::roster::Presence;
use crate::host::store::KeptMember;
use crate::host::zone::admit::Entrant;
use crate::host::zone::{Restart, Zone};

impl Zone {
    /// Takes the members kept at the last stop back in, held away for what
    /// is left of their resume window (a single host only: a cluster's
    /// members resume on the zone's other hosts).
    pub(super) fn restore_members(&mut self, ctx: &mut Context<Self>) {
        if self.cluster.is_some() {
            return;
        }
        let Some(store) = &self.store else {
            return;
        };
        let (kept, meeting) = match store.take_members() {
            Ok(kept) => kept,
            Err(e) => {
                tracing::error!(error = %e, "cannot read the members kept over the restart; they join afresh");
                return;
            }
        };
        match meeting.map(|m| serde_json::from_slice::<KeptMeeting>(&m)) {
            Some(Ok(m)) => self.meeting.restore_kept(&m),
            Some(Err(e)) => {
                tracing::error!(error = %e, "the meeting kept over the restart is unreadable; it starts afresh")
            }
            None => {}
        }
        if kept.is_empty() {
            return;
        }
        let window_ms = u64::try_from(self.cfg.resume_window.as_millis()).unwrap_or(u64::MAX);
        let now = unix_ms();
        // Each in the body of its own avatar file, kept in the store.
        let dressed: Vec<(KeptMember, std::sync::Arc<world::body::Body>)> = kept
            .into_iter()
            .map(|k| {
                let body = k
                    .member
                    .avatar
                    .as_deref()
                    .and_then(|hash| store.avatar(hash).ok().flatten())
                    .and_then(|bytes| crate::avatars::check(&bytes).ok())
                    .map_or_else(|| self.default_body.clone(), |a| a.body);
                (k, body)
            })
            .collect();
        let mut held = 0;
        for (
            KeptMember {
                member,
                resume_sha256,
                stopped_ms,
            },
            body,
        ) in dressed
        {
            let id = member.id;
            let left_ms = window_ms.saturating_sub(now.saturating_sub(stopped_ms));
            self.enter(Entrant {
                id,
                name: member.name,
                avatar: member.avatar,
                body,
                presence: Presence::Restored { resume_sha256 },
                watch: false,
                fetch: false,
                state: member.state,
            });
            if left_ms == 0 {
                // Its window ran out while the host was down: gone (and
                // stood up, if it sat).
                self.depart(id, LeaveReason::TimedOut);
                continue;
            }
            held += 1;
            ctx.run_later(Duration::from_millis(left_ms), move |act, _| {
                if act.roster.is_restored(id) {
                    tracing::info!(id, "a member kept over the restart did not come back");
                    act.depart(id, LeaveReason::TimedOut);
                }
            });
        }
        // Raised hands shown by the avatars; the mixer hears who is muted
        // and each listener's own gains.
        self.show_hands(&[]);
        self.tell_voice();
        if let Some(audio) = &self.audio {
            for listener in self.meeting.listeners() {
                audio.do_send(crate::host::mixer::Gains {
                    listener,
                    gains: self.meeting.gains(listener),
                });
            }
        }
        tracing::info!(
            members = held,
            "members kept over the restart, held for their resume"
        );
    }
}

impl Handler<Restart> for Zone {
    type Result = Result<usize, String>;

    fn handle(&mut self, msg: Restart, _ctx: &mut Self::Context) -> Self::Result {
        if self.cluster.is_some() {
            return Err("a cluster's host drains instead".into());
        }
        let store = self
            .store
            .as_ref()
            .ok_or_else(|| "the store is closed".to_string())?;
        let stopped_ms = unix_ms();
        let kept: Vec<KeptMember> = self
            .roster
            .kept()
            .into_iter()
            .map(|(mut member, resume_sha256)| {
                // At rest where the host's drone of it stands now.
                if let Some(rest) = self.avatars.get(&member.id).and_then(AvatarHandle::halt) {
                    member.state = Some(rest);
                }
                KeptMember {
                    member,
                    resume_sha256,
                    stopped_ms,
                }
            })
            .collect();
        let meeting = serde_json::to_vec(&self.meeting.kept()).map_err(|e| e.to_string())?;
        store
            .keep_members(&kept, &meeting)
            .map_err(|e| e.to_string())?;
        self.closing = true;
        self.restarting = true;
        for out in self.locals() {
            out.restarting(msg.reason.clone());
        }
        tracing::info!(kept = kept.len(), "members kept for the restart");
        Ok(kept.len())
    }
}
