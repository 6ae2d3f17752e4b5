//! Interest management: which members hear of which avatars, and how often,
//! so that a member's traffic grows with its neighbours and not with the
//! room (issue 8, "Load").
//!
//! Three distance bands, measured on the floor between the receiver and the
//! avatar:
//!
//! - within `near_m`, every update, at once;
//! - out to `radius_m`, at most one update per `far_interval_s`: the latest
//!   one held back goes out when the interval is up ([`Relay::due`], which
//!   the zone asks every few tens of milliseconds), so a far avatar never
//!   keeps showing an old state;
//! - beyond `radius_m`, nothing.
//!
//! A change of motion (a start or a stop: what animation works from) goes
//! to everyone in range with the state that makes it, never held for the
//! interval ([`Relay::fanout`] tells the zone which receivers must have it
//! at once and which with their next write), and an avatar that comes
//! into range is sent its latest state straight away. A member that has not yet said where it
//! is hears everyone, as it did before it had a place. The Zone actor feeds
//! a [`Relay`] every update and, a few times a second, every drone's
//! position, and sends what it answers; this module knows nothing of
//! sessions or messages.

use std::collections::HashMap;

use glam::{Vec2, Vec3};

use crate::state::{AvatarId, AvatarState, MotionState};

/// A zone's interest settings (`[interest]` in the world file).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interest {
    /// Full rate within this distance, metres.
    pub near_m: f32,
    /// Nothing of avatars farther than this, metres.
    pub radius_m: f32,
    /// Between `near_m` and `radius_m`, at most one update per this many
    /// seconds.
    pub far_interval_s: f32,
}

impl Default for Interest {
    /// 8 m (a meeting's circle, and where voice is clearly heard), 40 m,
    /// two updates a second in between.
    fn default() -> Self {
        Self {
            near_m: 8.0,
            radius_m: 40.0,
            far_interval_s: 0.5,
        }
    }
}

impl Interest {
    /// Checks the settings make sense; the error says which and how to fix
    /// it.
    pub fn check(&self) -> Result<(), String> {
        let Interest {
            near_m,
            radius_m,
            far_interval_s,
        } = *self;
        if !(near_m.is_finite() && radius_m.is_finite() && far_interval_s.is_finite()) {
            return Err("near_m, radius_m and far_interval_s must be finite numbers".into());
        }
        if near_m < 0.0 || far_interval_s < 0.0 {
            return Err("near_m and far_interval_s must not be negative".into());
        }
        if radius_m < near_m {
            return Err(format!(
                "radius_m ({radius_m} m) must be at least near_m ({near_m} m)"
            ));
        }
        Ok(())
    }
}

/// Where a position stands on the floor (the plane the bands are measured
/// on).
#[must_use]
pub fn floor(p: Vec3) -> Vec2 {
    Vec2::new(p.x, p.z)
}

/// The members of `places` (each with where it stands on the floor) within
/// `near_m` of `pos_world`, `from` itself left out: those that get `from`'s
/// state at once. The near band of [`Relay::update`], for a thread that
/// relays from a copy of the places instead of the relay itself.
pub fn near_band(
    places: &[(AvatarId, Vec2)],
    from: AvatarId,
    pos_world: Vec3,
    near_m: f32,
) -> impl Iterator<Item = AvatarId> + '_ {
    let here = floor(pos_world);
    places
        .iter()
        .filter(move |(id, p)| *id != from && p.distance(here) <= near_m)
        .map(|(id, _)| *id)
}

#[derive(Debug, Default)]
struct Seen {
    /// Where it stands on the floor now, as last told (by a state or by the
    /// zone's drone); `None` before its first state.
    pos: Option<Vec2>,
    /// Where it stood at the previous tick, to tell who came into range.
    pos_at_tick: Option<Vec2>,
    motion: Option<MotionState>,
    /// When its far band last had its latest state (zone seconds).
    far_sent_s: f64,
    /// Its latest state has not yet gone to every receiver in range.
    held: bool,
    /// Who has its latest state (sorted), while `held`.
    got_latest: Vec<AvatarId>,
}

