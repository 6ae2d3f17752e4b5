//! The world file (TOML): a zone's bounds and the objects in it, and the
//! built-in conference room.
//!
//! A bad file is refused with the file, the line and what is wrong, before
//! a host starts serving. Format (all optional but the name):
//!
//! ```toml
//! name = "Room"
//! password = "..."    # every hello must carry it (a top-level key: before
//!                     # the first table, or TOML puts it inside that table)
//! moderators = "..."  # the moderator token: a hello with it moderates
//!                     # (top-level too; `host --moderator-token` wins)
//! [bounds]            # min = [x, z], max = [x, z], floor = y
//! [[chair]]           # id, position, heading_deg, scale, seat_height, arms,
//!                     # or the paper's boxes: seat / back / left_arm / right_arm
//!                     # = { centre = [..], half_size = [..] } in the chair's frame
//! [[table]]           # id, position, heading_deg, size = [w, h, d]
//! [[slideboard]]      # id, position, heading_deg, size = [w, h], bottom, button_range,
//!                     # ranges = { next = 6.0, prev = 6.0, clear = 2.0 } (per button)
//! [[slideboard.slide]]# title, bullets = [...], image = "file.png"
//!                     # (on the board: slides = ["deck/01.png", …], image
//!                     # slides after the text ones; paths relative to
//!                     # this file; PNG or JPEG, checked at load: slides)
//! [[button]]          # id, position, normal, range, label
//! [interest]          # near_m, radius_m, far_interval_s: who hears of whom
//!                     # and how often (crate::interest)
//! [strokes]           # clear = "author" (default: each clears its own)
//!                     # or "everyone" (anyone clears a slide)
//! [[place]]           # id, kind = booth | table | stage | quiet, a box
//!                     # min = [x, z], max = [x, z] or a circle center = [x, z],
//!                     # radius; leak_db (booth), level_db (table, stage),
//!                     # reach_m (stage): crate::places
//! ```

use std::collections::BTreeMap;
use std::ops::Range;

use glam::{Quat, Vec2, Vec3};
use serde::Deserialize;
use toml::Spanned;

use crate::interest::Interest;
use crate::objects::chair::Chair;
use crate::objects::room::{Bounds, Button, Room, Table};
use crate::objects::slideboard::{Slide, Slideboard};

mod slides;
pub use slides::{SlideImage, read_image};

/// The conference room a host serves when given no world file.
pub const CONFERENCE_ROOM: &str = include_str!("../assets/conference_room.toml");

