//! The other hosts of the zone and their members, as the bus tells them:
//! who is on which host, who has fallen silent, and what the zone must do
//! about it ([`Change`](super::bus::Change)). Plain code; uses `cluster::bus`.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use net::{Member, MemberLeft, PeerState};
use world::AvatarId;

use crate::cluster::bus::{BusEvent, Change, Envelope};

#[derive(Debug)]
struct PeerHost {
    last_heard_s: f64,
    members: BTreeSet<AvatarId>,
}

/// The other hosts of the zone and their members, as the bus tells them.
#[derive(Debug)]
pub struct Peers {
    me: String,
    timeout_s: f64,
    hosts: BTreeMap<String, PeerHost>,
    /// Which host each remote member is on.
    owner: BTreeMap<AvatarId, String>,
}

impl Peers {
    #[must_use]
    pub fn new(me: &str, timeout: Duration) -> Self {
        Self {
            me: me.to_string(),
            timeout_s: timeout.as_secs_f64(),
            hosts: BTreeMap::new(),
            owner: BTreeMap::new(),
        }
    }

    /// The host a remote member is on; `None` for a local or unknown id.
    #[must_use]
    pub fn owner(&self, id: AvatarId) -> Option<&str> {
        self.owner.get(&id).map(String::as_str)
    }

    /// How long a host may stay silent before it is taken as dead, s.
    #[must_use]
    pub fn timeout_s(&self) -> f64 {
        self.timeout_s
    }

    /// Hosts heard from and not yet timed out.
    pub fn hosts(&self) -> impl Iterator<Item = &str> {
        self.hosts.keys().map(String::as_str)
    }

    /// Takes in one message from the bus at `now_s` and says what changes.
    /// Our own messages (the bus echoes them) change nothing; nor does a
    /// message about an id another host claims.
    pub fn heard(&mut self, env: Envelope, now_s: f64) -> Vec<Change> {
        if env.host == self.me {
            return Vec::new();
        }
        let host = env.host;
        let entry = self.hosts.entry(host.clone()).or_insert_with(|| PeerHost {
            last_heard_s: now_s,
            members: BTreeSet::new(),
        });
        entry.last_heard_s = now_s;
        let mut out = Vec::new();
        match env.event {
            BusEvent::Beat { members } => {
                let listed: BTreeSet<AvatarId> = members.iter().map(|m| m.id).collect();
                let gone: Vec<AvatarId> = entry.members.difference(&listed).copied().collect();
                for id in gone {
                    out.extend(self.drop_member(&host, id, net::LeaveReason::Disconnected));
                }
                for m in members {
                    out.extend(self.add_member(&host, m));
                }
            }
            BusEvent::Joined(m) => out.extend(self.add_member(&host, m)),
            BusEvent::Took(m) => out.push(self.took(&host, m)),
            BusEvent::Left(l) => out.extend(self.drop_member(&host, l.id, l.reason)),
            BusEvent::State(s) => {
                if self.owner.get(&s.id) == Some(&host) {
                    out.push(Change::State(s));
                }
            }
            BusEvent::Gesture(_) | BusEvent::Voice { .. } => {}
            BusEvent::Bye => {
                out.extend(self.drop_host(&host, net::LeaveReason::Disconnected));
            }
        }
        out
    }

    /// Hosts silent for longer than the timeout at `now_s`: they and their
    /// members are dropped.
    pub fn expire(&mut self, now_s: f64) -> Vec<(String, Vec<Change>)> {
        let dead: Vec<String> = self
            .hosts
            .iter()
            .filter(|(_, h)| now_s - h.last_heard_s > self.timeout_s)
            .map(|(name, _)| name.clone())
            .collect();
        dead.into_iter()
            .map(|h| {
                let changes = self.drop_host(&h, net::LeaveReason::TimedOut);
                (h, changes)
            })
            .collect()
    }

