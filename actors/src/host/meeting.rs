//! The meeting's rules, as plain logic: who is a moderator, the queue of
//! raised hands and the floor, who is muted (by a moderator, by
//! themselves), the lock, who was removed, each listener's own mix, and
//! each member's chat rate. [`Meeting::decide`] takes a member's act and
//! says what it changes ([`Effect`]) or why it is refused; the zone
//! (`host::zone::meeting`) does the rest (stores, tells, mixes). An act is
//! checked by its member's host ([`Meeting::check`]) and applied
//! ([`Meeting::apply`]) apart, so that in a cluster every host applies
//! the zone log's acts alike. Uses the `net` crate's meeting types and the
//! log's snapshot of the meeting.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};

use net::meeting::{MAX_VOLUME_PERCENT, check_chat};
use net::{MeetingAct, MeetingRefusal, MeetingState, MixSettings};
use world::AvatarId;

use crate::cluster::log::MeetingSnapshot;
use crate::host::roster::same_secret;

/// How many chat messages a member may send: a burst, and how many a
/// second it earns back afterwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChatLimits {
    pub burst: f64,
    pub per_s: f64,
}

impl Default for ChatLimits {
    /// Eight at once, two a second after: typing, pasting a few lines, not
    /// a flood.
    fn default() -> Self {
        Self {
            burst: 8.0,
            per_s: 2.0,
        }
    }
}

/// Moderation acts kept for `GET /stats` (the latest).
pub const ACTS_KEPT: usize = 100;

/// What an act changes, for the zone to carry out.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Store and send a chat message (to the room when `to` is `None`).
    Chat { to: Option<AvatarId>, text: String },
    /// The meeting's state changed: tell everyone; `voice` when who is
    /// muted changed (the mixer must hear of it).
    State { voice: bool },
    /// The sender's own mix changed.
    Mix,
    /// Remove `who` with `reason` (the state changed too).
    Remove { who: AvatarId, reason: String },
    /// End the meeting.
    End,
}

/// A meeting's settings: the moderator token (`--moderator-token`;
/// `None`: nobody moderates) and the chat's limits.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeetingConfig {
    pub moderator_token: Option<String>,
    pub chat_limits: ChatLimits,
}

/// One moderation act, for `GET /stats` and the log.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModerationAct {
    /// Milliseconds since the Unix epoch.
    pub time_ms: u64,
    pub by: AvatarId,
    pub act: String,
    pub who: Option<AvatarId>,
}

/// The meeting as a single host keeps it over a restart: the shared part
/// (as a cluster's snapshot has it, without the chat, which the store
/// keeps anyway) and each listener's own mix.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeptMeeting {
    pub shared: MeetingSnapshot,
    /// Each listener's speakers not at 100 %, as fractions.
    pub volumes: Vec<(AvatarId, Vec<(AvatarId, f32)>)>,
    pub ignored: Vec<(AvatarId, Vec<AvatarId>)>,
}

/// A member's chat allowance: a token bucket.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at_s: f64,
}

#[derive(Debug, Default)]
pub struct Meeting {
    moderator_token: Option<String>,
    chat_limits: ChatLimits,
    moderators: BTreeSet<AvatarId>,
    hands: Vec<AvatarId>,
    floor: Option<AvatarId>,
    muted: BTreeSet<AvatarId>,
    self_muted: BTreeSet<AvatarId>,
    locked: bool,
    ended: bool,
    /// Names and resume tokens of removed members, refused for the rest of
    /// the session.
    removed_names: HashMap<String, String>,
    removed_tokens: HashSet<String>,
    /// Removed members by id (a cluster's resume tokens name theirs).
    removed_ids: HashSet<AvatarId>,
    /// Each listener's volumes (fractions, not 1.0) and ignored speakers.
    volumes: BTreeMap<AvatarId, BTreeMap<AvatarId, f32>>,
    ignored: BTreeMap<AvatarId, BTreeSet<AvatarId>>,
    chat: HashMap<AvatarId, Bucket>,
    /// Members gone for good (until one comes back under its id, as a
    /// dead host's member may): an act of theirs still on its way through
    /// a cluster's log changes nothing.
    gone: HashSet<AvatarId>,
    notice: Option<String>,
    acts: std::collections::VecDeque<ModerationAct>,
}

