//! Acting on the room from the participant's side: intents out, outcomes
//! and changes in, the member's own copy of the room kept in the zone's
//! order, and the `join --script` timeline. Reaches the Client actor only
//! through a `Recipient<Act>`; uses `client::report`.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use actix::prelude::*;
use glam::Vec2;
use net::{IntentOutcome, MeetingAct, MeetingResult, Outcome};
use tokio::sync::oneshot;
use world::objects::{Applied, Expression, Gesture, Intent, Room, SlideTo};

use crate::client::report::{ActionReport, ChangeSeen, GestureSeen, Shared, tally};

fn gesture_name(g: &Gesture) -> &'static str {
    match g {
        Gesture::Press { .. } => "press",
        Gesture::Point { .. } => "point",
        Gesture::Sit { .. } => "sit",
        Gesture::Stand { .. } => "stand",
        Gesture::Express { expression } => match expression {
            Expression::Wave => "wave",
            Expression::Nod => "nod",
            Expression::Look { .. } => "look",
        },
    }
}

/// A change from the zone: into the member's room, and into the report.
pub(crate) fn changed(shared: &Shared, a: Applied) {
    let mut t = tally(shared);
    t.room.redo(&a);
    if !matches!(a.change, world::objects::Change::Expressed { .. }) {
        t.report.changes_seen.push(ChangeSeen {
            who: a.actor,
            object: a.object.clone(),
            version: a.version,
        });
    }
    if let Some(g) = &a.gesture {
        let seen = GestureSeen {
            t_s: t.started.elapsed().as_secs_f64(),
            who: a.actor,
            object: a.object.clone(),
            gesture: gesture_name(g).to_string(),
            version: a.version,
        };
        t.report.gestures_seen.push(seen);
    }
}

/// Intents awaiting their outcome.
#[derive(Debug)]
pub(crate) struct Pending {
    next: u32,
    /// Seq to the report's row, the caller, and when it was sent.
    waiting: HashMap<u32, (usize, oneshot::Sender<Outcome>, Instant)>,
    /// How long an intent may wait for its outcome.
    timeout: Duration,
}

impl Pending {
    /// Numbers an intent about to be sent and gives it a row of the
    /// report, `unanswered` until its outcome comes: its seq and row.
    pub(crate) fn number(&mut self, shared: &Shared, intent: &Intent) -> (u32, usize) {
        let seq = self.next;
        self.next = self.next.wrapping_add(1);
        let mut t = tally(shared);
        let t_s = t.started.elapsed().as_secs_f64();
        t.report.actions.push(ActionReport {
            t_s,
            intent: serde_json::to_value(intent).unwrap_or_default(),
            result: "unanswered".into(),
            object: None,
            version: None,
            reason: None,
        });
        (seq, t.report.actions.len() - 1)
    }

    /// The intent numbered `seq` went out: its outcome goes to `reply`.
    pub(crate) fn sent(&mut self, seq: u32, row: usize, reply: oneshot::Sender<Outcome>) {
        self.waiting.insert(seq, (row, reply, Instant::now()));
    }

    pub(crate) fn new(timeout: Duration) -> Self {
        Self {
            next: 0,
            waiting: HashMap::new(),
            timeout,
        }
    }

    /// Gives up on intents that have waited longer than the timeout: the
    /// host answers every intent it reads, but one it drops unread (over
    /// its message or byte rate, before decoding) or loses in a crash never
    /// gets an outcome. The report keeps each as `unanswered`, with why;
    /// the caller gets `None`.
    pub(crate) fn expire(&mut self, shared: &Shared, now: Instant) {
        let timeout = self.timeout;
        let late: Vec<u32> = self
            .waiting
            .iter()
            .filter(|(_, (_, _, at))| now.saturating_duration_since(*at) >= timeout)
            .map(|(seq, _)| *seq)
            .collect();
        if late.is_empty() {
            return;
        }
        let mut t = tally(shared);
        for seq in late {
            if let Some((row, _, _)) = self.waiting.remove(&seq)
                && let Some(a) = t.report.actions.get_mut(row)
            {
                a.reason = Some(format!(
                    "no outcome within {:.0} s (a host drops, unread, what comes over its message or byte rate)",
                    timeout.as_secs_f64()
                ));
            }
        }
    }