    /// This host took member `id` back (it came back here with its resume
    /// token): no other host holds it any more, whatever they last said.
    pub fn take(&mut self, id: AvatarId) {
        if let Some(h) = self.owner.remove(&id)
            && let Some(h) = self.hosts.get_mut(&h)
        {
            h.members.remove(&id);
        }
    }

    /// `host` took member `m` back: it is that host's now.
    fn took(&mut self, host: &str, m: Member) -> Change {
        let before = self.owner.insert(m.id, host.to_string());
        if let Some(h) = self.hosts.get_mut(host) {
            h.members.insert(m.id);
        }
        match before {
            None => Change::Took(m),
            Some(old) => {
                if let Some(h) = self.hosts.get_mut(&old)
                    && old != host
                {
                    h.members.remove(&m.id);
                }
                Change::Moved(m)
            }
        }
    }

    fn add_member(&mut self, host: &str, m: Member) -> Option<Change> {
        match self.owner.get(&m.id) {
            Some(h) if h == host => m
                .state
                .map(|state| Change::State(PeerState { id: m.id, state })),
            Some(other) => {
                tracing::warn!(id = m.id, host, other = %other, "two hosts claim one avatar id; keeping the first");
                None
            }
            None => {
                self.owner.insert(m.id, host.to_string());
                if let Some(h) = self.hosts.get_mut(host) {
                    h.members.insert(m.id);
                }
                Some(Change::Join(m))
            }
        }
    }

    fn drop_member(
        &mut self,
        host: &str,
        id: AvatarId,
        reason: net::LeaveReason,
    ) -> Option<Change> {
        if self.owner.get(&id).map(String::as_str) != Some(host) {
            return None;
        }
        self.owner.remove(&id);
        if let Some(h) = self.hosts.get_mut(host) {
            h.members.remove(&id);
        }
        Some(Change::Leave(MemberLeft { id, reason }))
    }

    fn drop_host(&mut self, host: &str, reason: net::LeaveReason) -> Vec<Change> {
        let Some(h) = self.hosts.remove(host) else {
            return Vec::new();
        };
        h.members
            .into_iter()
            .filter(|id| self.owner.remove(id).is_some())
            .map(|id| Change::Gone(MemberLeft { id, reason }))
            .collect()
    }