impl Meeting {
    #[must_use]
    pub fn new(cfg: MeetingConfig) -> Self {
        Self {
            moderator_token: cfg.moderator_token.filter(|t| !t.is_empty()),
            chat_limits: cfg.chat_limits,
            ..Self::default()
        }
    }

    /// Is a hello's moderator token right? `Ok(true)`: a moderator;
    /// `Ok(false)`: none presented; `Err`: a wrong one.
    pub fn moderator_hello(&self, token: Option<&str>) -> Result<bool, ()> {
        match (token, &self.moderator_token) {
            (None, _) => Ok(false),
            (Some(t), Some(ours)) if same_secret(t, ours) => Ok(true),
            (Some(_), _) => Err(()),
        }
    }

    /// Why a hello may not come in, if it may not: removed (by name or by
    /// resume token), or a newcomer to a locked room (`resuming` is false).
    #[must_use]
    pub fn refuses(&self, name: &str, resume: Option<&str>, resuming: bool) -> Option<Refused> {
        if self.ended {
            return Some(Refused::Ended);
        }
        if let Some(r) = resume
            && self.removed_tokens.contains(r)
        {
            return Some(Refused::Removed(
                "a moderator removed this membership".into(),
            ));
        }
        if let Some(why) = self.removed_names.get(&name.to_lowercase()) {
            return Some(Refused::Removed(why.clone()));
        }
        if self.locked && !resuming {
            return Some(Refused::Locked(
                "a moderator locked it; ask them to unlock it".into(),
            ));
        }
        None
    }

    /// A member came in (a moderator or not).
    pub fn enter(&mut self, id: AvatarId, moderator: bool) {
        if moderator && !self.gone.contains(&id) {
            self.moderators.insert(id);
        }
    }

    /// A member came in (again): its acts count.
    pub fn back(&mut self, id: AvatarId) {
        self.gone.remove(&id);
    }

    /// Takes out of the hands, the floor, the moderators and the mutes
    /// everyone `present` says is not a member (a host of a cluster that
    /// started later replays acts of members who left before it heard of
    /// them). Answers whether anything changed.
    pub fn keep_present(&mut self, present: &dyn Fn(AvatarId) -> bool) -> bool {
        let before = (
            self.hands.len(),
            self.floor,
            self.moderators.len(),
            self.muted.len(),
        );
        self.hands.retain(|h| present(*h));
        self.floor = self.floor.filter(|f| present(*f));
        self.moderators.retain(|m| present(*m));
        self.muted.retain(|m| present(*m));
        before
            != (
                self.hands.len(),
                self.floor,
                self.moderators.len(),
                self.muted.len(),
            )
    }

    /// A member left, as its listener's own mix knows it: its volumes and
    /// ignores, and what others set for it, dropped; its chat allowance
    /// too. In a cluster the lists wait for its `Left` turn in the log.
    pub fn drop_mix(&mut self, id: AvatarId) {
        self.volumes.remove(&id);
        self.ignored.remove(&id);
        for v in self.volumes.values_mut() {
            v.remove(&id);
        }
        for i in self.ignored.values_mut() {
            i.remove(&id);
        }
        self.chat.remove(&id);
    }

    /// A member left for good: out of every list and every mix.
    pub fn leave(&mut self, id: AvatarId) -> bool {
        self.gone.insert(id);
        let had = self.moderators.remove(&id)
            | self.muted.remove(&id)
            | self.self_muted.remove(&id)
            | self.hands.contains(&id)
            | (self.floor == Some(id));
        self.hands.retain(|h| *h != id);
        if self.floor == Some(id) {
            self.floor = None;
        }
        self.drop_mix(id);
        had
    }

    #[must_use]
    pub fn is_moderator(&self, id: AvatarId) -> bool {
        self.moderators.contains(&id)
    }

    /// May `id` change a board's deck (upload slides)? A moderator may,
    /// and the presenter: the member who has the floor. In a meeting
    /// without a moderator token nobody moderates, so anyone may, as anyone
    /// may turn the slides. The refusal says whom to ask.
    pub fn may_present(&self, id: AvatarId) -> Result<(), String> {
        if self.moderator_token.is_none() || self.is_moderator(id) || self.floor == Some(id) {
            Ok(())
        } else {
            Err("only a moderator or the presenter (the member who has the floor) may change the slides; raise your hand and ask a moderator for the floor".into())
        }
    }

