//! The zone's contents and their rules: chairs, tables, slideboards and
//! buttons, who sits where, and every object's version.
//!
//! Clients send intents, never state. [`Room::apply`] validates an intent
//! against the rules — the object exists, the chair is free, the sensor is
//! in range of the actor's (predicted) position, strokes are bounded — and
//! applies it, bumping the object's version, or refuses it with a reason a
//! person can read. The Zone actor calls it in one total order and persists
//! the result; this module knows no actors and no store.
//!
//! Who may clear strokes is the zone's rule ([`ClearRule`], the world
//! file's `[strokes] clear`): by default a member clears only the strokes
//! it drew itself (its avatar id is each stroke's author); a zone that says
//! `everyone` lets anyone clear a whole slide.

use std::collections::BTreeMap;

use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::chair::Chair;
use super::slideboard::{
    BoardAction, MAX_STROKE_POINTS, MAX_STROKES_PER_SLIDE, STROKE_WIDTH, Slide, Slideboard, Stroke,
};
use crate::state::AvatarId;

/// A table: a box standing on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub position: Vec3,
    pub orientation: Quat,
    /// Width (x), height (y), depth (z), metres.
    pub size: Vec3,
}

/// A free-standing button: a sensor and nothing else.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Button {
    pub position: Vec3,
    /// The way its face points (unit).
    pub normal: Vec3,
    /// How far away it may be touched (pointed at), metres.
    pub range_m: f32,
    pub label: String,
    /// Times it has been pressed.
    pub presses: u64,
}

/// The floor area of the zone, x and z, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub min: Vec2,
    pub max: Vec2,
    pub floor: f32,
}

impl Bounds {
    #[must_use]
    pub fn contains(&self, p: Vec3) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.z >= self.min.y && p.z <= self.max.y
    }
}

/// How far a touched point may lie from a sensor's centre, metres.
pub const SENSOR_RADIUS_M: f32 = 0.15;

/// Who acts, from where: the avatar's root as the zone predicts it now,
/// and its arms (for reach).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Actor {
    pub id: AvatarId,
    pub pos_world: Vec3,
    pub heading: f32,
    /// Shoulder height above the avatar's root, metres.
    pub shoulder_height: f32,
    /// Distance between the shoulders, metres.
    pub shoulder_width: f32,
    /// Shoulder to the palm's centre, metres (what a press needs).
    pub reach_m: f32,
}

impl Actor {
    /// An actor of average build (shoulders 1.42 m up and 0.36 m apart,
    /// 0.62 m from shoulder to palm).
    #[must_use]
    pub fn average(id: AvatarId, pos_world: Vec3, heading: f32) -> Self {
        Self {
            id,
            pos_world,
            heading,
            shoulder_height: 1.42,
            shoulder_width: 0.36,
            reach_m: 0.62,
        }
    }

    /// The shoulder nearer to `point`, in the world.
    #[must_use]
    pub fn shoulder_toward(&self, point: Vec3) -> Vec3 {
        let centre = self.pos_world + Vec3::Y * self.shoulder_height;
        let left =
            Vec3::new(self.heading.cos(), 0.0, -self.heading.sin()) * (self.shoulder_width / 2.0);
        let (a, b) = (centre + left, centre - left);
        if (a - point).length() <= (b - point).length() {
            a
        } else {
            b
        }
    }

    /// How far `point` is from the nearer shoulder.
    #[must_use]
    pub fn reach_to(&self, point: Vec3) -> f32 {
        (point - self.shoulder_toward(point)).length()
    }
}

/// Which slide to show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlideTo {
    Next,
    Prev,
    Index(u32),
}

