//! Acoustic places: parts of the floor that shape who hears whom (a booth,
//! a table, a stage, a quiet corner), read from the world file's
//! `[[place]]` tables and kept in the room every member is sent.
//!
//! Plain values and their checks only: the host's mixer applies them
//! (`audio::places`), the page draws them. A member stands in the first
//! place, in the file's order, whose shape holds its floor position.
//! Uses nothing else of the crate.

use serde::{Deserialize, Serialize};
use toml::Spanned;

/// A shape on the floor, metres (x and z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// An axis-aligned box from `min` to `max`.
    Box {
        min: [f32; 2],
        max: [f32; 2],
    },
    Circle {
        center: [f32; 2],
        radius: f32,
    },
}

impl Shape {
    /// Whether the floor point (x, z) lies inside (edges included).
    #[must_use]
    pub fn contains(&self, x: f32, z: f32) -> bool {
        match *self {
            Shape::Box { min, max } => x >= min[0] && x <= max[0] && z >= min[1] && z <= max[1],
            Shape::Circle { center, radius } => {
                let (dx, dz) = (x - center[0], z - center[1]);
                dx * dx + dz * dz <= radius * radius
            }
        }
    }

    /// The shape's middle, (x, z).
    #[must_use]
    pub fn centre(&self) -> [f32; 2] {
        match *self {
            Shape::Box { min, max } => [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0],
            Shape::Circle { center, .. } => center,
        }
    }
}

/// What a place does to the voices in it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Sealed both ways: a voice inside is heard only inside, and nobody
    /// inside hears a voice from outside; with `leak_db` (below 0) both
    /// are merely damped by that much instead.
    Booth { leak_db: Option<f32> },
    /// Everyone inside hears everyone else inside at `level_db` (0 dB: as
    /// from the distance model's reference distance), placed by direction,
    /// with no distance falloff.
    Table { level_db: f32 },
    /// A voice from inside is heard by every listener of the zone (or
    /// those within `reach_m` of it) at `level_db` at least, from where
    /// it stands, beyond the zone's usual maximum distance.
    Stage { level_db: f32, reach_m: Option<f32> },
    /// No voice from inside is sent to anyone.
    Quiet,
}

/// One acoustic place.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Place {
    pub id: String,
    pub shape: Shape,
    pub kind: Kind,
}

/// The level of a table when the file gives none, dB.
pub const TABLE_LEVEL_DB: f32 = -3.0;
/// The level of a stage when the file gives none, dB.
pub const STAGE_LEVEL_DB: f32 = -6.0;

/// The place holding the floor point (x, z): the first in `places` whose
/// shape holds it.
#[must_use]
pub fn place_at(places: &[Place], x: f32, z: f32) -> Option<usize> {
    places.iter().position(|p| p.shape.contains(x, z))
}

/// A `[[place]]` table as the file writes it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FilePlace {
    id: Spanned<String>,
    kind: Spanned<String>,
    #[serde(default)]
    min: Option<[f32; 2]>,
    #[serde(default)]
    max: Option<[f32; 2]>,
    #[serde(default)]
    center: Option<[f32; 2]>,
    #[serde(default)]
    radius: Option<f32>,
    #[serde(default)]
    leak_db: Option<Spanned<f32>>,
    #[serde(default)]
    level_db: Option<Spanned<f32>>,
    #[serde(default)]
    reach_m: Option<Spanned<f32>>,
}

/// A refused `[[place]]`: the byte span to name the line by, and why.
pub(crate) type Refused = (std::ops::Range<usize>, String);