    /// Muted by a moderator (nobody hears them).
    #[must_use]
    pub fn muted(&self) -> Vec<AvatarId> {
        self.muted.iter().copied().collect()
    }

    /// The state everyone is shown.
    #[must_use]
    pub fn state(&self) -> MeetingState {
        MeetingState {
            hands: self.hands.clone(),
            floor: self.floor,
            moderators: self.moderators.iter().copied().collect(),
            muted: self.muted(),
            self_muted: self.self_muted.iter().copied().collect(),
            locked: self.locked,
            notice: self.notice.clone(),
        }
    }

    /// Listener `id`'s own mix settings.
    #[must_use]
    pub fn mix(&self, id: AvatarId) -> MixSettings {
        MixSettings {
            volumes: self
                .volumes
                .get(&id)
                .map(|v| v.iter().map(|(s, g)| (*s, g * 100.0)).collect())
                .unwrap_or_default(),
            ignored: self
                .ignored
                .get(&id)
                .map(|i| i.iter().copied().collect())
                .unwrap_or_default(),
        }
    }

    /// Listener `id`'s gains for the mixer: each speaker not at 1.0
    /// (ignored ones at 0).
    #[must_use]
    pub fn gains(&self, id: AvatarId) -> Vec<(AvatarId, f32)> {
        let mut g: BTreeMap<AvatarId, f32> = self.volumes.get(&id).cloned().unwrap_or_default();
        for s in self.ignored.get(&id).into_iter().flatten() {
            g.insert(*s, 0.0);
        }
        g.into_iter().collect()
    }

    /// The latest moderation acts, oldest first.
    #[must_use]
    pub fn acts(&self) -> Vec<ModerationAct> {
        self.acts.iter().cloned().collect()
    }

    /// The shared part of the meeting, for a snapshot of the zone's log
    /// (`chat`: the kept chat, which the store holds).
    #[must_use]
    pub fn snapshot(&self, chat: Vec<net::ChatMessage>) -> MeetingSnapshot {
        let mut removed_names: Vec<(String, String)> = self
            .removed_names
            .iter()
            .map(|(n, w)| (n.clone(), w.clone()))
            .collect();
        removed_names.sort();
        let mut removed_ids: Vec<AvatarId> = self.removed_ids.iter().copied().collect();
        removed_ids.sort_unstable();
        MeetingSnapshot {
            chat,
            hands: self.hands.clone(),
            floor: self.floor,
            moderators: self.moderators.iter().copied().collect(),
            muted: self.muted(),
            self_muted: self.self_muted.iter().copied().collect(),
            locked: self.locked,
            ended: self.ended,
            removed_names,
            removed_ids,
        }
    }

    /// What a single host keeps of the meeting over a restart.
    #[must_use]
    pub fn kept(&self) -> KeptMeeting {
        KeptMeeting {
            shared: self.snapshot(Vec::new()),
            volumes: self
                .volumes
                .iter()
                .map(|(l, v)| (*l, v.iter().map(|(s, g)| (*s, *g)).collect()))
                .collect(),
            ignored: self
                .ignored
                .iter()
                .map(|(l, i)| (*l, i.iter().copied().collect()))
                .collect(),
        }
    }

    /// Takes back what [`Meeting::kept`] kept, as the host starts again.
    pub fn restore_kept(&mut self, k: &KeptMeeting) {
        self.restore(&k.shared);
        self.volumes = k
            .volumes
            .iter()
            .map(|(l, v)| (*l, v.iter().copied().collect()))
            .collect();
        self.ignored = k
            .ignored
            .iter()
            .map(|(l, i)| (*l, i.iter().copied().collect()))
            .collect();
    }

    /// Every listener with a mix of its own.
    #[must_use]
    pub fn listeners(&self) -> Vec<AvatarId> {
        let mut l: BTreeSet<AvatarId> = self.volumes.keys().copied().collect();
        l.extend(self.ignored.keys().copied());
        l.into_iter().collect()
    }

    /// Takes the shared part of the meeting from a snapshot of the zone's
    /// log (as a host of a cluster starts).
    pub fn restore(&mut self, s: &MeetingSnapshot) {
        self.hands.clone_from(&s.hands);
        self.floor = s.floor;
        self.moderators = s.moderators.iter().copied().collect();
        self.muted = s.muted.iter().copied().collect();
        self.self_muted = s.self_muted.iter().copied().collect();
        self.locked = s.locked;
        self.ended = s.ended;
        self.removed_ids.extend(s.removed_ids.iter().copied());
        self.removed_names
            .extend(s.removed_names.iter().map(|(n, w)| (n.clone(), w.clone())));
    }