    /// Is this host the first by name of the hosts left, the one that
    /// makes the changes a gone host can no longer make (standing its
    /// sitters up)?
    #[must_use]
    pub fn first(&self) -> bool {
        self.hosts.keys().all(|h| *h > self.me)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cluster::bus::tests::{env, member};
    use crate::cluster::bus::{decode, encode};
    use net::LeaveReason;
    use world::AvatarState;

    #[test]
    fn peers_follow_joins_states_leaves_and_beats() {
        let mut p = Peers::new("me", Duration::from_secs(3));
        // Our own echo changes nothing.
        assert!(
            p.heard(env("me", BusEvent::Joined(member(1, "x"))), 0.0)
                .is_empty()
        );
        assert_eq!(
            p.heard(env("h2", BusEvent::Joined(member(7, "bob"))), 0.0),
            [Change::Join(member(7, "bob"))]
        );
        assert_eq!(p.owner(7), Some("h2"));
        // A second join of the same id (a beat) is no news.
        assert!(
            p.heard(env("h2", BusEvent::Joined(member(7, "bob"))), 0.1)
                .is_empty()
        );
        // Another host claiming that id is ignored.
        assert!(
            p.heard(env("h3", BusEvent::Joined(member(7, "eve"))), 0.1)
                .is_empty()
        );
        let s = PeerState {
            id: 7,
            state: AvatarState::default(),
        };
        assert_eq!(
            p.heard(env("h2", BusEvent::State(s.clone())), 0.2),
            [Change::State(s.clone())]
        );
        // Nor may h3 move h2's member.
        assert!(p.heard(env("h3", BusEvent::State(s)), 0.2).is_empty());
        // A beat that lists a new member and not an old one: both told.
        let changes = p.heard(
            env(
                "h2",
                BusEvent::Beat {
                    members: vec![member(8, "cy")],
                },
            ),
            1.0,
        );
        assert_eq!(
            changes,
            [
                Change::Leave(MemberLeft {
                    id: 7,
                    reason: LeaveReason::Disconnected
                }),
                Change::Join(member(8, "cy"))
            ]
        );
        assert_eq!(
            p.heard(
                env(
                    "h2",
                    BusEvent::Left(MemberLeft {
                        id: 8,
                        reason: LeaveReason::Left
                    })
                ),
                1.1
            ),
            [Change::Leave(MemberLeft {
                id: 8,
                reason: LeaveReason::Left
            })]
        );
        assert_eq!(p.owner(8), None);
    }

    #[test]
    fn a_silent_host_takes_its_members_with_it() {
        let mut p = Peers::new("me", Duration::from_secs(3));
        p.heard(
            env(
                "h2",
                BusEvent::Beat {
                    members: vec![member(1, "a"), member(2, "b")],
                },
            ),
            0.0,
        );
        p.heard(
            env(
                "h3",
                BusEvent::Beat {
                    members: vec![member(3, "c")],
                },
            ),
            0.0,
        );
        p.heard(
            env(
                "h3",
                BusEvent::Beat {
                    members: vec![member(3, "c")],
                },
            ),
            2.5,
        );
        assert!(p.expire(3.0).is_empty());
        let dead = p.expire(3.1);
        assert_eq!(dead.len(), 1);
        assert_eq!(dead[0].0, "h2");
        let ids: Vec<AvatarId> = dead[0]
            .1
            .iter()
            .map(|c| match c {
                Change::Gone(l) => {
                    assert_eq!(l.reason, LeaveReason::TimedOut);
                    l.id
                }
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(ids, [1, 2]);
        assert_eq!(p.hosts().collect::<Vec<_>>(), ["h3"]);
        // A host that says goodbye goes at once.
        let bye = p.heard(env("h3", BusEvent::Bye), 2.6);
        assert_eq!(bye.len(), 1);
        assert_eq!(p.hosts().count(), 0);
    }

    #[test]
    fn a_member_taken_back_moves_between_hosts_without_leaving() {
        let mut p = Peers::new("me", Duration::from_secs(3));
        p.heard(
            env(
                "h2",
                BusEvent::Beat {
                    members: vec![member(1, "a")],
                },
            ),
            0.0,
        );
        // h3 takes h2's member back: moved, not left and joined.
        assert_eq!(
            p.heard(env("h3", BusEvent::Took(member(1, "a"))), 0.1),
            [Change::Moved(member(1, "a"))]
        );
        assert_eq!(p.owner(1), Some("h3"));
        // h2's later beat without it, or its leave, is no news of it now.
        assert!(
            p.heard(env("h2", BusEvent::Beat { members: vec![] }), 0.2)
                .is_empty()
        );
        assert!(
            p.heard(
                env(
                    "h2",
                    BusEvent::Left(MemberLeft {
                        id: 1,
                        reason: LeaveReason::Disconnected
                    })
                ),
                0.3
            )
            .is_empty()
        );
        // And h2 dying takes nothing of h3's with it.
        assert!(
            p.expire(3.25)
                .iter()
                .all(|(h, c)| h != "h2" || c.is_empty())
        );
        // A member nobody else held (ours, or one gone with its host) is
        // named as taken, for the zone to sort out.
        assert_eq!(
            p.heard(env("h3", BusEvent::Took(member(2, "b"))), 3.3),
            [Change::Took(member(2, "b"))]
        );
        // This host taking one back: no other host holds it any more.
        p.take(2);
        assert_eq!(p.owner(2), None);
        assert!(
            p.heard(
                env(
                    "h3",
                    BusEvent::Left(MemberLeft {
                        id: 2,
                        reason: LeaveReason::Left
                    })
                ),
                3.4
            )
            .is_empty()
        );
        let bytes = encode("h3", &BusEvent::Took(member(2, "b")));
        assert_eq!(
            decode(&bytes).unwrap(),
            env("h3", BusEvent::Took(member(2, "b")))
        );
    }
}
