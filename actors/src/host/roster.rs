//! Zone membership as plain code: who is in, under which name, with which
//! latest state, and the rules for letting someone in — or back in.
//!
//! A member is either *here* (connected to this host, [`Presence::Here`]) or
//! *elsewhere* (on another host of the cluster, [`Presence::Elsewhere`]: known
//! by its name and state, never reached from here). A member here holds a
//! resume token (given in its welcome); when its connection drops it stays
//! *away* for the zone's resume window, its avatar id, seat and place kept,
//! until a hello with that token brings it back. Being away is a state of a
//! connection to this host, so a member elsewhere is never away here: its
//! own host holds it. In a cluster a member moves between here and
//! elsewhere when it resumes on another host ([`Roster::take_here`],
//! [`Roster::send_elsewhere`]). The Zone actor is a thin shell over this; `H` is
//! whatever reaches a member (an actor recipient in the host, anything in
//! tests).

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
    pub presence: Presence<H>,
}

/// How a member is connected, as this host sees it.
#[derive(Debug)]
pub enum Presence<H> {
    /// Connected to this host.
    Here {
        /// What reaches its session.
        handle: H,
        /// Which connection it is on now (a resumed member's old connection
        /// may still report its end: that must not remove it).
        conn: u64,
        /// The secret a hello gives to resume this membership.
        resume: String,
        /// The connection dropped; held for a resume.
        away: bool,
    },
    /// Connected to another host of the cluster, which holds it (and its
    /// resume); its state comes from the bus.
    Elsewhere,
    /// A member of this host before it restarted, kept in the store: away,
    /// with no connection yet, resumable with the token whose SHA-256
    /// (hex) this is, until the resume window after the start is over.
    Restored { resume_sha256: String },
}