    /// Drops every intent still waiting: its connection is gone, so its
    /// outcome will not come (the report keeps it as "unanswered", and the
    /// caller gets `None`).
    pub(crate) fn forget(&mut self) {
        self.waiting.clear();
    }

    pub(crate) fn resolve(&mut self, shared: &Shared, o: IntentOutcome) {
        let Some((row, tx, _)) = self.waiting.remove(&o.seq) else {
            return;
        };
        if let Some(a) = tally(shared).report.actions.get_mut(row) {
            match &o.outcome {
                Outcome::Applied { object, version } => {
                    a.result = "applied".into();
                    a.object = Some(object.clone());
                    a.version = Some(*version);
                }
                Outcome::Refused { message, .. } => {
                    a.result = "refused".into();
                    a.reason = Some(message.clone());
                }
            }
        }
        let _ = tx.send(o.outcome);
    }
}

/// Send an intent; answers with its outcome (`None` if the connection
/// ended first).
#[derive(Message)]
#[rtype(result = "()")]
pub(crate) struct Act {
    pub(crate) intent: Intent,
    pub(crate) reply: oneshot::Sender<Outcome>,
}

/// Acting on the room and the meeting, from any task.
#[derive(Clone)]
pub struct Acts {
    addr: Recipient<Act>,
    meet: Recipient<crate::client::meet::Meet>,
    shared: Shared,
}

impl Acts {
    pub(crate) fn new(
        addr: Recipient<Act>,
        meet: Recipient<crate::client::meet::Meet>,
        shared: Shared,
    ) -> Self {
        Self { addr, meet, shared }
    }

    /// Sends a meeting act (chat, hand, moderation, one's own mix) and
    /// waits for its result (`None` if the connection ended first).
    pub async fn meet(&self, act: MeetingAct) -> Option<MeetingResult> {
        let (reply, rx) = oneshot::channel();
        self.meet
            .send(crate::client::meet::Meet { act, reply })
            .await
            .ok()?;
        rx.await.ok()
    }

    /// The avatar id of the member called `name`, as this member knows
    /// the others (ourselves included).
    #[must_use]
    pub fn member(&self, name: &str) -> Option<world::AvatarId> {
        let t = tally(&self.shared);
        if t.report.name == name {
            return Some(t.report.id);
        }
        t.peers
            .values()
            .filter(|p| p.present && p.name == name)
            .map(|p| p.id)
            .next()
    }

    /// Sends an intent and waits for its outcome (`None` if the connection
    /// ended first or no outcome came within [`crate::JoinOptions`]'
    /// `act_timeout`).
    pub async fn act(&self, intent: Intent) -> Option<Outcome> {
        let (reply, rx) = oneshot::channel();
        self.addr.send(Act { intent, reply }).await.ok()?;
        rx.await.ok()
    }

    /// The room as this member sees it now.
    #[must_use]
    pub fn room(&self) -> Room {
        tally(&self.shared).room.clone()
    }
}

/// One line of a `--script` timeline.
#[derive(Debug, Clone, PartialEq)]
pub enum ScriptAction {
    /// Ready to send.
    Intent(Intent),
    /// Touch a sensor: its point and normal are looked up in the room when
    /// the time comes.
    Touch(String),
    /// A meeting act; the member named (if any) is looked up when the time
    /// comes, and becomes the act's target.
    Meet {
        act: MeetingAct,
        name: Option<String>,
    },
}