    /// Was member `id` removed?
    #[must_use]
    pub fn is_removed(&self, id: AvatarId) -> bool {
        self.removed_ids.contains(&id)
    }

    /// Keeps a removed member's resume token refused.
    pub fn refuse_token(&mut self, token: String) {
        self.removed_tokens.insert(token);
    }

    /// Member `by`'s act at `now_s` (a monotonic clock, seconds) and
    /// `time_ms` (the wall clock, for the record). `name` names a member
    /// of the meeting, `None` for one it does not have.
    pub fn decide(
        &mut self,
        by: AvatarId,
        act: &MeetingAct,
        name: &dyn Fn(AvatarId) -> Option<String>,
        now_s: f64,
        time_ms: u64,
    ) -> Result<Effect, MeetingRefusal> {
        let (me, their) = self.check(by, act, name, now_s)?;
        self.apply(by, act, (&me, their.as_deref()), name, time_ms)
    }

    /// What the actor's own host checks of an act before it is carried out
    /// (or, in a cluster, put in the zone's log): that a moderator's act
    /// comes from a moderator, that the member it is done to is here, the
    /// chat's text and rate, the values. Answers with the actor's name and
    /// the target's.
    pub fn check(
        &mut self,
        by: AvatarId,
        act: &MeetingAct,
        name: &dyn Fn(AvatarId) -> Option<String>,
        now_s: f64,
    ) -> Result<(String, Option<String>), MeetingRefusal> {
        if act.moderators_only() && !self.is_moderator(by) {
            return Err(MeetingRefusal::NotModerator {
                act: act.name().replace('_', " "),
            });
        }
        let their = match act.target() {
            Some(who) => Some(name(who).ok_or(MeetingRefusal::UnknownMember { id: who })?),
            None => None,
        };
        let me = name(by).unwrap_or_else(|| format!("member {by}"));
        match act {
            MeetingAct::Say { text } | MeetingAct::Tell { text, .. } => {
                check_chat(text)?;
                self.take_chat(by, now_s)?;
            }
            MeetingAct::Remove { who, .. } if *who == by => {
                return Err(MeetingRefusal::BadValue(
                    "a moderator cannot remove themself; leave instead".into(),
                ));
            }
            MeetingAct::Volume { who, percent } => {
                if !percent.is_finite() || !(0.0..=MAX_VOLUME_PERCENT).contains(percent) {
                    return Err(MeetingRefusal::BadValue(format!(
                        "a volume of {percent} %; use 0 to {MAX_VOLUME_PERCENT} %"
                    )));
                }
                self.not_self(by, *who)?;
            }
            MeetingAct::Ignore { who } => self.not_self(by, *who)?,
            _ => {}
        }
        Ok((me, their))
    }