/// A resume token's SHA-256, in hex: what the store keeps of it.
#[must_use]
pub fn token_sha256(token: &str) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(token.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl<H> Presence<H> {
    /// A member just admitted here on connection `conn`, resumable with
    /// `resume`.
    #[must_use]
    pub fn here(handle: H, conn: u64, resume: String) -> Self {
        Presence::Here {
            handle,
            conn,
            resume,
            away: false,
        }
    }

    /// What reaches the member now: `None` elsewhere and while away.
    fn reach(&self) -> Option<&H> {
        match self {
            Presence::Here {
                handle,
                away: false,
                ..
            } => Some(handle),
            _ => None,
        }
    }
}

#[derive(Debug)]
pub struct Roster<H> {
    members: BTreeMap<AvatarId, Entry<H>>,
    capacity: usize,
    token: Option<String>,
    password: Option<String>,
    /// Bumped by every change of who is a member or where one is
    /// connected, so a copy of the roster can tell it is out of date.
    generation: u64,
}

/// Compares without an early exit, so the time taken does not tell an
/// attacker how much of a guessed token was right.
pub(crate) fn same_secret(a: &str, b: &str) -> bool {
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
            password: None,
            generation: 0,
        }
    }

    /// Also asks every hello for the zone's password.
    #[must_use]
    pub fn with_password(mut self, password: Option<String>) -> Self {
        self.password = password;
        self
    }

    /// The protocol, the session token and the zone's password.
    fn check_secrets(&self, hello: &Hello) -> Result<(), RejectReason> {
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
        if let Some(want) = &self.password
            && !hello
                .password
                .as_deref()
                .is_some_and(|p| same_secret(p, want))
        {
            return Err(RejectReason::BadPassword);
        }
        Ok(())
    }

    /// The member here a hello's resume token names, if any (compared in
    /// constant time with each member's).
    #[must_use]
    pub fn resumable(&self, hello: &Hello) -> Option<AvatarId> {
        let token = hello.resume.as_deref()?;
        let hashed = token_sha256(token);
        let mut found = None;
        for (id, m) in &self.members {
            let matches = match &m.presence {
                Presence::Here { resume, .. } => same_secret(token, resume),
                Presence::Restored { resume_sha256 } => same_secret(&hashed, resume_sha256),
                Presence::Elsewhere => false,
            };
            if matches {
                found = Some(*id);
            }
        }
        found
    }

    /// Checks a resuming hello: the secrets only (its name and its place
    /// in the zone are its own already).
    pub fn admit_resume(&self, hello: &Hello) -> Result<(), RejectReason> {
        self.check_secrets(hello)
    }

    /// Puts a member back on a new connection with a new resume token;
    /// returns the handle it had (none for one restored from the store)
    /// and whether it was away (if not, that connection is still open and
    /// should be closed).
    pub fn resume(
        &mut self,
        id: AvatarId,
        handle: H,
        conn: u64,
        token: String,
    ) -> Option<(Option<H>, bool)> {
        self.generation += 1;
        let m = self.members.get_mut(&id)?;
        if matches!(m.presence, Presence::Elsewhere) {
            return None;
        }
        match std::mem::replace(&mut m.presence, Presence::here(handle, conn, token)) {
            Presence::Here { handle, away, .. } => Some((Some(handle), away)),
            Presence::Restored { .. } => Some((None, true)),
            Presence::Elsewhere => None,
        }
    }

    /// The member connected here whose resume token is `token` (compared
    /// in constant time): how an HTTP request shows whose it is.
    #[must_use]
    pub fn by_resume_token(&self, token: &str) -> Option<AvatarId> {
        self.members.iter().find_map(|(id, m)| match &m.presence {
            Presence::Here { resume, away, .. } if !*away && same_secret(token, resume) => {
                Some(*id)
            }
            _ => None,
        })
    }

    /// Is member `id` one restored from the store, not back yet?
    #[must_use]
    pub fn is_restored(&self, id: AvatarId) -> bool {
        self.members
            .get(&id)
            .is_some_and(|m| matches!(m.presence, Presence::Restored { .. }))
    }

    /// The members of this host (connected, away or restored and not back
    /// yet) with their resume tokens' SHA-256, for the store to keep over
    /// a restart.
    #[must_use]
    pub fn kept(&self) -> Vec<(Member, String)> {
        self.members
            .iter()
            .filter_map(|(id, m)| {
                let sha = match &m.presence {
                    Presence::Here { resume, .. } => token_sha256(resume),
                    Presence::Restored { resume_sha256 } => resume_sha256.clone(),
                    Presence::Elsewhere => return None,
                };
                Some((self.member(*id)?, sha))
            })
            .collect()
    }

    /// A member of another host comes back here (with its resume token):
    /// connected here now, on `conn`, resumable with `token`. False if it
    /// is not a member elsewhere.
    pub fn take_here(&mut self, id: AvatarId, handle: H, conn: u64, token: String) -> bool {
        self.generation += 1;
        match self.members.get_mut(&id) {
            Some(m) if matches!(m.presence, Presence::Elsewhere) => {
                m.presence = Presence::here(handle, conn, token);
                true
            }
            _ => false,
        }
    }

    /// A member here went back to another host (with its resume token):
    /// elsewhere now. Returns the handle it had and whether it was away
    /// (if not, that connection is still open and should be closed);
    /// `None` if it is not a member here.
    pub fn send_elsewhere(&mut self, id: AvatarId) -> Option<(H, bool)> {
        self.generation += 1;
        let m = self.members.get_mut(&id)?;
        if !matches!(m.presence, Presence::Here { .. }) {
            return None;
        }
        match std::mem::replace(&mut m.presence, Presence::Elsewhere) {
            Presence::Here { handle, away, .. } => Some((handle, away)),
            Presence::Elsewhere | Presence::Restored { .. } => None,
        }
    }

    /// A member's public view (name, avatar, latest state).
    #[must_use]
    pub fn member(&self, id: AvatarId) -> Option<Member> {
        self.members.get(&id).map(|m| Member {
            id,
            name: m.name.clone(),
            state: m.state,
            avatar: m.avatar.clone(),
        })
    }

    /// The connection a member here is on (away or not).
    #[must_use]
    pub fn current_conn(&self, id: AvatarId) -> Option<u64> {
        match self.members.get(&id).map(|m| &m.presence) {
            Some(Presence::Here { conn, .. }) => Some(*conn),
            _ => None,
        }
    }

    /// True when `conn` is the connection of member `id` here.
    #[must_use]
    pub fn is_current(&self, id: AvatarId, conn: u64) -> bool {
        self.members
            .get(&id)
            .is_some_and(|m| matches!(m.presence, Presence::Here { conn: c, .. } if c == conn))
    }

    /// Marks a member here away (its connection `conn` dropped); false if
    /// that is not its current connection (or it is elsewhere).
    pub fn set_away(&mut self, id: AvatarId, conn: u64) -> bool {
        self.generation += 1;
        match self.members.get_mut(&id).map(|m| &mut m.presence) {
            Some(Presence::Here { conn: c, away, .. }) if *c == conn => {
                *away = true;
                true
            }
            _ => false,
        }
    }

    /// True when the member is still away since connection `conn` dropped.
    #[must_use]
    pub fn away_since(&self, id: AvatarId, conn: u64) -> bool {
        self.members.get(&id).is_some_and(
            |m| matches!(m.presence, Presence::Here { conn: c, away: true, .. } if c == conn),
        )
    }

    /// True when the member is connected to this host (or away from it,
    /// held for a resume), not to another.
    #[must_use]
    pub fn is_here(&self, id: AvatarId) -> bool {
        self.members.get(&id).is_some_and(|m| {
            matches!(
                m.presence,
                Presence::Here { .. } | Presence::Restored { .. }
            )
        })
    }

    /// True when `id` is a member, wherever it is connected.
    #[must_use]
    pub fn contains(&self, id: AvatarId) -> bool {
        self.members.contains_key(&id)
    }

    /// Checks a hello against the zone's rules; on success returns the name
    /// the member will carry (trimmed).
    pub fn admit(&self, hello: &Hello) -> Result<String, RejectReason> {
        self.check_secrets(hello)?;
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

    /// Adds a member (admitted here, or heard of from another host);
    /// returns its public view for the others.
    pub fn insert(
        &mut self,
        id: AvatarId,
        name: String,
        avatar: Option<String>,
        body: Arc<Body>,
        presence: Presence<H>,
    ) -> Member {
        self.generation += 1;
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
                presence,
            },
        );
        member
    }

    /// A member wears `body` from now on (its avatar's, once this host has
    /// the file); false if it is not a member.
    pub fn set_body(&mut self, id: AvatarId, body: Arc<Body>) -> bool {
        self.members.get_mut(&id).map(|m| m.body = body).is_some()
    }

    /// Does some member wear the avatar file `hash`?
    #[must_use]
    pub fn wears(&self, hash: &str) -> bool {
        self.members
            .values()
            .any(|m| m.avatar.as_deref() == Some(hash))
    }

    /// The body a member wears.
    #[must_use]
    pub fn body(&self, id: AvatarId) -> Option<Arc<Body>> {
        self.members.get(&id).map(|m| m.body.clone())
    }

    /// The secret that resumes member `id` here, if it is connected here.
    #[must_use]
    pub fn resume_token(&self, id: AvatarId) -> Option<String> {
        match &self.members.get(&id)?.presence {
            Presence::Here { resume, .. } => Some(resume.clone()),
            Presence::Elsewhere | Presence::Restored { .. } => None,
        }
    }

    pub fn remove(&mut self, id: AvatarId) -> Option<Entry<H>> {
        self.generation += 1;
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

    /// Handles of everyone connected here but `id`.
    pub fn others(&self, id: AvatarId) -> impl Iterator<Item = &H> {
        self.members
            .iter()
            .filter(move |(other, _)| **other != id)
            .filter_map(|(_, m)| m.presence.reach())
    }

    /// The handle of one member; `None` while it is away or when it is
    /// elsewhere.
    #[must_use]
    pub fn handle(&self, id: AvatarId) -> Option<&H> {
        self.members.get(&id).and_then(|m| m.presence.reach())
    }

    /// Changes with every change of who is a member or where one is
    /// connected (the same number: nothing changed).
    #[must_use]
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Everyone connected here, with their handles.
    pub fn reachable(&self) -> impl Iterator<Item = (AvatarId, &H)> {
        self.members
            .iter()
            .filter_map(|(id, m)| Some((*id, m.presence.reach()?)))
    }

    /// Handles of everyone connected here.
    pub fn handles(&self) -> impl Iterator<Item = &H> {
        self.members.values().filter_map(|m| m.presence.reach())
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.members.len()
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
            resume: None,
            password: None,
            moderator_token: None,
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
        r.insert(
            1,
            "ada".into(),
            None,
            body(),
            Presence::here((), 1, "t1".into()),
        );
        assert_eq!(
            r.admit(&hello("ADA", Some("s3cret"))),
            Err(RejectReason::BadName(NameProblem::Taken("ADA".into())))
        );
        assert!(matches!(
            r.admit(&hello("", Some("s3cret"))),
            Err(RejectReason::BadName(NameProblem::Empty))
        ));
        r.insert(
            2,
            "bob".into(),
            None,
            body(),
            Presence::here((), 2, "t2".into()),
        );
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
        r.insert(
            1,
            "a".into(),
            None,
            body(),
            Presence::here(10, 1, "t1".into()),
        );
        r.insert(
            2,
            "b".into(),
            None,
            body(),
            Presence::here(20, 2, "t2".into()),
        );
        r.insert(
            3,
            "c".into(),
            None,
            body(),
            Presence::here(30, 3, "t3".into()),
        );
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

    #[test]
    fn a_resume_token_brings_an_away_member_back_and_only_its_own_connection_removes_it() {
        let mut r: Roster<&str> = Roster::new(2, None).with_password(Some("pw".into()));
        let mut h = hello("ada", None);
        assert_eq!(r.admit(&h), Err(RejectReason::BadPassword));
        h.password = Some("pw".into());
        assert_eq!(r.admit(&h), Ok("ada".into()));
        r.insert(
            7,
            "ada".into(),
            None,
            body(),
            Presence::here("first", 1, "secret-7".into()),
        );
        r.insert(
            8,
            "bob".into(),
            None,
            body(),
            Presence::here("bob", 2, "secret-8".into()),
        );

        // Away: its connection dropped. The others no longer reach it, its
        // name and place stay taken.
        assert!(!r.set_away(7, 99), "not its connection");
        assert!(r.set_away(7, 1));
        assert!(r.away_since(7, 1));
        assert_eq!(r.handle(7), None);
        assert_eq!(r.others(8).count(), 0);
        assert!(matches!(r.admit(&h), Err(RejectReason::BadName(_))));

        let mut back = hello("whatever", None);
        back.resume = Some("secret-8x".into());
        assert_eq!(r.resumable(&back), None);
        back.resume = Some("secret-7".into());
        assert_eq!(r.resumable(&back), Some(7));
        assert_eq!(r.admit_resume(&back), Err(RejectReason::BadPassword));
        back.password = Some("pw".into());
        assert_eq!(r.admit_resume(&back), Ok(()));
        assert_eq!(
            r.resume(7, "second", 3, "secret-7b".into()),
            Some((Some("first"), true))
        );
        assert_eq!(r.handle(7), Some(&"second"));
        // The old connection's end is not the member's any more.
        assert!(!r.is_current(7, 1) && r.is_current(7, 3));
        assert!(!r.away_since(7, 1));
        // The used token is spent.
        assert_eq!(r.resumable(&back), None);
        back.resume = Some("secret-7b".into());
        assert_eq!(r.resumable(&back), Some(7));
    }

    #[test]
    fn a_member_elsewhere_is_listed_but_never_reached_held_or_resumed_here() {
        let mut r: Roster<&str> = Roster::new(4, None);
        r.insert(
            7,
            "ada".into(),
            None,
            body(),
            Presence::here("ada", 1, "secret-7".into()),
        );
        r.insert(9, "cy".into(), None, body(), Presence::Elsewhere);
        assert!(r.contains(9) && !r.is_here(9) && r.is_here(7));
        assert_eq!(r.handle(9), None);
        assert_eq!(r.handles().collect::<Vec<_>>(), vec![&"ada"]);
        assert_eq!(r.snapshot_except(7).len(), 1, "the others see it");
        // No connection of this host is its: it cannot be held away here,
        // and no token takes it over.
        assert!(!r.is_current(9, 0) && !r.set_away(9, 0) && !r.away_since(9, 0));
        assert_eq!(r.resume(9, "thief", 5, "x".into()), None);
        let mut h = hello("cy", None);
        h.resume = Some(String::new());
        assert_eq!(r.resumable(&h), None);
        // Its name is taken all the same.
        assert!(matches!(r.admit(&h), Err(RejectReason::BadName(_))));
    }

    #[test]
    fn a_member_moves_between_here_and_elsewhere_with_its_resume() {
        let mut r: Roster<u8> = Roster::new(10, None);
        r.insert(
            1,
            "a".into(),
            None,
            body(),
            Presence::here(7, 100, "t".into()),
        );
        r.insert(2, "b".into(), None, body(), Presence::Elsewhere);
        assert_eq!(r.current_conn(1), Some(100));
        assert_eq!(r.current_conn(2), None);
        // A member here that resumed on another host: elsewhere, its open
        // connection handed back to be closed.
        assert_eq!(r.send_elsewhere(1), Some((7, false)));
        assert!(!r.is_here(1) && r.contains(1));
        assert_eq!(r.send_elsewhere(1), None);
        assert_eq!(r.handle(1), None);
        // One of another host that resumed here: reached here, on its new
        // connection, with its new token.
        assert!(r.take_here(2, 9, 101, "u".into()));
        assert!(!r.take_here(2, 9, 101, "u".into()), "only from elsewhere");
        assert_eq!(r.handle(2), Some(&9));
        assert!(r.is_current(2, 101));
        let mut h = hello("b", None);
        h.resume = Some("u".into());
        assert_eq!(r.resumable(&h), Some(2));
        h.resume = Some("t".into());
        assert_eq!(r.resumable(&h), None);
        assert_eq!(r.member(2).map(|m| m.name), Some("b".to_string()));
    }

    #[test]
    fn a_member_kept_over_a_restart_resumes_with_its_token_and_the_store_keeps_only_its_hash() {
        let mut r: Roster<u8> = Roster::new(10, None);
        r.insert(
            1,
            "a".into(),
            None,
            body(),
            Presence::here(7, 100, "t1".into()),
        );
        let kept = r.kept();
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].1, token_sha256("t1"));
        assert_ne!(kept[0].1, "t1", "never the token itself");
        // After the restart: held, unreachable, resumable with the token.
        let mut r: Roster<u8> = Roster::new(10, None);
        let (m, sha) = kept.into_iter().next().unwrap();
        r.insert(
            m.id,
            m.name,
            None,
            body(),
            Presence::Restored { resume_sha256: sha },
        );
        assert!(r.is_here(1) && r.is_restored(1) && r.handle(1).is_none());
        let mut h = hello("a", None);
        h.resume = Some("t2".into());
        assert_eq!(r.resumable(&h), None, "another token");
        h.resume = Some("t1".into());
        assert_eq!(r.resumable(&h), Some(1));
        assert_eq!(r.resume(1, 8, 200, "t3".into()), Some((None, true)));
        assert!(!r.is_restored(1) && r.handle(1) == Some(&8));
        assert_eq!(r.kept()[0].1, token_sha256("t3"));
    }
}