/// `act` about member `id` instead.
fn aimed(act: MeetingAct, id: world::AvatarId) -> MeetingAct {
    match act {
        MeetingAct::Tell { text, .. } => MeetingAct::Tell { to: id, text },
        MeetingAct::Mute { .. } => MeetingAct::Mute { who: id },
        MeetingAct::Unmute { .. } => MeetingAct::Unmute { who: id },
        MeetingAct::Remove { reason, .. } => MeetingAct::Remove { who: id, reason },
        MeetingAct::Volume { percent, .. } => MeetingAct::Volume { who: id, percent },
        MeetingAct::Ignore { .. } => MeetingAct::Ignore { who: id },
        MeetingAct::Unignore { .. } => MeetingAct::Unignore { who: id },
        other => other,
    }
}

/// The meeting acts of a script line: `verb` with its words `args`, and
/// `rest`, the line after the verb as written (a chat text keeps its
/// spacing). `None` when `verb` is no meeting act.
fn meeting_action(verb: &str, args: &[&str], rest: &str) -> Option<Result<ScriptAction, String>> {
    let named = |act: MeetingAct, name: &str| ScriptAction::Meet {
        act,
        name: Some(name.to_string()),
    };
    let plain = |act: MeetingAct| ScriptAction::Meet { act, name: None };
    let after_name = |name: &str| rest[rest.find(name).unwrap_or(0) + name.len()..].trim();
    Some(Ok(match (verb, args) {
        ("say", [_, ..]) => plain(MeetingAct::Say {
            text: rest.to_string(),
        }),
        ("tell", [name, _, ..]) => named(
            MeetingAct::Tell {
                to: 0,
                text: after_name(name).to_string(),
            },
            name,
        ),
        ("hand", ["up"]) => plain(MeetingAct::Hand { up: true }),
        ("hand", ["down"]) => plain(MeetingAct::Hand { up: false }),
        ("next", []) => plain(MeetingAct::Next),
        ("mute", []) => plain(MeetingAct::SelfMute { muted: true }),
        ("unmute", []) => plain(MeetingAct::SelfMute { muted: false }),
        ("mute", [name]) => named(MeetingAct::Mute { who: 0 }, name),
        ("unmute", [name]) => named(MeetingAct::Unmute { who: 0 }, name),
        ("remove", [name, ..]) => named(
            MeetingAct::Remove {
                who: 0,
                reason: after_name(name).to_string(),
            },
            name,
        ),
        ("lock", []) => plain(MeetingAct::Lock),
        ("unlock", []) => plain(MeetingAct::Unlock),
        ("end", []) => plain(MeetingAct::End),
        ("volume", [name, percent]) => {
            let Some(p) = percent
                .trim_end_matches('%')
                .parse::<f32>()
                .ok()
                .filter(|p| p.is_finite() && (0.0..=net::meeting::MAX_VOLUME_PERCENT).contains(p))
            else {
                return Some(Err(format!(
                    "volume takes a percent from 0 to 200, not '{percent}'"
                )));
            };
            named(MeetingAct::Volume { who: 0, percent: p }, name)
        }
        ("ignore", [name]) => named(MeetingAct::Ignore { who: 0 }, name),
        ("unignore", [name]) => named(MeetingAct::Unignore { who: 0 }, name),
        _ => return None,
    }))
}

impl ScriptAction {
    /// The intent to send, given the room as it is now.
    pub fn resolve(&self, room: &Room) -> Result<Intent, String> {
        match self {
            ScriptAction::Intent(i) => Ok(i.clone()),
            ScriptAction::Meet { .. } => Err("a meeting act is no intent on the room".to_string()),
            ScriptAction::Touch(sensor) => {
                let s = room
                    .sensor(sensor)
                    .ok_or_else(|| format!("the room has no sensor '{sensor}'"))?;
                Ok(Intent::Touch {
                    sensor: sensor.clone(),
                    point: s.position,
                    normal: s.normal,
                })
            }
        }
    }
}