/// What a client asks of the room.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intent {
    Slide {
        board: String,
        to: SlideTo,
    },
    Stroke {
        board: String,
        points: Vec<Vec2>,
        colour: [u8; 3],
        width: f32,
    },
    ClearStrokes {
        board: String,
    },
    /// Sit on this chair, or on the nearest free one within 3 m.
    Sit {
        chair: Option<String>,
    },
    Stand,
    /// Touch a sensor (`board.next`, `board.prev`, `board.clear`, or a
    /// button's id) at a point, with the surface normal there.
    Touch {
        sensor: String,
        point: Vec3,
        normal: Vec3,
    },
    /// Wave, nod or look: a gesture that changes no object.
    Express {
        gesture: Expression,
    },
    /// Replace the board's slides (a moderator's or the presenter's).
    Deck {
        board: String,
        slides: Vec<Slide>,
    },
}

/// Gestures of one's own, for everyone to see.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Expression {
    Wave,
    Nod,
    /// Head pitch (positive looks up) and yaw (positive looks left), degrees.
    Look {
        pitch_deg: f32,
        yaw_deg: f32,
    },
}

/// What an applied intent changed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Change {
    Slide {
        board: String,
        index: u32,
    },
    Stroke {
        board: String,
        slide: u32,
        stroke: Stroke,
    },
    /// Every stroke of the slide removed.
    Cleared {
        board: String,
        slide: u32,
    },
    Sat {
        chair: String,
        who: AvatarId,
    },
    Stood {
        chair: String,
        who: AvatarId,
    },
    Pressed {
        button: String,
        presses: u64,
    },
    /// A gesture only; no object changed.
    Expressed {
        who: AvatarId,
        expression: Expression,
    },
    /// The strokes `author` drew on the slide removed, the others' kept
    /// (a clear under [`ClearRule::Author`]).
    ClearedOwn {
        board: String,
        slide: u32,
        author: AvatarId,
    },
    /// The board's slides replaced; the first shown, no strokes.
    Deck {
        board: String,
        slides: Vec<Slide>,
    },
}

/// How the actor's avatar shows what it did, for every member's drone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gesture {
    /// Within reach: the hand to the point, palm against the normal.
    Press {
        point: Vec3,
        normal: Vec3,
    },
    /// In range, out of reach: the arm aims, a beam from the hand to here.
    Point {
        target: Vec3,
    },
    Sit {
        chair: String,
    },
    Stand {
        chair: String,
    },
    Express {
        expression: Expression,
    },
}

/// An intent the room applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Applied {
    pub actor: AvatarId,
    /// The object that changed, and its version after the change.
    pub object: String,
    pub version: u64,
    pub change: Change,
    pub gesture: Option<Gesture>,
}

/// Why an intent was refused; the room is unchanged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Refusal {
    #[error("there is no {kind} called '{id}' in this room")]
    Unknown { kind: String, id: String },
    #[error("'{sensor}' is {distance:.1} m away, beyond its range of {range:.1} m; walk closer")]
    OutOfRange {
        sensor: String,
        distance: f32,
        range: f32,
    },
    #[error("the point touched is {off:.2} m from '{sensor}'; touch the sensor itself")]
    OffSensor { sensor: String, off: f32 },
    #[error("chair '{chair}' is taken")]
    Taken { chair: String, by: AvatarId },
    #[error("already sitting on '{chair}'; stand first")]
    AlreadySitting { chair: String },
    #[error("not sitting")]
    NotSitting,
    #[error("no free chair within {within_m} m")]
    NoFreeChair { within_m: f32 },
    #[error("the board has {count} slides; slide {index} does not exist")]
    NoSuchSlide { index: u32, count: u32 },
    #[error("a stroke of {points} points is over the limit of {max}; split it")]
    StrokeTooLong { points: usize, max: usize },
    #[error("the slide holds {max} strokes already; clear it first")]
    TooManyStrokes { max: usize },
    #[error("bad stroke: {0}")]
    BadStroke(String),
    #[error("'{0}' is not a finite number")]
    NonFinite(String),
    #[error("the host could not keep the change ({0}); try again")]
    HostFailure(String),
    /// The host's disk refused the write (full, or failing): nothing
    /// changed, and the host keeps serving; the same intent may pass once
    /// the disk takes writes again.
    #[error("the host cannot keep changes now ({0}); nothing was changed: try again later")]
    StoreUnavailable(String),
    #[error(
        "the strokes on '{board}' are others': in this zone a stroke is cleared only by whoever drew it (a world file with [strokes] clear = \"everyone\" lets anyone clear a slide)"
    )]
    NotYourStrokes { board: String },
    /// Over one of the host's per-connection rate limits (protocol 13): the
    /// intent was dropped before the zone saw it. `limit` names the limit;
    /// the same intent sent again after `retry_after_ms` would pass it.
    #[error("{limit}; send it again in {retry_after_ms} ms or later")]
    RateLimited { limit: String, retry_after_ms: u64 },
    #[error("bad deck: {0}")]
    BadDeck(String),
    #[error("{0}")]
    NotPresenter(String),
}