/// Checks the file's places, in order; `inside(x, z)` says whether a floor
/// point lies within the room's bounds.
pub(crate) fn check(
    raw: Vec<FilePlace>,
    inside: impl Fn(f32, f32) -> bool,
) -> Result<Vec<Place>, Refused> {
    let mut out: Vec<Place> = Vec::with_capacity(raw.len());
    for p in raw {
        let id = p.id.get_ref().clone();
        let at = p.id.span();
        let no = |why: String| (at.clone(), format!("place '{id}': {why}"));
        if id.is_empty() || id.contains('.') || id.chars().any(char::is_whitespace) {
            return Err((
                at,
                format!("place id '{id}' must be a non-empty word without dots or spaces"),
            ));
        }
        if out.iter().any(|o| o.id == id) {
            return Err(no("the id is used by an earlier place".into()));
        }
        let shape = match (p.min, p.max, p.center, p.radius) {
            (Some(min), Some(max), None, None) => {
                if !min.iter().chain(&max).all(|v| v.is_finite()) {
                    return Err(no("min and max must be finite".into()));
                }
                if !(min[0] < max[0] && min[1] < max[1]) {
                    return Err(no(format!(
                        "min {min:?} must be below max {max:?} on both axes"
                    )));
                }
                Shape::Box { min, max }
            }
            (None, None, Some(center), Some(radius)) => {
                if !(center.iter().all(|v| v.is_finite()) && radius.is_finite() && radius > 0.0) {
                    return Err(no(format!(
                        "radius {radius} must be positive and center finite"
                    )));
                }
                Shape::Circle { center, radius }
            }
            _ => {
                return Err(no(
                    "give a box (min = [x, z], max = [x, z]) or a circle (center = [x, z], \
                     radius = r), one of the two"
                        .into(),
                ));
            }
        };
        let c = shape.centre();
        if !inside(c[0], c[1]) {
            return Err(no(format!(
                "its middle {c:?} lies outside the room's bounds"
            )));
        }
        let level = |l: &Option<Spanned<f32>>, default: f32| -> Result<f32, Refused> {
            match l {
                None => Ok(default),
                Some(v) if v.get_ref().is_finite() && (-60.0..=12.0).contains(v.get_ref()) => {
                    Ok(*v.get_ref())
                }
                Some(v) => Err((
                    v.span(),
                    format!(
                        "place '{id}': level_db {} must lie between -60 and 12",
                        v.get_ref()
                    ),
                )),
            }
        };
        let kind_name = p.kind.get_ref().as_str();
        let only = |key: &str, v: &Option<Spanned<f32>>, kinds: &str| -> Result<(), Refused> {
            match v {
                Some(v) => Err((
                    v.span(),
                    format!("place '{id}': {key} belongs to {kinds}, not to a {kind_name}"),
                )),
                None => Ok(()),
            }
        };
        let kind = match kind_name {
            "booth" => {
                only("level_db", &p.level_db, "a table or a stage")?;
                only("reach_m", &p.reach_m, "a stage")?;
                let leak_db = match &p.leak_db {
                    None => None,
                    Some(v) if v.get_ref().is_finite() && (-120.0..0.0).contains(v.get_ref()) => {
                        Some(*v.get_ref())
                    }
                    Some(v) => {
                        return Err((
                            v.span(),
                            format!(
                                "place '{id}': leak_db {} must be below 0 (a damping) and \
                                 above -120; leave it out for a sealed booth",
                                v.get_ref()
                            ),
                        ));
                    }
                };
                Kind::Booth { leak_db }
            }
            "table" => {
                only("leak_db", &p.leak_db, "a booth")?;
                only("reach_m", &p.reach_m, "a stage")?;
                Kind::Table {
                    level_db: level(&p.level_db, TABLE_LEVEL_DB)?,
                }
            }
            "stage" => {
                only("leak_db", &p.leak_db, "a booth")?;
                let reach_m = match &p.reach_m {
                    None => None,
                    Some(v) if v.get_ref().is_finite() && *v.get_ref() > 0.0 => Some(*v.get_ref()),
                    Some(v) => {
                        return Err((
                            v.span(),
                            format!("place '{id}': reach_m {} must be positive", v.get_ref()),
                        ));
                    }
                };
                Kind::Stage {
                    level_db: level(&p.level_db, STAGE_LEVEL_DB)?,
                    reach_m,
                }
            }
            "quiet" => {
                only("leak_db", &p.leak_db, "a booth")?;
                only("level_db", &p.level_db, "a table or a stage")?;
                only("reach_m", &p.reach_m, "a stage")?;
                Kind::Quiet
            }
            other => {
                return Err((
                    p.kind.span(),
                    format!(
                        "place '{id}': kind '{other}' is not one of booth, table, stage, quiet"
                    ),
                ));
            }
        };
        out.push(Place { id, shape, kind });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_hold_their_insides_and_the_first_place_wins() {
        let b = Shape::Box {
            min: [-1.0, -2.0],
            max: [1.0, 2.0],
        };
        assert!(b.contains(0.0, 0.0) && b.contains(1.0, 2.0));
        assert!(!b.contains(1.01, 0.0) && !b.contains(0.0, -2.1));
        let c = Shape::Circle {
            center: [5.0, 5.0],
            radius: 1.0,
        };
        assert!(c.contains(5.7, 5.7) && !c.contains(5.8, 5.8));
        let places = vec![
            Place {
                id: "a".into(),
                shape: b,
                kind: Kind::Quiet,
            },
            Place {
                id: "b".into(),
                shape: Shape::Circle {
                    center: [0.0, 0.0],
                    radius: 3.0,
                },
                kind: Kind::Quiet,
            },
        ];
        assert_eq!(place_at(&places, 0.0, 0.0), Some(0));
        assert_eq!(place_at(&places, 2.0, 0.0), Some(1));
        assert_eq!(place_at(&places, 9.0, 0.0), None);
    }

    fn parsed(t: &str) -> Result<Vec<Place>, crate::scene::SceneError> {
        crate::scene::parse_world(&format!("name = \"x\"\n{t}"), "w.toml").map(|w| w.room.places)
    }

    #[test]
    fn the_file_gives_each_kind_and_its_options() {
        let p = parsed(
            "[[place]]\nid = \"b\"\nkind = \"booth\"\nmin = [1, 1]\nmax = [3, 3]\nleak_db = -20\n\
             [[place]]\nid = \"s\"\nkind = \"booth\"\ncenter = [-5, 5]\nradius = 1.5\n\
             [[place]]\nid = \"t\"\nkind = \"table\"\nmin = [-2, -2]\nmax = [0, 0]\n\
             [[place]]\nid = \"st\"\nkind = \"stage\"\ncenter = [0, 8]\nradius = 1\nlevel_db = -10\nreach_m = 40\n\
             [[place]]\nid = \"q\"\nkind = \"quiet\"\nmin = [5, -9]\nmax = [9, -5]\n",
        )
        .unwrap();
        let kinds: Vec<Kind> = p.iter().map(|p| p.kind).collect();
        assert_eq!(
            kinds,
            [
                Kind::Booth {
                    leak_db: Some(-20.0)
                },
                Kind::Booth { leak_db: None },
                Kind::Table {
                    level_db: TABLE_LEVEL_DB
                },
                Kind::Stage {
                    level_db: -10.0,
                    reach_m: Some(40.0)
                },
                Kind::Quiet,
            ]
        );
        assert_eq!(
            p[1].shape,
            Shape::Circle {
                center: [-5.0, 5.0],
                radius: 1.5
            }
        );
    }

    #[test]
    fn bad_places_are_refused_with_their_line() {
        let refused = |t: &str, line: usize, says: &str| {
            let e = parsed(t).unwrap_err();
            assert_eq!(e.line, Some(line), "{e}");
            assert!(e.message.contains(says), "{e}");
        };
        let head = "[[place]]\nid = \"p\"\n";
        refused(
            &format!("{head}kind = \"pool\"\nmin = [0, 0]\nmax = [1, 1]\n"),
            4,
            "kind 'pool' is not one of booth, table, stage, quiet",
        );
        refused(
            &format!("{head}kind = \"booth\"\nmin = [0, 0]\n"),
            3,
            "give a box",
        );
        refused(
            &format!(
                "{head}kind = \"booth\"\nmin = [0, 0]\nmax = [1, 1]\ncenter = [0, 0]\nradius = 1\n"
            ),
            3,
            "one of the two",
        );
        refused(
            &format!("{head}kind = \"booth\"\nmin = [2, 0]\nmax = [1, 1]\n"),
            3,
            "must be below max",
        );
        refused(
            &format!("{head}kind = \"booth\"\ncenter = [0, 0]\nradius = -1\n"),
            3,
            "must be positive",
        );
        refused(
            &format!("{head}kind = \"booth\"\nmin = [0, 0]\nmax = [1, 1]\nleak_db = 3\n"),
            7,
            "leak_db 3 must be below 0",
        );
        refused(
            &format!("{head}kind = \"table\"\nmin = [0, 0]\nmax = [1, 1]\nleak_db = -3\n"),
            7,
            "leak_db belongs to a booth, not to a table",
        );
        refused(
            &format!("{head}kind = \"stage\"\nmin = [0, 0]\nmax = [1, 1]\nlevel_db = 40\n"),
            7,
            "level_db 40 must lie between -60 and 12",
        );
        refused(
            &format!("{head}kind = \"quiet\"\nmin = [0, 0]\nmax = [1, 1]\nreach_m = 5\n"),
            7,
            "reach_m belongs to a stage",
        );
        refused(
            &format!("{head}kind = \"quiet\"\ncenter = [30, 0]\nradius = 1\n"),
            3,
            "outside the room's bounds",
        );
        refused(
            &format!(
                "{head}kind = \"quiet\"\ncenter = [0, 0]\nradius = 1\n{head}kind = \"quiet\"\ncenter = [0, 0]\nradius = 1\n"
            ),
            8,
            "used by an earlier place",
        );
        refused(
            &format!("{head}kind = \"quiet\"\nradius = 1\ncolour = 2\n"),
            6,
            "unknown field `colour`",
        );
    }

    #[test]
    fn the_conference_room_has_a_table_place_round_its_table_and_a_stage_by_its_board() {
        let room = crate::scene::conference_room();
        let table = &room.tables["table"];
        let at = place_at(&room.places, table.position.x, table.position.z).unwrap();
        assert!(matches!(room.places[at].kind, Kind::Table { .. }));
        // Every chair round it is in it too.
        for (id, c) in &room.chairs {
            assert_eq!(
                place_at(&room.places, c.position.x, c.position.z),
                Some(at),
                "{id}"
            );
        }
        let board = &room.boards["board"];
        let front = board.position + board.normal_world() * 1.0;
        let s = place_at(&room.places, front.x, front.z).unwrap();
        assert!(matches!(room.places[s].kind, Kind::Stage { .. }));
    }
}