/// A world file that cannot be used: where, and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{}: {message}", .line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SceneError {
    pub file: String,
    pub line: Option<usize>,
    pub message: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRoom {
    name: String,
    #[serde(default)]
    bounds: Option<FileBounds>,
    #[serde(default)]
    chair: Vec<FileChair>,
    #[serde(default)]
    table: Vec<FileTable>,
    #[serde(default)]
    slideboard: Vec<FileBoard>,
    #[serde(default)]
    button: Vec<FileButton>,
    #[serde(default)]
    interest: Option<FileInterest>,
    #[serde(default)]
    password: Option<Spanned<String>>,
    #[serde(default)]
    moderators: Option<Spanned<String>>,
    #[serde(default)]
    strokes: Option<FileStrokes>,
    #[serde(default)]
    place: Vec<crate::places::FilePlace>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileStrokes {
    #[serde(default)]
    clear: crate::objects::room::ClearRule,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileInterest {
    near_m: Option<f32>,
    radius_m: Option<f32>,
    far_interval_s: Option<f32>,
}

/// A world file's zone: its contents, and the zone's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub room: Room,
    pub interest: Interest,
    /// The zone's password: kept apart from the room, which every member
    /// is sent.
    pub password: Option<String>,
    /// The meeting's moderator token (`moderators = "..."`), kept apart
    /// from the room likewise.
    pub moderators: Option<String>,
    /// The checked images the boards' slides name by hash, for the host to
    /// keep and serve.
    pub images: Vec<SlideImage>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileBounds {
    min: [f32; 2],
    max: [f32; 2],
    #[serde(default)]
    floor: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileChair {
    id: Spanned<String>,
    position: [f32; 3],
    #[serde(default)]
    heading_deg: f32,
    #[serde(default = "one")]
    scale: f32,
    #[serde(default = "seat_height")]
    seat_height: f32,
    #[serde(default = "yes")]
    arms: bool,
    /// The paper's affordance boxes, overriding the preset's.
    #[serde(default)]
    seat: Option<FileBox>,
    #[serde(default)]
    back: Option<FileBox>,
    #[serde(default)]
    left_arm: Option<FileBox>,
    #[serde(default)]
    right_arm: Option<FileBox>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileBox {
    centre: [f32; 3],
    half_size: [f32; 3],
}

impl FileBox {
    fn to_box(&self) -> crate::objects::chair::Box3 {
        crate::objects::chair::Box3 {
            centre: Vec3::from(self.centre),
            half_size: Vec3::from(self.half_size),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileTable {
    id: Spanned<String>,
    position: [f32; 3],
    #[serde(default)]
    heading_deg: f32,
    size: [f32; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileBoard {
    id: Spanned<String>,
    position: [f32; 3],
    #[serde(default)]
    heading_deg: f32,
    size: [f32; 2],
    #[serde(default = "board_bottom")]
    bottom: f32,
    #[serde(default = "board_range")]
    button_range: f32,
    #[serde(default)]
    ranges: BTreeMap<String, f32>,
    #[serde(default)]
    slide: Vec<Slide>,
    /// Image files, one slide each (`slides`).
    #[serde(default)]
    slides: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileButton {
    id: Spanned<String>,
    position: [f32; 3],
    normal: [f32; 3],
    range: f32,
    #[serde(default)]
    label: String,
}

fn one() -> f32 {
    1.0
}
fn yes() -> bool {
    true
}
fn seat_height() -> f32 {
    0.45
}
fn board_bottom() -> f32 {
    0.8
}
fn board_range() -> f32 {
    6.0
}

fn line_of(text: &str, span: Range<usize>) -> usize {
    text[..span.start.min(text.len())].matches('\n').count() + 1
}

/// Parses a world file's text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Room, SceneError> {
    parse_world(text, file).map(|w| w.room)
}

/// Parses a world file's text, the zone's settings included.
pub fn parse_world(text: &str, file: &str) -> Result<World, SceneError> {
    let raw: FileRoom = toml::from_str(text).map_err(|e| SceneError {
        file: file.to_string(),
        line: e.span().map(|s| line_of(text, s)),
        message: e.message().to_string(),
    })?;
    let err = |span: Option<Range<usize>>, message: String| SceneError {
        file: file.to_string(),
        line: span.map(|s| line_of(text, s)),
        message,
    };
    let bounds = raw.bounds.map_or(
        Bounds {
            min: Vec2::splat(-10.0),
            max: Vec2::splat(10.0),
            floor: 0.0,
        },
        |b| Bounds {
            min: Vec2::from(b.min),
            max: Vec2::from(b.max),
            floor: b.floor,
        },
    );
    if !(bounds.min.x < bounds.max.x && bounds.min.y < bounds.max.y) {
        return Err(err(
            None,
            "bounds: min must be below max on both axes".into(),
        ));
    }
    let mut ids: BTreeMap<String, Range<usize>> = BTreeMap::new();
    let mut claim = |id: &Spanned<String>| -> Result<String, SceneError> {
        let name = id.get_ref().clone();
        if name.is_empty() || name.contains('.') || name.chars().any(char::is_whitespace) {
            return Err(err(
                Some(id.span()),
                format!("id '{name}' must be a non-empty word without dots or spaces"),
            ));
        }
        if let Some(first) = ids.get(&name) {
            return Err(err(
                Some(id.span()),
                format!(
                    "id '{name}' is used twice (first on line {})",
                    line_of(text, first.clone())
                ),
            ));
        }
        ids.insert(name.clone(), id.span());
        Ok(name)
    };
    let inside = |what: &str, id: &Spanned<String>, p: [f32; 3]| -> Result<Vec3, SceneError> {
        let v = Vec3::from(p);
        if !v.is_finite() {
            return Err(err(
                Some(id.span()),
                format!("{what} '{}' has a non-finite position", id.get_ref()),
            ));
        }
        if !bounds.contains(v) {
            return Err(err(
                Some(id.span()),
                format!(
                    "{what} '{}' at {v} lies outside the room's bounds",
                    id.get_ref()
                ),
            ));
        }
        Ok(v)
    };
    let yaw = |deg: f32| Quat::from_rotation_y(deg.to_radians());
    let interest = match &raw.interest {
        None => Interest::default(),
        Some(f) => {
            let d = Interest::default();
            let i = Interest {
                near_m: f.near_m.unwrap_or(d.near_m),
                radius_m: f
                    .radius_m
                    .unwrap_or(d.radius_m.max(f.near_m.unwrap_or(0.0))),
                far_interval_s: f.far_interval_s.unwrap_or(d.far_interval_s),
            };
            i.check()
                .map_err(|why| err(None, format!("[interest]: {why}")))?;
            i
        }
    };

    let mut room = Room {
        name: raw.name,
        bounds,
        chairs: BTreeMap::new(),
        tables: BTreeMap::new(),
        boards: BTreeMap::new(),
        buttons: BTreeMap::new(),
        seated: BTreeMap::new(),
        versions: BTreeMap::new(),
        clear: raw.strokes.map(|s| s.clear).unwrap_or_default(),
        places: places(raw.place, &bounds, &err)?,
    };
    for c in raw.chair {
        let position = inside("chair", &c.id, c.position)?;
        let id = claim(&c.id)?;
        if !(0.2..=1.0).contains(&c.seat_height) {
            return Err(err(
                Some(c.id.span()),
                format!(
                    "chair '{id}': seat_height {} m is not between 0.2 and 1.0",
                    c.seat_height
                ),
            ));
        }
        let mut chair = Chair::office(c.seat_height, c.arms);
        chair.position = position;
        chair.orientation = yaw(c.heading_deg);
        chair.scale = c.scale;
        if let Some(b) = &c.seat {
            chair.seat = b.to_box();
        }
        if let Some(b) = &c.back {
            chair.back = Some(b.to_box());
        }
        if let Some(b) = &c.left_arm {
            chair.arms[0] = Some(b.to_box());
        }
        if let Some(b) = &c.right_arm {
            chair.arms[1] = Some(b.to_box());
        }
        chair
            .validate()
            .map_err(|e| err(Some(c.id.span()), format!("chair '{id}': {e}")))?;
        room.chairs.insert(id, chair);
    }
    for t in raw.table {
        let position = inside("table", &t.id, t.position)?;
        let id = claim(&t.id)?;
        if t.size.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(err(
                Some(t.id.span()),
                format!("table '{id}': sizes must be positive"),
            ));
        }
        room.tables.insert(
            id,
            Table {
                position,
                orientation: yaw(t.heading_deg),
                size: Vec3::from(t.size),
            },
        );
    }
    let base = std::path::Path::new(file)
        .parent()
        .unwrap_or(std::path::Path::new(""));
    let mut images = Vec::new();
    for b in raw.slideboard {
        let position = inside("slideboard", &b.id, b.position)?;
        let id = claim(&b.id)?;
        if b.slide.is_empty() && b.slides.is_empty() {
            return Err(err(
                Some(b.id.span()),
                format!(
                    "slideboard '{id}' has no slides; add [[slideboard.slide]] tables or slides = [\"file.png\", …]"
                ),
            ));
        }
        let deck = slides::board_slides(base, b.slide, &b.slides, &mut images)
            .map_err(|why| err(Some(b.id.span()), format!("slideboard '{id}': {why}")))?;
        if b.size.iter().any(|x| !(x.is_finite() && *x > 0.0))
            || !(b.button_range.is_finite() && b.button_range > 0.0)
        {
            return Err(err(
                Some(b.id.span()),
                format!("slideboard '{id}': size and button_range must be positive"),
            ));
        }
        let mut board = Slideboard::new(
            position,
            yaw(b.heading_deg),
            Vec2::from(b.size),
            b.bottom,
            deck,
        );
        board.button_range = b.button_range;
        for (name, range) in &b.ranges {
            if !["next", "prev", "clear"].contains(&name.as_str()) {
                return Err(err(
                    Some(b.id.span()),
                    format!("slideboard '{id}': ranges names next, prev or clear, not '{name}'"),
                ));
            }
            if !(range.is_finite() && *range > 0.0) {
                return Err(err(
                    Some(b.id.span()),
                    format!("slideboard '{id}': range of '{name}' must be positive"),
                ));
            }
        }
        board.ranges = b.ranges.clone();
        room.boards.insert(id, board);
    }
    for b in raw.button {
        let position = inside("button", &b.id, b.position)?;
        let id = claim(&b.id)?;
        let normal = Vec3::from(b.normal).try_normalize().ok_or_else(|| {
            err(
                Some(b.id.span()),
                format!("button '{id}': normal must be a non-zero vector"),
            )
        })?;
        if !(b.range.is_finite() && b.range > 0.0) {
            return Err(err(
                Some(b.id.span()),
                format!("button '{id}': range must be positive"),
            ));
        }
        room.buttons.insert(
            id,
            Button {
                position,
                normal,
                range_m: b.range,
                label: b.label,
                presses: 0,
            },
        );
    }
    let secret = |s: Option<Spanned<String>>, what: &str| match s {
        Some(p) if p.get_ref().is_empty() => Err(err(
            Some(p.span()),
            format!("{what} is empty: give one, or leave it out for a zone without"),
        )),
        Some(p) => Ok(Some(p.into_inner())),
        None => Ok(None),
    };
    Ok(World {
        room,
        interest,
        password: secret(raw.password, "password")?,
        moderators: secret(raw.moderators, "moderators (the moderator token)")?,
        images,
    })
}

/// The file's `[[place]]` tables, checked (`crate::places`).
fn places(
    raw: Vec<crate::places::FilePlace>,
    bounds: &Bounds,
    err: &impl Fn(Option<Range<usize>>, String) -> SceneError,
) -> Result<Vec<crate::places::Place>, SceneError> {
    crate::places::check(raw, |x, z| bounds.contains(Vec3::new(x, bounds.floor, z)))
        .map_err(|(span, why)| err(Some(span), why))
}

/// Reads a world file.
pub fn load(path: &std::path::Path) -> Result<Room, SceneError> {
    load_world(path).map(|w| w.room)
}

/// Reads a world file, the zone's settings included.
pub fn load_world(path: &std::path::Path) -> Result<World, SceneError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SceneError {
        file: file.clone(),
        line: None,
        message: format!("cannot read it: {e}"),
    })?;
    parse_world(&text, &file)
}

/// The built-in conference room.
#[must_use]
pub fn conference_room() -> Room {
    // The asset is ours and tested; a failure here is a build defect.
    parse(CONFERENCE_ROOM, "conference_room.toml").expect("the built-in room parses")
}