/// Who gets a state now, by how soon ([`Relay::fanout`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Fanout {
    /// At once: within `near_m`, and the unplaced.
    pub now: Vec<AvatarId>,
    /// In the far band, the interval up or the motion changed: soon, not
    /// necessarily at once.
    pub far: Vec<AvatarId>,
}

/// Who should hear of whom: the plain-code half of the zone's relay.
#[derive(Debug)]
pub struct Relay {
    cfg: Interest,
    members: HashMap<AvatarId, Seen>,
}

impl Relay {
    #[must_use]
    pub fn new(cfg: Interest) -> Self {
        Self {
            cfg,
            members: HashMap::new(),
        }
    }

    #[must_use]
    pub fn interest(&self) -> &Interest {
        &self.cfg
    }

    pub fn join(&mut self, id: AvatarId) {
        self.members.entry(id).or_default();
    }

    pub fn leave(&mut self, id: AvatarId) {
        self.members.remove(&id);
    }

    /// Where a member stands on the floor, if it has said.
    #[must_use]
    pub fn position(&self, id: AvatarId) -> Option<Vec2> {
        self.members.get(&id)?.pos
    }

    /// Whether `to` hears of `about` at all: both placed and within the
    /// radius, or either not placed yet.
    #[must_use]
    pub fn hears(&self, to: AvatarId, about: AvatarId) -> bool {
        match (self.position(to), self.position(about)) {
            (Some(a), Some(b)) => a.distance(b) <= self.cfg.radius_m,
            _ => true,
        }
    }

    /// A member's new state at zone time `now_s`: who gets it now (never
    /// `from` itself). Those in the far band whose interval is not up get
    /// it from [`Relay::due`] when it is.
    pub fn update(&mut self, from: AvatarId, state: &AvatarState, now_s: f64) -> Vec<AvatarId> {
        self.update_sent(from, state, now_s, &[])
    }

    /// [`Relay::update`] for a state that `sent` (sorted) have had already
    /// (the near band as the sender's session thread saw it,
    /// [`near_band`]): who else gets it now. `sent` count as having it, so
    /// a held state does not go to them again.
    pub fn update_sent(
        &mut self,
        from: AvatarId,
        state: &AvatarState,
        now_s: f64,
        sent: &[AvatarId],
    ) -> Vec<AvatarId> {
        let Fanout { mut now, far } = self.fanout(from, state, now_s, sent);
        now.extend(far);
        now
    }

    /// [`Relay::update_sent`], told apart by how soon each must have it:
    /// [`Fanout::now`], at once (the near band, and those not yet placed);
    /// [`Fanout::far`], the far band, whose interval is up or to whom this
    /// is a start or a stop: theirs may wait some tens of milliseconds for
    /// the receiver's next write (their drones predict from the state's own
    /// time, and across half a second between updates anyway).
    pub fn fanout(
        &mut self,
        from: AvatarId,
        state: &AvatarState,
        now_s: f64,
        sent: &[AvatarId],
    ) -> Fanout {
        let cfg = self.cfg;
        let Some(me) = self.members.get_mut(&from) else {
            return Fanout::default();
        };
        let pos = floor(state.pos_world);
        let urgent = me.motion != Some(state.motion);
        me.motion = Some(state.motion);
        me.pos = Some(pos);
        let all = urgent || now_s - me.far_sent_s >= f64::from(cfg.far_interval_s);
        let mut out = Fanout::default();
        let mut far_left = false;
        for (id, other) in &self.members {
            if *id == from || sent.binary_search(id).is_ok() {
                continue;
            }
            let Some(p) = other.pos else {
                out.now.push(*id);
                continue;
            };
            let d = p.distance(pos);
            if d <= cfg.near_m {
                out.now.push(*id);
            } else if d <= cfg.radius_m {
                if all {
                    out.far.push(*id);
                } else {
                    far_left = true;
                }
            }
        }
        let me = self.members.get_mut(&from).expect("looked up above");
        if all {
            me.far_sent_s = now_s;
        }
        me.held = far_left;
        me.got_latest.clear();
        if far_left {
            me.got_latest.extend_from_slice(&out.now);
            me.got_latest.extend_from_slice(sent);
            me.got_latest.sort_unstable();
        }
        out
    }