/// Parses a script: one action a line, `SECONDS ACTION [ARGS]`, `#` starts a
/// comment. The board is the room's first slideboard unless named
/// (`slide next` or `slide board2 next`).
pub fn parse_script(text: &str, board: &str) -> Result<Vec<(f64, ScriptAction)>, String> {
    let mut out = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let at = |why: String| format!("line {}: {why} in '{}'", n + 1, raw.trim());
        let mut words = line.split_whitespace();
        let t: f64 = words
            .next()
            .and_then(|w| w.parse().ok())
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| at("a line starts with the time in seconds".into()))?;
        let verb = words
            .next()
            .ok_or_else(|| at("no action after the time".into()))?;
        let args: Vec<&str> = words.collect();
        // The line after the verb, as written.
        let rest = line[line.find(verb).unwrap_or(0) + verb.len()..].trim();
        if let Some(action) = meeting_action(verb, &args, rest) {
            out.push((t, action.map_err(at)?));
            continue;
        }
        let num = |s: &str| -> Result<f32, String> {
            s.parse::<f32>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| at(format!("'{s}' is not a number")))
        };
        let action = match (verb, args.as_slice()) {
            ("sit", []) => Intent::Sit { chair: None }.into(),
            ("sit", [chair]) => Intent::Sit {
                chair: Some((*chair).to_string()),
            }
            .into(),
            ("stand", []) => Intent::Stand.into(),
            ("wave", []) => Intent::Express {
                gesture: Expression::Wave,
            }
            .into(),
            ("nod", []) => Intent::Express {
                gesture: Expression::Nod,
            }
            .into(),
            ("look", [p, y]) => Intent::Express {
                gesture: Expression::Look {
                    pitch_deg: num(p)?,
                    yaw_deg: num(y)?,
                },
            }
            .into(),
            ("touch", [sensor]) => ScriptAction::Touch((*sensor).to_string()),
            ("slide", rest) if !rest.is_empty() && rest.len() <= 2 => {
                let (b, to) = if rest.len() == 2 {
                    (rest[0], rest[1])
                } else {
                    (board, rest[0])
                };
                let to = match to {
                    "next" => SlideTo::Next,
                    "prev" => SlideTo::Prev,
                    n => SlideTo::Index(
                        n.parse::<u32>()
                            .map_err(|_| {
                                at(format!("slide takes next, prev or a number, not '{n}'"))
                            })?
                            .saturating_sub(1),
                    ),
                };
                Intent::Slide {
                    board: b.to_string(),
                    to,
                }
                .into()
            }
            ("stroke", points) if points.len() >= 2 => {
                let pts = points
                    .iter()
                    .map(|p| {
                        let (x, y) = p
                            .split_once(',')
                            .ok_or_else(|| at(format!("stroke points are x,y pairs, not '{p}'")))?;
                        Ok(Vec2::new(num(x)?, num(y)?))
                    })
                    .collect::<Result<Vec<_>, String>>()?;
                Intent::Stroke {
                    board: board.to_string(),
                    points: pts,
                    colour: [20, 20, 200],
                    width: 0.005,
                }
                .into()
            }
            _ => {
                return Err(at(format!(
                    "unknown action '{verb}' (or wrong arguments); use sit [CHAIR], stand, wave, nod, look PITCH YAW, touch OBJECT.SENSOR, stroke x,y x,y ..., slide next|prev|N, say TEXT, tell NAME TEXT, hand up|down, next, mute [NAME], unmute [NAME], remove NAME REASON, lock, unlock, end, volume NAME PERCENT, ignore NAME, unignore NAME"
                )));
            }
        };
        out.push((t, action));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

impl From<Intent> for ScriptAction {
    fn from(i: Intent) -> Self {
        ScriptAction::Intent(i)
    }
}

