//! The slideboard: slides anyone can advance and draw on, and the buttons
//! (sensors) that do it.
//!
//! Frame: the board's front faces +Z of its own frame (viewers stand at +Z),
//! its lower edge `bottom` metres above the floor. Board coordinates `(u, v)`
//! run 0..1 from the lower left corner as a viewer sees it (+u is the
//! board's +X).

use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::state::AvatarId;

/// Most points in one stroke.
pub const MAX_STROKE_POINTS: usize = 2048;
/// Most strokes on one slide.
pub const MAX_STROKES_PER_SLIDE: usize = 512;
/// Stroke widths accepted, in board units (fractions of the board's width).
pub const STROKE_WIDTH: std::ops::RangeInclusive<f32> = 0.001..=0.05;

/// One slide: a title and bullet lines, or an image file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Slide {
    pub title: String,
    #[serde(default)]
    pub bullets: Vec<String>,
    /// The image shown instead of the text: the hex SHA-256 of a checked
    /// PNG or JPEG (`super::picture`) the host serves at `/slides/HASH`.
    /// In the world file, a path relative to it, read and checked at start.
    #[serde(default)]
    pub image: Option<String>,
}

/// A drawn stroke, as the zone keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stroke {
    pub author: AvatarId,
    /// Board coordinates, each in 0..1.
    pub points: Vec<Vec2>,
    pub colour: [u8; 3],
    pub width: f32,
}

/// What a board's button does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoardAction {
    Next,
    Prev,
    Clear,
}

impl BoardAction {
    pub const ALL: [BoardAction; 3] = [BoardAction::Next, BoardAction::Prev, BoardAction::Clear];

    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            BoardAction::Next => "next",
            BoardAction::Prev => "prev",
            BoardAction::Clear => "clear",
        }
    }
}

/// A slideboard placed in the room, with its shared state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Slideboard {
    pub position: Vec3,
    pub orientation: Quat,
    /// Width and height, metres.
    pub size: Vec2,
    /// Height of the lower edge above the floor, metres.
    pub bottom: f32,
    /// How far away a button may be touched (pointed at), metres.
    pub button_range: f32,
    /// Ranges of single buttons that differ from `button_range`.
    #[serde(default)]
    pub ranges: std::collections::BTreeMap<String, f32>,
    pub slides: Vec<Slide>,
    /// The slide shown.
    pub current: usize,
    /// Strokes per slide, in the order the zone applied them.
    pub strokes: Vec<Vec<Stroke>>,
}

impl Slideboard {
    #[must_use]
    pub fn new(
        position: Vec3,
        orientation: Quat,
        size: Vec2,
        bottom: f32,
        slides: Vec<Slide>,
    ) -> Self {
        let n = slides.len();
        Self {
            position,
            orientation,
            size,
            bottom,
            button_range: 6.0,
            ranges: std::collections::BTreeMap::new(),
            slides,
            current: 0,
            strokes: vec![Vec::new(); n],
        }
    }

    /// A board-frame point in the world.
    #[must_use]
    pub fn to_world(&self, p_board: Vec3) -> Vec3 {
        self.position + self.orientation * p_board
    }

    /// The board's front normal in the world.
    #[must_use]
    pub fn normal_world(&self) -> Vec3 {
        self.orientation * Vec3::Z
    }

    /// Board coordinates `(u, v)` in the world.
    #[must_use]
    pub fn uv_to_world(&self, uv: Vec2) -> Vec3 {
        self.to_world(Vec3::new(
            (uv.x - 0.5) * self.size.x,
            self.bottom + uv.y * self.size.y,
            0.0,
        ))
    }

    /// Where a button sits on the board's frame: beside the board at a
    /// standing person's chest height (1.3 m, or the board's middle if that
    /// is lower), next on the right, previous on the left, clear above
    /// next; 2 cm proud.
    #[must_use]
    pub fn button_world(&self, action: BoardAction) -> Vec3 {
        let x = self.size.x / 2.0 + 0.15;
        let y = 1.3f32.min(self.bottom + self.size.y / 2.0);
        self.to_world(match action {
            BoardAction::Next => Vec3::new(x, y, 0.02),
            BoardAction::Prev => Vec3::new(-x, y, 0.02),
            BoardAction::Clear => Vec3::new(x, y + 0.25, 0.02),
        })
    }

    /// How far away `action`'s button may be touched, metres.
    #[must_use]
    pub fn range_of(&self, action: BoardAction) -> f32 {
        self.ranges
            .get(action.name())
            .copied()
            .unwrap_or(self.button_range)
    }

    #[must_use]
    pub fn slide_count(&self) -> usize {
        self.slides.len()
    }
}