    /// The zone's periodic pass at `now_s`, with where every drone stands
    /// now: returns `(to, about)` for each avatar that came into someone's
    /// range since the last pass (both ways), whose latest state `to`
    /// should get now. Held states are [`Relay::due`]'s.
    pub fn tick(
        &mut self,
        positions: impl IntoIterator<Item = (AvatarId, Vec3)>,
    ) -> Vec<(AvatarId, AvatarId)> {
        for (id, p) in positions {
            if let Some(m) = self.members.get_mut(&id)
                && m.pos.is_some()
            {
                m.pos = Some(floor(p));
            }
        }
        let cfg = self.cfg;
        let placed: Vec<(AvatarId, Vec2, Option<Vec2>)> = self
            .members
            .iter()
            .filter_map(|(id, m)| Some((*id, m.pos?, m.pos_at_tick)))
            .collect();
        let mut out = Vec::new();
        // Came into range: was out at the last tick (both placed), is in now.
        for (i, (a, pa, qa)) in placed.iter().enumerate() {
            for (b, pb, qb) in &placed[i + 1..] {
                let (Some(qa), Some(qb)) = (qa, qb) else {
                    continue;
                };
                if pa.distance(*pb) <= cfg.radius_m && qa.distance(*qb) > cfg.radius_m {
                    out.push((*a, *b));
                    out.push((*b, *a));
                }
            }
        }
        // Those get the latest state now: a held one is not theirs to wait
        // for.
        for (to, about) in &out {
            if let Some(m) = self.members.get_mut(about)
                && m.held
                && let Err(i) = m.got_latest.binary_search(to)
            {
                m.got_latest.insert(i, *to);
            }
        }
        for m in self.members.values_mut() {
            m.pos_at_tick = m.pos;
        }
        out
    }

