//! Members of hosts that died, held for the resume window so that they may
//! come back to any host with their resume token, on their seat: the
//! table, its expiry, the names it keeps from newcomers, and which of the
//! zone's membership records nobody holds any more (the tidy sweep).
//! Plain code with its tests; uses `cluster::members` (the records) only.

use std::collections::BTreeMap;
use std::time::Duration;

use net::Member;
use world::AvatarId;
use world::objects::Actor as RoomActor;

use crate::cluster::members::{Mirror, Sweep, token_id};

/// A member whose host died, as it was when the host fell silent.
#[derive(Debug, Clone)]
pub(crate) struct Orphan {
    pub(crate) member: Member,
    /// As the rules saw it last (to stand it up if it does not come back).
    pub(crate) actor: RoomActor,
    pub(crate) host: String,
    /// Zone time (seconds) after which it is gone for good.
    pub(crate) until_s: f64,
}

/// The members of dead hosts held here.
#[derive(Debug, Default)]
pub(crate) struct Orphans(BTreeMap<AvatarId, Orphan>);

impl Orphans {
    /// Holds `o` until its `until_s`.
    pub(crate) fn hold(&mut self, o: Orphan) {
        self.0.insert(o.member.id, o);
    }

    /// Takes member `id` out (it came back, or joined from elsewhere).
    pub(crate) fn take(&mut self, id: AvatarId) -> Option<Orphan> {
        self.0.remove(&id)
    }

    #[must_use]
    pub(crate) fn contains(&self, id: AvatarId) -> bool {
        self.0.contains_key(&id)
    }

    #[must_use]
    pub(crate) fn member(&self, id: AvatarId) -> Option<&Member> {
        self.0.get(&id).map(|o| &o.member)
    }

    /// Those whose window has passed at zone time `now_s`, taken out.
    pub(crate) fn expire(&mut self, now_s: f64) -> Vec<Orphan> {
        let gone: Vec<AvatarId> = self
            .0
            .iter()
            .filter(|(_, o)| o.until_s <= now_s)
            .map(|(id, _)| *id)
            .collect();
        gone.into_iter()
            .filter_map(|id| self.0.remove(&id))
            .collect()
    }

    /// Is `name` (any case) that of an orphan held here other than
    /// `except`?
    #[must_use]
    pub(crate) fn holds_name(&self, name: &str, except: Option<AvatarId>) -> bool {
        let lower = name.to_lowercase();
        self.0
            .iter()
            .any(|(id, o)| Some(*id) != except && o.member.name.to_lowercase() == lower)
    }
}

/// Whether a new member must be refused `name`: a member of a dead host
/// may come back under it within the resume window, one held here or one
/// whose record says so (this host may have started after its host
/// died). Not when the hello's resume token (`resume`) names that member:
/// that is the member coming back (its token is checked when claimed).
#[must_use]
pub(crate) fn name_kept(
    name: &str,
    resume: Option<&str>,
    orphans: &Orphans,
    records: Option<&Mirror>,
    window: Duration,
    now_ms: u64,
) -> bool {
    let resuming = resume.and_then(token_id);
    orphans.holds_name(name, resuming)
        || records.is_some_and(|r| r.holds_name(name, resuming, window, now_ms))
}

/// The membership records to forget now, with the host each names: those
/// nobody holds — not this host's roster (`in_roster`), not its orphans,
/// not a live host — once they have stayed so for the sweep's linger.
pub(crate) fn tidy_due(
    records: &mut Mirror,
    sweep: &Sweep,
    in_roster: impl Fn(AvatarId) -> bool,
    orphans: &Orphans,
    live: impl Fn(&str) -> bool,
) -> Vec<(AvatarId, String)> {
    records.sweep(sweep, |id| in_roster(id) || orphans.contains(id), live)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::cluster::bus::tests::member;
    use crate::cluster::members::{Record, token};
    use glam::Vec3;

    pub(crate) fn orphan(id: AvatarId, name: &str, host: &str, until_s: f64) -> Orphan {
        Orphan {
            member: member(id, name),
            actor: RoomActor::average(id, Vec3::ZERO, 0.0),
            host: host.into(),
            until_s,
        }
    }

    #[test]
    fn orphans_expire_at_their_windows_end_and_not_before() {
        let mut o = Orphans::default();
        o.hold(orphan(1, "ada", "h1", 30.0));
        o.hold(orphan(2, "bob", "h1", 35.0));
        assert!(o.expire(29.9).is_empty());
        let gone: Vec<AvatarId> = o.expire(30.0).iter().map(|g| g.member.id).collect();
        assert_eq!(gone, vec![1]);
        assert!(!o.contains(1) && o.contains(2));
        // Taken back before its end: it never expires.
        assert_eq!(o.take(2).map(|g| g.host), Some("h1".to_string()));
        assert!(o.expire(100.0).is_empty());
    }

    #[test]
    fn a_name_is_kept_from_newcomers_but_not_from_its_member() {
        let window = Duration::from_secs(30);
        let mut o = Orphans::default();
        o.hold(orphan(7, "Ada", "h1", 30.0));
        assert!(name_kept("ada", None, &o, None, window, 0));
        assert!(name_kept("ADA", Some(&token(8)), &o, None, window, 0));
        assert!(
            !name_kept("ada", Some(&token(7)), &o, None, window, 0),
            "ada herself, coming back"
        );
        assert!(!name_kept("bob", None, &o, None, window, 0));
        // One this host never held, whose record says its host died: kept
        // for the rest of its window only.
        let mut records = Mirror::default();
        let mut r = Record::new("h2", &token(9), "Cy", None);
        r.orphaned_at_ms = Some(1_000_000);
        records.seen(9, Some(r));
        let empty = Orphans::default();
        assert!(name_kept(
            "cy",
            None,
            &empty,
            Some(&records),
            window,
            1_010_000
        ));
        assert!(!name_kept(
            "cy",
            None,
            &empty,
            Some(&records),
            window,
            1_030_000
        ));
        assert!(!name_kept(
            "cy",
            Some(&token(9)),
            &empty,
            Some(&records),
            window,
            1_010_000
        ));
    }

    #[test]
    fn a_record_nobody_holds_is_tidied_and_one_held_here_is_not() {
        let window = Duration::from_secs(30);
        let mut records = Mirror::default();
        // Each names a host that is not live, and none is orphaned.
        for (id, name) in [(1, "ada"), (2, "bob"), (3, "cy")] {
            records.seen(id, Some(Record::new("h9", &token(id), name, None)));
        }
        let mut orphans = Orphans::default();
        orphans.hold(orphan(2, "bob", "h9", 30.0));
        let in_roster = |id| id == 3;
        let live = |_: &str| false;
        let sweep = |now_ms| Sweep {
            now_ms,
            window,
            linger_ms: 3_000,
            me: "me",
            act: true,
            most: 64,
        };
        assert!(tidy_due(&mut records, &sweep(1_000_000), in_roster, &orphans, live).is_empty());
        // Lingered long enough: only the one neither the roster nor the
        // orphans hold is forgotten.
        assert_eq!(
            tidy_due(&mut records, &sweep(1_003_000), in_roster, &orphans, live),
            vec![(1, "h9".to_string())]
        );
        // The orphan's window passes here and it is let go: its record is
        // nobody's now, and is forgotten once it has lingered too.
        orphans.expire(30.0);
        assert!(tidy_due(&mut records, &sweep(1_004_000), in_roster, &orphans, live).is_empty());
        assert_eq!(
            tidy_due(&mut records, &sweep(1_007_000), in_roster, &orphans, live),
            vec![(2, "h9".to_string())]
        );
    }
}
