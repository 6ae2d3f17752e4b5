//! The relay of avatar state: a member's states fed to its avatar's drone
//! and sent by interest (near band at once, far band deferred, nothing beyond
//! the zone's radius), pose frames for the viewers, the interest passes,
//! and each member's own drone echoed back to it. Uses `conn`, the
//! avatars' handles and pose source (`host::avatar`, `host::poses`) and the
//! zone's own state.

use std::collections::HashMap;

use net::{DroneEcho, PeerState, ServerMsg};
use world::{AvatarId, AvatarState};

use crate::conn::outgoing::Outgoing;
use crate::host::zone::{DEFER_FOR, SPEAKING_STALE_S, Zone};

impl Zone {
    /// Keeps a member's latest state and relays it to the local members
    /// whose interest it meets now (the relay holds it back for the rest).
    /// `sent` (sorted) have it already.
    pub(super) fn take_state(
        &mut self,
        id: AvatarId,
        state: AvatarState,
        sent: &[AvatarId],
    ) -> bool {
        if !self.roster.update(id, state) {
            return false;
        }
        let now = self.now_s();
        if let Some(a) = self.avatars.get(&id) {
            a.feed(state);
        }
        self.relay_state(id, state, now, sent);
        true
    }

    /// Sends a member's state to the local members whose interest it meets
    /// now, less `sent` (sorted), who have it.
    pub(super) fn relay_state(
        &mut self,
        id: AvatarId,
        state: AvatarState,
        now: f64,
        sent: &[AvatarId],
    ) {
        self.states_relayed += sent.len() as u64;
        let fanout = self.relay.fanout(id, &state, now, sent);
        let out = Outgoing::new(ServerMsg::State(PeerState { id, state }));
        for to in fanout.now {
            if let Some(h) = self.local(to) {
                h.send(&out);
                self.states_relayed += 1;
            }
        }
        for to in fanout.far {
            if let Some(h) = self.local(to) {
                h.send_deferred([&out]);
                self.states_relayed += 1;
                self.deferred.insert(to);
            }
        }
    }

    /// Everyone's pose, to the watchers: each gets the avatars it hears of
    /// (everyone, until it has a place of its own).
    pub(super) fn send_poses(&self) {
        if self.watchers.is_empty() {
            return;
        }
        let time_ms = (self.now_s() * 1000.0) as u64;
        let avatars = self.poses.frames();
        // Levels the mixer has not refreshed lately are stale (the mixer
        // stopped, or lags): nobody is shown talking from them.
        let speaking: &[net::Speaking] = if self.now_s() - self.speaking.1 < SPEAKING_STALE_S {
            &self.speaking.0
        } else {
            &[]
        };
        for id in &self.watchers {
            let Some(out) = self.local(*id) else {
                continue;
            };
            let avatars = avatars
                .iter()
                .filter(|a| self.relay.hears(*id, a.id))
                .cloned()
                .collect();
            let speaking = speaking
                .iter()
                .filter(|s| self.relay.hears(*id, s.id))
                .copied()
                .collect();
            out.send(&Outgoing::new(ServerMsg::Poses(net::PoseFrame {
                time_ms,
                avatars,
                speaking,
            })));
        }
    }

    /// The relay's periodic pass: the latest state of every avatar that
    /// came into someone's range.
    pub(super) fn interest_tick(&mut self) {
        let positions: Vec<(AvatarId, glam::Vec3)> = self
            .avatars
            .iter()
            .filter_map(|(id, a)| Some((*id, a.place()?.0)))
            .collect();
        let came = self.relay.tick(positions);
        self.send_latest(came, false);
        // Only avatars some watcher hears of are drawn (and busy ones go
        // on): nobody watching, nothing to draw.
        self.refresh_wanted();
    }

    /// Held-back states whose interval is up, deferred; and the deferred
    /// states that have waited [`DEFER_FOR`], written.
    pub(super) fn far_pass(&mut self) {
        let roster = &self.roster;
        self.deferred.retain(|id| {
            roster
                .handle(*id)
                .is_some_and(|h| h.wake_deferred(DEFER_FOR))
        });
        let due = self.relay.due(self.now_s());
        self.send_latest(due, true);
        self.publish_nearby();
    }

    /// Sends each `(to, about)`: `about`'s latest state to `to`, encoded
    /// once for all its receivers and queued for each receiver at once;
    /// with `defer`, for its next write ([`DEFER_FOR`]).
    pub(super) fn send_latest(&mut self, mut pairs: Vec<(AvatarId, AvatarId)>, defer: bool) {
        if pairs.is_empty() {
            return;
        }
        pairs.sort_unstable();
        let mut msgs: HashMap<AvatarId, Outgoing> = HashMap::new();
        for (to, abouts) in pairs.chunk_by(|a, b| a.0 == b.0).map(|c| (c[0].0, c)) {
            let Some(out) = self.roster.handle(to) else {
                continue;
            };
            for (_, about) in abouts {
                if let Some(state) = self.roster.state(*about) {
                    msgs.entry(*about).or_insert_with(|| {
                        Outgoing::new(ServerMsg::State(PeerState { id: *about, state }))
                    });
                }
            }
            let batch: Vec<&Outgoing> = abouts.iter().filter_map(|(_, a)| msgs.get(a)).collect();
            self.states_relayed += batch.len() as u64;
            if defer {
                out.send_deferred(batch);
                self.deferred.insert(to);
            } else {
                out.send_all(batch);
            }
        }
    }

    /// Tells each member where the host's drone of it stands.
    pub(super) fn echo(&mut self) {
        for (id, avatar) in &self.avatars {
            let Some(out) = self.local(*id) else {
                continue;
            };
            let Some((time_us, pos_world, heading)) = avatar.echo() else {
                continue;
            };
            out.send(&Outgoing::new(ServerMsg::DroneEcho(DroneEcho {
                time_us,
                pos_world,
                heading,
            })));
        }
    }

    pub(super) fn broadcast_except(&self, id: AvatarId, msg: ServerMsg) -> u64 {
        let msg = Outgoing::new(msg);
        let mut n = 0;
        for out in self.roster.others(id) {
            out.send(&msg);
            n += 1;
        }
        n
    }
}