/// Who may clear a slide's strokes (the world file's `[strokes] clear`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClearRule {
    /// A stroke is cleared only by its author (the avatar that drew it):
    /// a clear takes the clearer's own strokes off the slide and leaves
    /// everyone else's. The zone has no owner or presenter above its
    /// members (they share one session token), so nobody may clear others'.
    #[default]
    Author,
    /// Anyone may clear the whole slide.
    Everyone,
}

impl ClearRule {
    /// The world file's spelling.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            ClearRule::Author => "author",
            ClearRule::Everyone => "everyone",
        }
    }
}

/// How far "sit" looks for the nearest free chair, metres.
pub const SIT_SEARCH_M: f32 = 3.0;

/// Everything in a zone, and its shared state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    pub name: String,
    pub bounds: Bounds,
    pub chairs: BTreeMap<String, Chair>,
    pub tables: BTreeMap<String, Table>,
    pub boards: BTreeMap<String, Slideboard>,
    pub buttons: BTreeMap<String, Button>,
    /// Chair → who sits on it.
    pub seated: BTreeMap<String, AvatarId>,
    /// Every object's version (0 until it first changes).
    pub versions: BTreeMap<String, u64>,
    /// Who may clear strokes.
    #[serde(default)]
    pub clear: ClearRule,
    /// The acoustic places, in the file's order (`crate::places`).
    #[serde(default)]
    pub places: Vec<crate::places::Place>,
}

/// A sensor, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    pub id: String,
    pub position: Vec3,
    pub normal: Vec3,
    pub range_m: f32,
}

fn finite(name: &str, xs: &[f32]) -> Result<(), Refusal> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Refusal::NonFinite(name.to_string()))
    }
}

impl Room {
    /// The chair an avatar sits on.
    #[must_use]
    pub fn seat_of(&self, who: AvatarId) -> Option<&str> {
        self.seated
            .iter()
            .find(|(_, w)| **w == who)
            .map(|(c, _)| c.as_str())
    }