    /// Carries out an act [`Meeting::check`] let through: `me` is the
    /// actor's name, `their` the target's (`name` names the member given
    /// the floor, in its notice). In a cluster every host applies the
    /// log's acts so, in the log's order, with the names the entry
    /// carries, so every host's meeting goes through the same changes.
    pub fn apply(
        &mut self,
        by: AvatarId,
        act: &MeetingAct,
        (me, their): (&str, Option<&str>),
        name: &dyn Fn(AvatarId) -> Option<String>,
        time_ms: u64,
    ) -> Result<Effect, MeetingRefusal> {
        // In a cluster the act of a member that has left since may still
        // come round in the log: its chat is delivered, nothing else done.
        let chat = matches!(act, MeetingAct::Say { .. } | MeetingAct::Tell { .. });
        if self.gone.contains(&by) && !chat {
            return Err(MeetingRefusal::UnknownMember { id: by });
        }
        if let MeetingAct::Mute { who } | MeetingAct::Unmute { who } = act
            && self.gone.contains(who)
        {
            return Err(MeetingRefusal::UnknownMember { id: *who });
        }
        let their = their.unwrap_or_default();
        let effect = match act {
            MeetingAct::Say { text } | MeetingAct::Tell { text, .. } => Effect::Chat {
                to: act.target(),
                text: text.clone(),
            },
            MeetingAct::Hand { up } => {
                let raised = self.hands.contains(&by);
                match (up, raised) {
                    (true, false) => self.hands.push(by),
                    (false, true) => self.hands.retain(|h| *h != by),
                    // Already so: nothing to tell.
                    _ => return Ok(Effect::State { voice: false }),
                }
                self.notice = Some(format!(
                    "{me} {} a hand",
                    if *up { "raised" } else { "lowered" }
                ));
                Effect::State { voice: false }
            }
            MeetingAct::Next => {
                if self.hands.is_empty() {
                    return Err(MeetingRefusal::NoHands);
                }
                let first = self.hands.remove(0);
                self.floor = Some(first);
                let n = name(first).unwrap_or_else(|| format!("member {first}"));
                self.notice = Some(format!("{me} gave the floor to {n}"));
                Effect::State { voice: false }
            }
            MeetingAct::Mute { who } => {
                self.muted.insert(*who);
                self.notice = Some(format!("{me} muted {their}"));
                Effect::State { voice: true }
            }
            MeetingAct::Unmute { who } => {
                self.muted.remove(who);
                self.notice = Some(format!("{me} lifted {their}'s mute"));
                Effect::State { voice: true }
            }
            MeetingAct::Remove { who, reason } => {
                let reason = if reason.trim().is_empty() {
                    format!("removed by {me}")
                } else {
                    format!("removed by {me}: {}", reason.trim())
                };
                self.removed_names
                    .insert(their.to_lowercase(), reason.clone());
                self.removed_ids.insert(*who);
                self.leave(*who);
                self.notice = Some(format!("{me} removed {their}"));
                Effect::Remove { who: *who, reason }
            }
            MeetingAct::Lock | MeetingAct::Unlock => {
                self.locked = matches!(act, MeetingAct::Lock);
                self.notice = Some(format!(
                    "{me} {} the meeting",
                    if self.locked { "locked" } else { "unlocked" }
                ));
                Effect::State { voice: false }
            }
            MeetingAct::End => {
                self.ended = true;
                self.notice = Some(format!("{me} ended the meeting"));
                Effect::End
            }
            MeetingAct::Volume { who, percent } => {
                let v = self.volumes.entry(by).or_default();
                if (*percent - 100.0).abs() < 1e-3 {
                    v.remove(who);
                } else {
                    v.insert(*who, percent / 100.0);
                }
                Effect::Mix
            }
            MeetingAct::Ignore { who } => {
                self.ignored.entry(by).or_default().insert(*who);
                Effect::Mix
            }
            MeetingAct::Unignore { who } => {
                self.ignored.entry(by).or_default().remove(who);
                Effect::Mix
            }
            MeetingAct::SelfMute { muted } => {
                if *muted {
                    self.self_muted.insert(by);
                } else {
                    self.self_muted.remove(&by);
                }
                self.notice = None;
                Effect::State { voice: false }
            }
        };
        if act.moderators_only() {
            if self.acts.len() >= ACTS_KEPT {
                self.acts.pop_front();
            }
            self.acts.push_back(ModerationAct {
                time_ms,
                by,
                act: act.name().to_string(),
                who: act.target(),
            });
        }
        Ok(effect)
    }

    fn not_self(&self, by: AvatarId, who: AvatarId) -> Result<(), MeetingRefusal> {
        if by == who {
            return Err(MeetingRefusal::BadValue(
                "that is you: your own voice is never in your mix".into(),
            ));
        }
        Ok(())
    }

    /// Takes one message from `by`'s chat allowance, or says when it has
    /// one again.
    fn take_chat(&mut self, by: AvatarId, now_s: f64) -> Result<(), MeetingRefusal> {
        let ChatLimits { burst, per_s } = self.chat_limits;
        let b = self.chat.entry(by).or_insert(Bucket {
            tokens: burst,
            at_s: now_s,
        });
        b.tokens = (b.tokens + (now_s - b.at_s).max(0.0) * per_s).min(burst);
        b.at_s = now_s;
        if b.tokens < 1.0 {
            let wait = (1.0 - b.tokens) / per_s.max(1e-9);
            return Err(MeetingRefusal::RateLimited {
                limit: format!("{burst} at once or {per_s} a second"),
                retry_after_ms: (wait * 1000.0).ceil().max(1.0) as u64,
            });
        }
        b.tokens -= 1.0;
        Ok(())
    }
}

