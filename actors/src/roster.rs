//! Zone membership as plain code: who is in, under which name, with which
//! latest state, and the rules for letting someone in. The Zone actor is a
//! thin shell over this; `H` is whatever reaches a member (an actor
//! recipient in the host, anything in tests).

use std::collections::BTreeMap;
use std::sync::Arc;

use net::{Hello, Member, NameProblem, PROTOCOL_VERSION, RejectReason, check_name};
use world::body::Body;
use world::{AvatarId, AvatarState};

#[derive(Debug)]
pub struct Entry<H> {
    pub name: String,
    pub state: Option<AvatarState>,
    /// Content hash of the avatar file worn; `None` for the default.
    pub avatar: Option<String>,
    /// The member's body at rest, for the host's drone of it.
    pub body: Arc<Body>,
    pub handle: H,
}

#[derive(Debug)]
pub struct Roster<H> {
    members: BTreeMap<AvatarId, Entry<H>>,
    capacity: usize,
    token: Option<String>,
}

/// Compares without an early exit, so the time taken does not tell an
/// attacker how much of a guessed token was right.
fn same_secret(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let mut diff = a.len() ^ b.len();
    for i in 0..a.len().max(b.len()) {
        diff |= usize::from(a.get(i).copied().unwrap_or(0) ^ b.get(i).copied().unwrap_or(0xff));
    }
    diff == 0
}

impl<H> Roster<H> {
    #[must_use]
    pub fn new(capacity: usize, token: Option<String>) -> Self {
        Self {
            members: BTreeMap::new(),
            capacity,
            token,
        }
    }

    /// Checks a hello against the zone's rules; on success returns the name
    /// the member will carry (trimmed).
    pub fn admit(&self, hello: &Hello) -> Result<String, RejectReason> {
        if hello.protocol != PROTOCOL_VERSION {
            return Err(RejectReason::ProtocolMismatch {
                ours: PROTOCOL_VERSION,
                theirs: hello.protocol,
            });
        }
        if let Some(want) = &self.token
            && !hello.token.as_deref().is_some_and(|t| same_secret(t, want))
        {
            return Err(RejectReason::BadToken);
        }
        let name = check_name(&hello.name).map_err(RejectReason::BadName)?;
        let lower = name.to_lowercase();
        if self
            .members
            .values()
            .any(|m| m.name.to_lowercase() == lower)
        {
            return Err(RejectReason::BadName(NameProblem::Taken(name.to_string())));
        }
        if self.members.len() >= self.capacity {
            return Err(RejectReason::ZoneFull {
                capacity: u32::try_from(self.capacity).unwrap_or(u32::MAX),
            });
        }
        Ok(name.to_string())
    }

    /// Adds an admitted member; returns its public view for the others.
    pub fn insert(
        &mut self,
        id: AvatarId,
        name: String,
        avatar: Option<String>,
        body: Arc<Body>,
        handle: H,
    ) -> Member {
        let member = Member {
            id,
            name: name.clone(),
            state: None,
            avatar: avatar.clone(),
        };
        self.members.insert(
            id,
            Entry {
                name,
                state: None,
                avatar,
                body,
                handle,
            },
        );
        member
    }

    /// The body a member wears.
    #[must_use]
    pub fn body(&self, id: AvatarId) -> Option<Arc<Body>> {
        self.members.get(&id).map(|m| m.body.clone())
    }

    pub fn remove(&mut self, id: AvatarId) -> Option<Entry<H>> {
        self.members.remove(&id)
    }

    /// Records a member's latest state; false if it is not a member.
    pub fn update(&mut self, id: AvatarId, state: AvatarState) -> bool {
        match self.members.get_mut(&id) {
            Some(m) => {
                m.state = Some(state);
                true
            }
            None => false,
        }
    }

    /// A member's latest state.
    #[must_use]
    pub fn state(&self, id: AvatarId) -> Option<AvatarState> {
        self.members.get(&id)?.state
    }