    /// Held states whose interval is up at `now_s`: `(to, about)` for each
    /// receiver in range that lacks `about`'s latest state.
    ///
    /// The zone asks often (every few tens of milliseconds), so each held
    /// state goes out soon after its own interval is up. Asked only at
    /// [`Relay::tick`]'s pace, every interval up since the last pass went
    /// out in one burst — nine in ten of the states a full room relays,
    /// four times a second — and the near band's states, due at once,
    /// waited behind it in the zone, the writers and the receivers.
    pub fn due(&mut self, now_s: f64) -> Vec<(AvatarId, AvatarId)> {
        let cfg = self.cfg;
        let ready: Vec<(AvatarId, Vec2)> = self
            .members
            .iter()
            .filter(|(_, m)| m.held && now_s - m.far_sent_s >= f64::from(cfg.far_interval_s))
            .filter_map(|(id, m)| Some((*id, m.pos?)))
            .collect();
        let mut out = Vec::new();
        for (about, pa) in ready {
            for (to, other) in &self.members {
                if *to != about
                    && other.pos.is_some_and(|pb| pa.distance(pb) <= cfg.radius_m)
                    && self.members[&about].got_latest.binary_search(to).is_err()
                {
                    out.push((*to, about));
                }
            }
            let m = self.members.get_mut(&about).expect("ready members exist");
            m.held = false;
            m.got_latest.clear();
            m.far_sent_s = now_s;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f32, motion: MotionState) -> AvatarState {
        AvatarState {
            pos_world: Vec3::new(x, 0.0, 0.0),
            motion,
            ..AvatarState::default()
        }
    }

    fn still(x: f32) -> AvatarState {
        at(x, MotionState::Still)
    }

    /// Members 1 (origin, the sender), 2 near, 3 in the far band, 4 beyond
    /// the radius, all placed.
    fn room() -> Relay {
        let mut r = Relay::new(Interest {
            near_m: 5.0,
            radius_m: 20.0,
            far_interval_s: 1.0,
        });
        for (id, x) in [(1, 0.0), (2, 3.0), (3, 10.0), (4, 30.0)] {
            r.join(id);
            r.update(id, &still(x), 0.0);
        }
        r.tick([]);
        r
    }

    fn sorted<T: Ord>(mut v: Vec<T>) -> Vec<T> {
        v.sort_unstable();
        v
    }

    #[test]
    fn near_hear_everything_far_band_is_capped_beyond_radius_nothing() {
        let mut r = room();
        // Still → still is no change of motion; the far band's interval
        // (from t = 0) is not up.
        assert_eq!(r.update(1, &still(0.1), 0.2), [2]);
        assert_eq!(r.update(1, &still(0.2), 0.4), [2]);
        // The held state goes to the far band once the interval is up, not
        // before; never beyond the radius.
        assert!(r.due(0.5).is_empty());
        assert_eq!(r.due(1.0), [(3, 1)]);
        assert!(r.due(1.5).is_empty(), "sent once");
        // After the interval, an update goes to the whole range at once.
        assert_eq!(sorted(r.update(1, &still(0.3), 2.1)), [2, 3]);
        assert!(r.due(2.5).is_empty());
        assert!(r.hears(3, 1) && !r.hears(4, 1) && !r.hears(1, 4));
    }

    #[test]
    fn the_far_band_may_wait_for_its_share_of_a_state() {
        let mut r = room();
        let f = |now: &[AvatarId], far: &[AvatarId]| Fanout {
            now: now.to_vec(),
            far: far.to_vec(),
        };
        assert_eq!(r.fanout(1, &still(0.1), 0.2, &[]), f(&[2], &[]));
        // The interval up: the far band's share may wait.
        assert_eq!(r.fanout(1, &still(0.2), 1.2, &[]), f(&[2], &[3]));
        // A start goes to the whole range, the far band's share with the
        // far band's next write, and starts the interval again.
        assert_eq!(
            r.fanout(1, &at(0.3, MotionState::Walking), 1.3, &[]),
            f(&[2], &[3])
        );
        assert_eq!(
            r.fanout(1, &at(0.4, MotionState::Walking), 1.4, &[]),
            f(&[2], &[])
        );
        assert_eq!(r.due(2.2), []);
        assert_eq!(r.due(2.4), [(3, 1)]);
        // Told apart, the same members as `update_sent` answers.
        let mut twin = room();
        for (t, x) in [(0.2, 0.1), (1.2, 0.2), (2.4, 0.4), (2.6, 0.5)] {
            let Fanout { mut now, far } = r.fanout(2, &still(x + 3.0), t, &[1]);
            now.extend(far);
            assert_eq!(
                sorted(now),
                sorted(twin.update_sent(2, &still(x + 3.0), t, &[1]))
            );
        }
    }

    #[test]
    fn starts_and_stops_reach_the_whole_range_at_once() {
        let mut r = room();
        assert_eq!(r.update(1, &still(0.1), 0.2), [2]);
        assert_eq!(
            sorted(r.update(1, &at(0.2, MotionState::Walking), 0.3)),
            [2, 3]
        );
        assert_eq!(r.update(1, &at(0.3, MotionState::Walking), 0.4), [2]);
        assert_eq!(sorted(r.update(1, &still(0.4), 0.5)), [2, 3]);
        // The stop itself was sent to all: nothing held back.
        assert!(r.due(2.0).is_empty());
    }

    #[test]
    fn coming_into_range_brings_a_fresh_state_both_ways() {
        let mut r = room();
        // 4 walks from 30 m to 15 m: now within the radius of 1 and 2 (3
        // was at the radius already, 20 m away).
        let drones = [(4, Vec3::new(15.0, 0.0, 0.0))];
        let mut got = r.tick(drones);
        got.sort_unstable();
        assert_eq!(got, [(1, 4), (2, 4), (4, 1), (4, 2)]);
        // Once in range, no repeat.
        assert!(r.tick(drones).is_empty());
        // Out and in again: fresh again.
        r.tick([(4, Vec3::new(50.0, 0.0, 0.0))]);
        assert!(r.tick([(4, Vec3::new(50.0, 0.0, 0.0))]).is_empty());
        // Back at 19 m on the other side: in range of 1 only.
        let mut got = r.tick([(4, Vec3::new(-19.0, 0.0, 0.0))]);
        got.sort_unstable();
        assert_eq!(got, [(1, 4), (4, 1)]);
    }

    #[test]
    fn an_unplaced_member_hears_everyone_and_no_flood_follows_its_first_state() {
        let mut r = room();
        r.join(9);
        assert!(r.update(4, &still(30.1), 0.3).contains(&9));
        assert!(r.hears(9, 4) && r.hears(4, 9));
        assert!(!r.update(9, &still(0.0), 0.4).contains(&4));
        // Its first tick placed is not a "came into range" for anyone.
        assert!(
            r.tick([])
                .iter()
                .chain(&r.due(0.5))
                .all(|(to, about)| *to != 9 && *about != 9)
        );
    }

    #[test]
    fn leavers_are_forgotten_and_held_states_skip_those_who_have_them() {
        let mut r = room();
        r.update(1, &still(0.1), 0.2);
        r.leave(3);
        assert!(r.due(1.0).is_empty(), "3 left; 2 had it already");
        assert_eq!(r.update(3, &still(1.0), 1.1), Vec::<AvatarId>::new());
        assert_eq!(r.position(3), None);
    }

    #[test]
    fn a_held_state_skips_who_came_into_range_and_got_it_then() {
        let mut r = room();
        // 1's state is held for 3 (far band, interval not up).
        assert_eq!(r.update(1, &still(0.1), 0.2), [2]);
        // 4 comes into 1's range: it gets 1's latest state at once...
        assert_eq!(
            sorted(r.tick([(4, Vec3::new(15.0, 0.0, 0.0))])),
            [(1, 4), (2, 4), (4, 1), (4, 2)]
        );
        // ...and not again when the held one goes to the far band.
        assert_eq!(r.due(1.0), [(3, 1)]);
    }

    #[test]
    fn held_states_go_out_when_their_own_interval_is_up() {
        let mut r = room();
        // 1's interval runs from 0.0 (its first state, in `room`); 3's
        // from its start at 0.3, which went to all.
        assert_eq!(r.update(1, &still(0.1), 0.2), [2]);
        let walk = |x| at(x, MotionState::Walking);
        assert_eq!(sorted(r.update(3, &walk(10.0), 0.3)), [1, 2, 4]);
        assert_eq!(r.update(3, &walk(10.1), 0.5), Vec::<AvatarId>::new());
        assert_eq!(r.due(1.0), [(3, 1)], "1's interval is up, 3's not");
        assert!(r.due(1.2).is_empty());
        assert_eq!(sorted(r.due(1.3)), [(1, 3), (2, 3), (4, 3)]);
    }

    #[test]
    fn the_near_band_decided_elsewhere_is_not_sent_again_nor_held_for() {
        let mut r = room();
        let places: Vec<(AvatarId, Vec2)> = [(1, 0.0), (2, 3.0), (3, 10.0), (4, 30.0)]
            .map(|(id, x)| (id, Vec2::new(x, 0.0)))
            .to_vec();
        let near: Vec<AvatarId> = near_band(&places, 1, Vec3::new(0.1, 0.0, 0.0), 5.0).collect();
        assert_eq!(
            near,
            [2],
            "the sender itself is left out, and so are 3 and 4"
        );
        // 2 has it: nobody else is due it now, and the held state goes to 3
        // alone when the interval is up.
        assert!(r.update_sent(1, &still(0.1), 0.2, &near).is_empty());
        assert_eq!(r.due(1.0), [(3, 1)]);
        // A start goes to the whole range at once, less who has it.
        assert_eq!(
            r.update_sent(1, &at(0.2, MotionState::Walking), 1.1, &near),
            [3]
        );
        // One the session took for near and the zone for far (their views
        // of where it stands differ a little) has it: not held for it.
        assert!(
            r.update_sent(1, &at(0.3, MotionState::Walking), 1.2, &[2, 3])
                .is_empty()
        );
        assert!(r.due(3.0).is_empty());
    }

    #[test]
    fn settings_are_checked() {
        assert!(Interest::default().check().is_ok());
        let bad = Interest {
            near_m: 10.0,
            radius_m: 5.0,
            far_interval_s: 1.0,
        };
        assert!(bad.check().unwrap_err().contains("radius_m"));
        let nan = Interest {
            far_interval_s: f32::NAN,
            ..Interest::default()
        };
        assert!(nan.check().is_err());
    }
}