/// Runs a script against the room from `start`, in order.
pub async fn run_script(acts: Acts, script: Vec<(f64, ScriptAction)>, start: Instant) {
    for (t, action) in script {
        tokio::time::sleep_until((start + std::time::Duration::from_secs_f64(t)).into()).await;
        if let ScriptAction::Meet { act, name } = action {
            let act = match name {
                None => act,
                Some(name) => match acts.member(&name) {
                    Some(id) => aimed(act, id),
                    None => {
                        tally(&acts.shared)
                            .report
                            .errors
                            .push(format!("script: nobody called '{name}' is here"));
                        continue;
                    }
                },
            };
            acts.meet(act).await;
            continue;
        }
        match action.resolve(&acts.room()) {
            Ok(intent) => {
                acts.act(intent).await;
            }
            Err(why) => {
                tally(&acts.shared)
                    .report
                    .errors
                    .push(format!("script: {why}"));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_parse_every_action_and_say_what_is_wrong() {
        let s = parse_script(
            "# a comment\n1.5 slide next\n0.5 sit\n2 sit chair3 # trailing\n3 stand\n4 wave\n4.5 nod\n5 look 10 -20\n6 touch board.next\n7 stroke 0.1,0.1 0.9,0.9\n8 slide 2\n",
            "board",
        )
        .unwrap();
        assert_eq!(s.len(), 10);
        assert_eq!(s[0], (0.5, Intent::Sit { chair: None }.into()));
        assert_eq!(
            s[1].1,
            Intent::Slide {
                board: "board".into(),
                to: SlideTo::Next
            }
            .into()
        );
        assert_eq!(
            s[9].1,
            Intent::Slide {
                board: "board".into(),
                to: SlideTo::Index(1)
            }
            .into()
        );
        assert_eq!(s[7].1, ScriptAction::Touch("board.next".into()));
        for (bad, says) in [
            ("x slide next", "starts with the time"),
            ("1 dance", "unknown action 'dance'"),
            ("1 stroke 0.1 0.2", "x,y pairs"),
            ("1 look up 3", "'up' is not a number"),
            ("1 slide sideways", "next, prev or a number"),
        ] {
            let e = parse_script(bad, "board").unwrap_err();
            assert!(e.contains("line 1") && e.contains(says), "{e}");
        }
    }

    #[test]
    fn scripts_parse_the_meeting_acts() {
        let s = parse_script(
            "1 say hello   there, all\n2 tell bob  psst: a secret\n3 hand up\n4 hand down\n5 next\n6 mute\n6.5 mute bob\n7 unmute bob\n8 remove bob spamming the room\n9 lock\n10 unlock\n11 volume bob 50%\n12 ignore bob\n13 unignore bob\n14 end\n",
            "board",
        )
        .unwrap();
        assert_eq!(s.len(), 15);
        let meet = |i: usize| match &s[i].1 {
            ScriptAction::Meet { act, name } => (act.clone(), name.clone()),
            other => panic!("{other:?}"),
        };
        assert_eq!(
            meet(0),
            (
                MeetingAct::Say {
                    text: "hello   there, all".into()
                },
                None
            )
        );
        assert_eq!(
            meet(1),
            (
                MeetingAct::Tell {
                    to: 0,
                    text: "psst: a secret".into()
                },
                Some("bob".into())
            )
        );
        assert_eq!(meet(5).0, MeetingAct::SelfMute { muted: true });
        assert_eq!(meet(6), (MeetingAct::Mute { who: 0 }, Some("bob".into())));
        assert_eq!(
            aimed(meet(8).0, 7),
            MeetingAct::Remove {
                who: 7,
                reason: "spamming the room".into()
            }
        );
        assert_eq!(
            aimed(meet(11).0, 7),
            MeetingAct::Volume {
                who: 7,
                percent: 50.0
            }
        );
        assert_eq!(meet(14).0, MeetingAct::End);
        for (bad, says) in [
            ("1 volume bob loud", "0 to 200"),
            ("1 volume bob 1e9", "0 to 200"),
            ("1 hand sideways", "unknown action 'hand'"),
            ("1 say", "unknown action 'say'"),
        ] {
            let e = parse_script(bad, "board").unwrap_err();
            assert!(e.contains("line 1") && e.contains(says), "{e}");
        }
    }

    #[test]
    fn touches_resolve_against_the_room() {
        let room = world::scene::conference_room();
        let i = ScriptAction::Touch("board.next".into())
            .resolve(&room)
            .unwrap();
        assert!(matches!(i, Intent::Touch { .. }));
        assert!(ScriptAction::Touch("nope.x".into()).resolve(&room).is_err());
    }
}