    /// Everyone but `id`, with names and latest states (a welcome's snapshot).
    #[must_use]
    pub fn snapshot_except(&self, id: AvatarId) -> Vec<Member> {
        self.members
            .iter()
            .filter(|(other, _)| **other != id)
            .map(|(other, m)| Member {
                id: *other,
                name: m.name.clone(),
                state: m.state,
                avatar: m.avatar.clone(),
            })
            .collect()
    }

    /// Handles of everyone but `id`.
    pub fn others(&self, id: AvatarId) -> impl Iterator<Item = &H> {
        self.members
            .iter()
            .filter(move |(other, _)| **other != id)
            .map(|(_, m)| &m.handle)
    }

    /// The handle of one member.
    #[must_use]
    pub fn handle(&self, id: AvatarId) -> Option<&H> {
        self.members.get(&id).map(|m| &m.handle)
    }

    pub fn handles(&self) -> impl Iterator<Item = &H> {
        self.members.values().map(|m| &m.handle)
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.members.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    pub fn names(&self) -> impl Iterator<Item = (AvatarId, &str)> {
        self.members.iter().map(|(id, m)| (*id, m.name.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use net::Encoding;

    fn body() -> Arc<Body> {
        Arc::new(world::hanim::default_avatar().body)
    }

    fn hello(name: &str, token: Option<&str>) -> Hello {
        Hello {
            protocol: PROTOCOL_VERSION,
            name: name.into(),
            token: token.map(Into::into),
            encoding: Encoding::Binary,
            avatar: None,
            watch: false,
        }
    }

    #[test]
    fn admits_checks_token_names_and_capacity() {
        let mut r: Roster<()> = Roster::new(2, Some("s3cret".into()));
        assert_eq!(r.admit(&hello("ada", None)), Err(RejectReason::BadToken));
        assert_eq!(
            r.admit(&hello("ada", Some("s3cre"))),
            Err(RejectReason::BadToken)
        );
        assert_eq!(
            r.admit(&hello("ada", Some("s3cret!"))),
            Err(RejectReason::BadToken)
        );
        assert_eq!(r.admit(&hello(" ada ", Some("s3cret"))), Ok("ada".into()));
        r.insert(1, "ada".into(), None, body(), ());
        assert_eq!(
            r.admit(&hello("ADA", Some("s3cret"))),
            Err(RejectReason::BadName(NameProblem::Taken("ADA".into())))
        );
        assert!(matches!(
            r.admit(&hello("", Some("s3cret"))),
            Err(RejectReason::BadName(NameProblem::Empty))
        ));
        r.insert(2, "bob".into(), None, body(), ());
        assert_eq!(
            r.admit(&hello("cy", Some("s3cret"))),
            Err(RejectReason::ZoneFull { capacity: 2 })
        );
        let mut h = hello("cy", Some("s3cret"));
        h.protocol = PROTOCOL_VERSION + 1;
        assert!(matches!(
            r.admit(&h),
            Err(RejectReason::ProtocolMismatch { .. })
        ));
    }

    #[test]
    fn snapshot_holds_everyone_else_with_states() {
        let mut r: Roster<u8> = Roster::new(8, None);
        r.insert(1, "a".into(), None, body(), 10);
        r.insert(2, "b".into(), None, body(), 20);
        r.insert(3, "c".into(), None, body(), 30);
        let s = AvatarState {
            time_us: 5,
            ..AvatarState::default()
        };
        assert!(r.update(2, s));
        assert!(!r.update(9, s));
        let snap = r.snapshot_except(1);
        assert_eq!(snap.len(), 2);
        assert_eq!(snap[0].state, Some(s));
        assert_eq!(snap[1].state, None);
        assert_eq!(r.others(2).copied().collect::<Vec<_>>(), [10, 30]);
        r.remove(2);
        assert_eq!(r.len(), 2);
    }
}