    /// The nearest free chair within `within_m` of `pos` (the paper's open
    /// problem: finding an object to use among many).
    #[must_use]
    pub fn nearest_free_chair(&self, pos: Vec3, within_m: f32) -> Option<&str> {
        self.chairs
            .iter()
            .filter(|(id, _)| !self.seated.contains_key(*id))
            .map(|(id, c)| (id, flat_distance(c.position, pos)))
            .filter(|(_, d)| *d <= within_m)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id.as_str())
    }

    /// Every sensor in the room.
    #[must_use]
    pub fn sensors(&self) -> Vec<Sensor> {
        let mut out = Vec::new();
        for (id, b) in &self.boards {
            for a in BoardAction::ALL {
                out.push(Sensor {
                    id: format!("{id}.{}", a.name()),
                    position: b.button_world(a),
                    normal: b.normal_world(),
                    range_m: b.range_of(a),
                });
            }
        }
        for (id, b) in &self.buttons {
            out.push(Sensor {
                id: id.clone(),
                position: b.position,
                normal: b.normal,
                range_m: b.range_m,
            });
        }
        out
    }

    #[must_use]
    pub fn sensor(&self, id: &str) -> Option<Sensor> {
        self.sensors().into_iter().find(|s| s.id == id)
    }

    /// Sensors an actor can press from where it stands (within arm's reach).
    #[must_use]
    pub fn sensors_within_reach(&self, actor: &Actor) -> Vec<Sensor> {
        self.sensors()
            .into_iter()
            .filter(|s| actor.reach_to(s.position) <= actor.reach_m)
            .collect()
    }

    fn bump(&mut self, object: &str) -> u64 {
        let v = self.versions.entry(object.to_string()).or_insert(0);
        *v += 1;
        *v
    }

    fn board_mut(&mut self, id: &str) -> Result<&mut Slideboard, Refusal> {
        self.boards.get_mut(id).ok_or_else(|| Refusal::Unknown {
            kind: "slideboard".into(),
            id: id.to_string(),
        })
    }

    /// Validates and applies one intent by `actor`.
    pub fn apply(&mut self, actor: &Actor, intent: &Intent) -> Result<Applied, Refusal> {
        let (object, change, gesture) = match intent {
            Intent::Slide { board, to } => (board.clone(), self.slide(board, *to)?, None),
            Intent::Stroke {
                board,
                points,
                colour,
                width,
            } => {
                let stroke = Stroke {
                    author: actor.id,
                    points: points.clone(),
                    colour: *colour,
                    width: *width,
                };
                (board.clone(), self.stroke(board, stroke)?, None)
            }
            Intent::ClearStrokes { board } => (board.clone(), self.clear(board, actor.id)?, None),
            Intent::Deck { board, slides } => (board.clone(), self.deck(board, slides)?, None),
            Intent::Sit { chair } => {
                if let Some(on) = self.seat_of(actor.id) {
                    return Err(Refusal::AlreadySitting { chair: on.into() });
                }
                let chair = match chair {
                    Some(c) => {
                        if !self.chairs.contains_key(c) {
                            return Err(Refusal::Unknown {
                                kind: "chair".into(),
                                id: c.clone(),
                            });
                        }
                        c.clone()
                    }
                    None => self
                        .nearest_free_chair(actor.pos_world, SIT_SEARCH_M)
                        .ok_or(Refusal::NoFreeChair {
                            within_m: SIT_SEARCH_M,
                        })?
                        .to_string(),
                };
                if let Some(by) = self.seated.get(&chair) {
                    return Err(Refusal::Taken { chair, by: *by });
                }
                self.seated.insert(chair.clone(), actor.id);
                let gesture = Gesture::Sit {
                    chair: chair.clone(),
                };
                let change = Change::Sat {
                    chair: chair.clone(),
                    who: actor.id,
                };
                (chair, change, Some(gesture))
            }
            Intent::Stand => {
                let chair = self
                    .seat_of(actor.id)
                    .ok_or(Refusal::NotSitting)?
                    .to_string();
                self.seated.remove(&chair);
                let change = Change::Stood {
                    chair: chair.clone(),
                    who: actor.id,
                };
                let gesture = Gesture::Stand {
                    chair: chair.clone(),
                };
                (chair, change, Some(gesture))
            }
            Intent::Touch {
                sensor,
                point,
                normal,
            } => self.touch(actor, sensor, *point, *normal)?,
            Intent::Express { gesture } => {
                if let Expression::Look { pitch_deg, yaw_deg } = gesture {
                    finite("look angles", &[*pitch_deg, *yaw_deg])?;
                    if pitch_deg.abs() > 90.0 || yaw_deg.abs() > 180.0 {
                        return Err(Refusal::BadStroke(
                            "look: pitch within ±90°, yaw within ±180°".into(),
                        ));
                    }
                }
                // Nothing to version or keep: a gesture for the drones.
                return Ok(Applied {
                    actor: actor.id,
                    object: format!("avatar:{}", actor.id),
                    version: 0,
                    change: Change::Expressed {
                        who: actor.id,
                        expression: *gesture,
                    },
                    gesture: Some(Gesture::Express {
                        expression: *gesture,
                    }),
                });
            }
        };
        let version = self.bump(&object);
        Ok(Applied {
            actor: actor.id,
            object,
            version,
            change,
            gesture,
        })
    }

    /// Applies a change that was applied before (replaying the store's
    /// log at start), without the rules; false when the room has no such
    /// object any more (the world file changed).
    pub fn redo(&mut self, applied: &Applied) -> bool {
        let ok = match &applied.change {
            Change::Slide { board, index } => match self.boards.get_mut(board) {
                Some(b) if (*index as usize) < b.slide_count() => {
                    b.current = *index as usize;
                    true
                }
                _ => false,
            },
            Change::Stroke {
                board,
                slide,
                stroke,
            } => self
                .slide_strokes(board, *slide)
                .map(|s| s.push(stroke.clone()))
                .is_some(),
            Change::Cleared { board, slide } => {
                self.slide_strokes(board, *slide).map(Vec::clear).is_some()
            }
            Change::Sat { chair, who } => {
                let known = self.chairs.contains_key(chair);
                if known {
                    self.seated.insert(chair.clone(), *who);
                }
                known
            }
            Change::Stood { chair, .. } => self.seated.remove(chair).is_some(),
            Change::Pressed { button, presses } => match self.buttons.get_mut(button) {
                Some(b) => {
                    b.presses = *presses;
                    true
                }
                None => false,
            },
            Change::Expressed { .. } => true,
            Change::ClearedOwn {
                board,
                slide,
                author,
            } => self
                .slide_strokes(board, *slide)
                .map(|s| s.retain(|k| k.author != *author))
                .is_some(),
            Change::Deck { board, slides } => self.redo_deck(board, slides),
        };
        if ok && applied.version > 0 {
            self.versions
                .insert(applied.object.clone(), applied.version);
        }
        ok
    }

    /// The strokes on `slide` of `board`, if both exist.
    fn slide_strokes(&mut self, board: &str, slide: u32) -> Option<&mut Vec<Stroke>> {
        self.boards
            .get_mut(board)
            .and_then(|b| b.strokes.get_mut(slide as usize))
    }

    fn slide(&mut self, board: &str, to: SlideTo) -> Result<Change, Refusal> {
        let b = self.board_mut(board)?;
        let count = b.slide_count();
        let index = match to {
            SlideTo::Next => (b.current + 1).min(count.saturating_sub(1)),
            SlideTo::Prev => b.current.saturating_sub(1),
            SlideTo::Index(i) if (i as usize) < count => i as usize,
            SlideTo::Index(index) => {
                return Err(Refusal::NoSuchSlide {
                    index,
                    count: count as u32,
                });
            }
        };
        b.current = index;
        Ok(Change::Slide {
            board: board.to_string(),
            index: index as u32,
        })
    }

    fn stroke(&mut self, board: &str, stroke: Stroke) -> Result<Change, Refusal> {
        if stroke.points.len() > MAX_STROKE_POINTS {
            return Err(Refusal::StrokeTooLong {
                points: stroke.points.len(),
                max: MAX_STROKE_POINTS,
            });
        }
        if stroke.points.len() < 2 {
            return Err(Refusal::BadStroke(
                "a stroke needs at least two points".into(),
            ));
        }
        let flat: Vec<f32> = stroke.points.iter().flat_map(|p| [p.x, p.y]).collect();
        finite("stroke points", &flat)?;
        finite("stroke width", &[stroke.width])?;
        if flat.iter().any(|x| !(0.0..=1.0).contains(x)) {
            return Err(Refusal::BadStroke(
                "points are board coordinates, each between 0 and 1".into(),
            ));
        }
        if !STROKE_WIDTH.contains(&stroke.width) {
            return Err(Refusal::BadStroke(format!(
                "width {} is outside {}..{}",
                stroke.width,
                STROKE_WIDTH.start(),
                STROKE_WIDTH.end()
            )));
        }
        let b = self.board_mut(board)?;
        let slide = b.current;
        let strokes = &mut b.strokes[slide];
        if strokes.len() >= MAX_STROKES_PER_SLIDE {
            return Err(Refusal::TooManyStrokes {
                max: MAX_STROKES_PER_SLIDE,
            });
        }
        strokes.push(stroke.clone());
        Ok(Change::Stroke {
            board: board.to_string(),
            slide: slide as u32,
            stroke,
        })
    }

    /// Clears the current slide as the zone's rule allows `who`: all of
    /// it, or only `who`'s own strokes (refused when the slide holds
    /// strokes and none is theirs, so that nobody thinks they cleared it).
    fn clear(&mut self, board: &str, who: AvatarId) -> Result<Change, Refusal> {
        let rule = self.clear;
        let b = self.board_mut(board)?;
        let slide = b.current;
        let strokes = &mut b.strokes[slide];
        match rule {
            ClearRule::Everyone => {
                strokes.clear();
                Ok(Change::Cleared {
                    board: board.to_string(),
                    slide: slide as u32,
                })
            }
            ClearRule::Author => {
                if !strokes.is_empty() && strokes.iter().all(|s| s.author != who) {
                    return Err(Refusal::NotYourStrokes {
                        board: board.to_string(),
                    });
                }
                strokes.retain(|s| s.author != who);
                Ok(Change::ClearedOwn {
                    board: board.to_string(),
                    slide: slide as u32,
                    author: who,
                })
            }
        }
    }

    fn touch(
        &mut self,
        actor: &Actor,
        sensor: &str,
        point: Vec3,
        normal: Vec3,
    ) -> Result<(String, Change, Option<Gesture>), Refusal> {
        finite("touch point", &point.to_array())?;
        finite("touch normal", &normal.to_array())?;
        let s = self.sensor(sensor).ok_or_else(|| Refusal::Unknown {
            kind: "sensor".into(),
            id: sensor.to_string(),
        })?;
        let off = (point - s.position).length();
        if off > SENSOR_RADIUS_M {
            return Err(Refusal::OffSensor {
                sensor: sensor.to_string(),
                off,
            });
        }
        let gesture = if actor.reach_to(point) <= actor.reach_m {
            Gesture::Press {
                point,
                normal: normal.try_normalize().unwrap_or(s.normal),
            }
        } else if flat_distance(point, actor.pos_world) <= s.range_m {
            Gesture::Point { target: point }
        } else {
            return Err(Refusal::OutOfRange {
                sensor: sensor.to_string(),
                distance: flat_distance(point, actor.pos_world),
                range: s.range_m,
            });
        };
        let (object, change) = match sensor.split_once('.') {
            Some((board, action)) if self.boards.contains_key(board) => {
                let change = match action {
                    "next" => self.slide(board, SlideTo::Next)?,
                    "prev" => self.slide(board, SlideTo::Prev)?,
                    _ => self.clear(board, actor.id)?,
                };
                (board.to_string(), change)
            }
            _ => {
                let b = self
                    .buttons
                    .get_mut(sensor)
                    .ok_or_else(|| Refusal::Unknown {
                        kind: "sensor".into(),
                        id: sensor.to_string(),
                    })?;
                b.presses += 1;
                let change = Change::Pressed {
                    button: sensor.to_string(),
                    presses: b.presses,
                };
                (sensor.to_string(), change)
            }
        };
        Ok((object, change, Some(gesture)))
    }
}

fn flat_distance(a: Vec3, b: Vec3) -> f32 {
    Vec2::new(a.x - b.x, a.z - b.z).length()
}