/// Does `act` go through the zone's log in a cluster? Those the other
/// hosts' members see (chat, hands, the moderator's acts, a member's own
/// microphone off) do; a listener's own mix stays on its host.
#[must_use]
pub fn logged(act: &MeetingAct) -> bool {
    !matches!(
        act,
        MeetingAct::Volume { .. } | MeetingAct::Ignore { .. } | MeetingAct::Unignore { .. }
    )
}

/// Why a hello is refused by the meeting.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refused {
    Locked(String),
    Removed(String),
    Ended,
}

impl From<Refused> for net::RejectReason {
    fn from(r: Refused) -> Self {
        match r {
            Refused::Locked(why) => net::RejectReason::Locked(why),
            Refused::Removed(why) => net::RejectReason::Removed(why),
            Refused::Ended => net::RejectReason::Ended,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(id: AvatarId) -> Option<String> {
        ["", "ada", "bob", "cy"]
            .get(usize::try_from(id).ok()?)
            .filter(|n| !n.is_empty())
            .map(|n| (*n).to_string())
    }

    fn meeting() -> Meeting {
        let mut m = Meeting::new(MeetingConfig {
            moderator_token: Some("sesame".into()),
            chat_limits: ChatLimits::default(),
        });
        m.enter(1, true);
        m.enter(2, false);
        m.enter(3, false);
        m
    }

    fn act(m: &mut Meeting, by: AvatarId, a: MeetingAct) -> Result<Effect, MeetingRefusal> {
        m.decide(by, &a, &names, 0.0, 0)
    }

    #[test]
    fn a_gone_members_act_still_in_a_log_changes_nothing_and_absent_members_are_pruned() {
        let mut m = meeting();
        assert!(act(&mut m, 2, MeetingAct::Hand { up: true }).is_ok());
        m.leave(2);
        let late = m.apply(2, &MeetingAct::Hand { up: true }, ("bob", None), &names, 0);
        assert_eq!(late, Err(MeetingRefusal::UnknownMember { id: 2 }));
        let mute = m.apply(
            1,
            &MeetingAct::Mute { who: 2 },
            ("ada", Some("bob")),
            &names,
            0,
        );
        assert!(mute.is_err());
        assert!(m.state().hands.is_empty() && m.muted().is_empty());
        // A chat message of theirs is still delivered.
        let said = MeetingAct::Say { text: "bye".into() };
        assert!(m.apply(2, &said, ("bob", None), &names, 0).is_ok());
        // Back under its id (a dead host's member resuming): its acts count.
        m.back(2);
        assert!(act(&mut m, 2, MeetingAct::Hand { up: true }).is_ok());
        assert!(act(&mut m, 3, MeetingAct::Hand { up: true }).is_ok());
        assert!(m.keep_present(&|id| id != 2));
        assert_eq!(m.state().hands, vec![3]);
        assert_eq!(m.state().moderators, vec![1]);
        assert!(!m.keep_present(&|_| true));
    }

    #[test]
    fn what_a_single_host_keeps_of_the_meeting_over_a_restart_is_what_it_had() {
        let mut m = meeting();
        act(&mut m, 2, MeetingAct::Hand { up: true }).unwrap();
        act(&mut m, 1, MeetingAct::Mute { who: 3 }).unwrap();
        act(&mut m, 1, MeetingAct::Lock).unwrap();
        act(&mut m, 3, MeetingAct::SelfMute { muted: true }).unwrap();
        act(
            &mut m,
            2,
            MeetingAct::Volume {
                who: 1,
                percent: 50.0,
            },
        )
        .unwrap();
        act(&mut m, 2, MeetingAct::Ignore { who: 3 }).unwrap();
        let kept = m.kept();
        let json = serde_json::to_vec(&kept).unwrap();
        let mut again = Meeting::new(MeetingConfig::default());
        again.restore_kept(&serde_json::from_slice(&json).unwrap());
        let (a, b) = (m.state(), again.state());
        assert_eq!(
            (a.hands, a.moderators, a.muted, a.self_muted, a.locked),
            (b.hands, b.moderators, b.muted, b.self_muted, b.locked)
        );
        assert_eq!(again.mix(2), m.mix(2));
        assert_eq!(again.gains(2), m.gains(2));
        assert_eq!(again.listeners(), vec![2]);
    }

    #[test]
    fn the_moderator_token_makes_a_moderator_and_a_wrong_one_is_refused() {
        let m = Meeting::new(MeetingConfig {
            moderator_token: Some("sesame".into()),
            chat_limits: ChatLimits::default(),
        });
        assert_eq!(m.moderator_hello(Some("sesame")), Ok(true));
        assert_eq!(m.moderator_hello(None), Ok(false));
        assert_eq!(m.moderator_hello(Some("guess")), Err(()));
        assert_eq!(
            Meeting::new(MeetingConfig::default()).moderator_hello(Some("x")),
            Err(())
        );
    }

    #[test]
    fn a_moderator_or_the_presenter_may_change_the_slides_and_anyone_where_none_moderates() {
        let mut m = meeting();
        assert!(m.may_present(1).is_ok(), "the moderator");
        let e = m.may_present(3).unwrap_err();
        assert!(e.contains("only a moderator or the presenter"), "{e}");
        act(&mut m, 3, MeetingAct::Hand { up: true }).unwrap();
        act(&mut m, 1, MeetingAct::Next).unwrap();
        assert!(m.may_present(3).is_ok(), "the member with the floor");
        assert!(m.may_present(2).is_err());
        m.leave(3);
        assert!(m.may_present(3).is_err(), "gone, the floor with it");
        let open = Meeting::new(MeetingConfig::default());
        assert!(open.may_present(2).is_ok(), "nobody moderates");
    }

    #[test]
    fn hands_queue_in_order_and_next_gives_the_first_the_floor() {
        let mut m = meeting();
        for by in [3, 2, 1] {
            act(&mut m, by, MeetingAct::Hand { up: true }).unwrap();
        }
        // A second raise changes nothing.
        act(&mut m, 3, MeetingAct::Hand { up: true }).unwrap();
        assert_eq!(m.state().hands, [3, 2, 1]);
        let e = act(&mut m, 2, MeetingAct::Next).unwrap_err();
        assert!(matches!(e, MeetingRefusal::NotModerator { .. }), "{e}");
        act(&mut m, 1, MeetingAct::Next).unwrap();
        let s = m.state();
        assert_eq!((s.hands.as_slice(), s.floor), (&[2, 1][..], Some(3)));
        assert_eq!(s.notice.as_deref(), Some("ada gave the floor to cy"));
        act(&mut m, 2, MeetingAct::Hand { up: false }).unwrap();
        assert_eq!(m.state().hands, [1]);
        m.leave(1);
        m.leave(3);
        let s = m.state();
        assert!(s.hands.is_empty() && s.floor.is_none(), "{s:?}");
        assert_eq!(act(&mut m, 2, MeetingAct::Next).unwrap_err().to_string(), {
            // Nobody moderates now.
            MeetingRefusal::NotModerator { act: "next".into() }.to_string()
        });
    }

    #[test]
    fn only_a_moderator_mutes_and_only_a_moderator_lifts_it() {
        let mut m = meeting();
        let e = act(&mut m, 2, MeetingAct::Mute { who: 3 }).unwrap_err();
        assert!(e.to_string().contains("only a moderator may mute"), "{e}");
        // Not even oneself.
        assert!(act(&mut m, 2, MeetingAct::Mute { who: 2 }).is_err());
        assert_eq!(
            act(&mut m, 1, MeetingAct::Mute { who: 3 }),
            Ok(Effect::State { voice: true })
        );
        assert_eq!(m.muted(), [3]);
        assert!(act(&mut m, 3, MeetingAct::Unmute { who: 3 }).is_err());
        assert_eq!(m.muted(), [3]);
        act(&mut m, 1, MeetingAct::Unmute { who: 3 }).unwrap();
        assert!(m.muted().is_empty());
        assert_eq!(
            act(&mut m, 1, MeetingAct::Mute { who: 9 }),
            Err(MeetingRefusal::UnknownMember { id: 9 })
        );
        let acts = m.acts();
        assert_eq!(
            acts.iter().map(|a| a.act.as_str()).collect::<Vec<_>>(),
            ["mute", "unmute"]
        );
        assert_eq!((acts[0].by, acts[0].who), (1, Some(3)));
    }

    #[test]
    fn a_removed_member_and_its_token_stay_out_and_a_lock_keeps_only_newcomers_out() {
        let mut m = meeting();
        let e = act(
            &mut m,
            1,
            MeetingAct::Remove {
                who: 2,
                reason: "spam".into(),
            },
        )
        .unwrap();
        assert_eq!(
            e,
            Effect::Remove {
                who: 2,
                reason: "removed by ada: spam".into()
            }
        );
        m.refuse_token("tok".into());
        assert!(matches!(
            m.refuses("bob", None, false),
            Some(Refused::Removed(r)) if r.contains("spam")
        ));
        // Names are told apart as the roster does: whatever the case.
        assert!(matches!(
            m.refuses("BOB", None, false),
            Some(Refused::Removed(_))
        ));
        assert!(matches!(
            m.refuses("bobby", Some("tok"), true),
            Some(Refused::Removed(_))
        ));
        assert_eq!(m.refuses("dan", None, false), None);
        act(&mut m, 1, MeetingAct::Lock).unwrap();
        assert!(matches!(
            m.refuses("dan", None, false),
            Some(Refused::Locked(_))
        ));
        assert_eq!(m.refuses("cy", Some("cy's"), true), None);
        act(&mut m, 1, MeetingAct::Unlock).unwrap();
        assert_eq!(m.refuses("dan", None, false), None);
        assert_eq!(act(&mut m, 1, MeetingAct::End), Ok(Effect::End));
        assert_eq!(m.refuses("dan", None, false), Some(Refused::Ended));
    }

    #[test]
    fn each_listener_has_its_own_volumes_and_ignores() {
        let mut m = meeting();
        act(
            &mut m,
            2,
            MeetingAct::Volume {
                who: 3,
                percent: 50.0,
            },
        )
        .unwrap();
        act(&mut m, 2, MeetingAct::Ignore { who: 1 }).unwrap();
        assert_eq!(m.gains(2), [(1, 0.0), (3, 0.5)]);
        assert!(m.gains(3).is_empty(), "nobody else's mix changes");
        assert_eq!(m.mix(2).volumes, [(3, 50.0)]);
        for bad in [1e9, f32::NAN, -1.0, 200.5] {
            let e = act(
                &mut m,
                2,
                MeetingAct::Volume {
                    who: 3,
                    percent: bad,
                },
            )
            .unwrap_err();
            assert!(e.to_string().contains("0 to 200"), "{e}");
        }
        assert!(act(&mut m, 2, MeetingAct::Ignore { who: 2 }).is_err());
        act(&mut m, 2, MeetingAct::Unignore { who: 1 }).unwrap();
        act(
            &mut m,
            2,
            MeetingAct::Volume {
                who: 3,
                percent: 100.0,
            },
        )
        .unwrap();
        assert!(m.gains(2).is_empty());
        // A speaker who leaves leaves every mix.
        act(&mut m, 2, MeetingAct::Ignore { who: 3 }).unwrap();
        m.leave(3);
        assert!(m.gains(2).is_empty());
    }

    #[test]
    fn chat_is_checked_and_rate_limited_per_member() {
        let mut m = meeting();
        let say = |t: &str| MeetingAct::Say { text: t.into() };
        for _ in 0..ChatLimits::default().burst as usize {
            m.decide(2, &say("hi"), &names, 10.0, 0).unwrap();
        }
        let e = m.decide(2, &say("hi"), &names, 10.0, 0).unwrap_err();
        let MeetingRefusal::RateLimited { retry_after_ms, .. } = e else {
            panic!("{e:?}")
        };
        assert_eq!(retry_after_ms, 500);
        // Another member is not held up, and the first may again later.
        m.decide(3, &say("hi"), &names, 10.0, 0).unwrap();
        m.decide(2, &say("hi"), &names, 10.6, 0).unwrap();
        assert!(matches!(
            act(&mut m, 3, say(&"x".repeat(2001))),
            Err(MeetingRefusal::TooLong { .. })
        ));
        assert_eq!(
            act(
                &mut m,
                3,
                MeetingAct::Tell {
                    to: 1,
                    text: "psst".into()
                }
            ),
            Ok(Effect::Chat {
                to: Some(1),
                text: "psst".into()
            })
        );
        assert!(matches!(
            act(
                &mut m,
                3,
                MeetingAct::Tell {
                    to: 7,
                    text: "x".into()
                }
            ),
            Err(MeetingRefusal::UnknownMember { id: 7 })
        ));
    }
}
