//! Acoustic places in the mix (`world::places`): what one listener hears
//! of one talker given the places both stand in, and the glide that
//! carries a pair from one rule to the next when either crosses a
//! boundary.
//!
//! - a booth seals both ways (or damps by its `leak_db`): a voice crossing
//!   its edge, out or in, is multiplied by its leak (0 when sealed);
//! - a table: two members inside the same one hear each other at its level,
//!   with no distance falloff and no cutoff;
//! - a stage: a voice from inside reaches every listener (or those within
//!   its reach) at its level at least, beyond the zone's maximum distance;
//! - quiet: no voice from inside is mixed for anyone.
//!
//! Elsewhere the distance model rules as before. The per-listener mixer
//! asks [`Places::gain`] per listener and talker, and [`Glide::step`] per
//! pair. Uses `world::places` and the distance model (`crate::spatial`).

use world::places::{Kind, Place, place_at};

use crate::spatial::{DistanceModel, Geometry, HeadModel};

/// Frames (of 20 ms) a pair's gain takes to move to a new place's rule:
/// 200 ms.
pub const GLIDE_FRAMES: u32 = 10;

/// A place's index in the zone's list.
pub type PlaceIx = u16;

/// A place's rule, its levels made linear.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rule {
    /// The linear gain a voice crossing its edge keeps (0: sealed).
    Booth(f32),
    Table(f32),
    Stage {
        level: f32,
        reach_m: Option<f32>,
    },
    Quiet,
}

fn linear(db: f32) -> f32 {
    10f32.powf(db / 20.0)
}

/// The zone's places, ready for the mixer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Places {
    places: Vec<Place>,
    rules: Vec<Rule>,
}

impl Places {
    #[must_use]
    pub fn new(places: &[Place]) -> Self {
        let rules = places
            .iter()
            .map(|p| match p.kind {
                Kind::Booth { leak_db } => Rule::Booth(leak_db.map_or(0.0, linear)),
                Kind::Table { level_db } => Rule::Table(linear(level_db)),
                Kind::Stage { level_db, reach_m } => Rule::Stage {
                    level: linear(level_db),
                    reach_m,
                },
                Kind::Quiet => Rule::Quiet,
            })
            .collect();
        Self {
            places: places.to_vec(),
            rules,
        }
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.places.is_empty()
    }

    /// The place holding the floor point (x, z), if any.
    #[must_use]
    pub fn at(&self, x: f32, z: f32) -> Option<PlaceIx> {
        place_at(&self.places, x, z).and_then(|i| PlaceIx::try_from(i).ok())
    }

    /// Whether a talker in `talker` reaches a listener in `listener` at
    /// one level whatever its direction (both at the same table): the
    /// head's shadow evened out (`HeadModel::evening`).
    #[must_use]
    pub fn evens(&self, talker: Option<PlaceIx>, listener: Option<PlaceIx>) -> bool {
        talker.is_some()
            && talker == listener
            && matches!(
                talker.and_then(|i| self.rules.get(usize::from(i))),
                Some(Rule::Table(_))
            )
    }

    /// The gain a listener in `listener` hears a talker in `talker` with,
    /// `distance_m` apart; `None` when it hears nothing of it.
    #[must_use]
    pub fn gain(
        &self,
        distance: &DistanceModel,
        talker: Option<PlaceIx>,
        listener: Option<PlaceIx>,
        distance_m: f32,
    ) -> Option<f32> {
        let rule = |p: Option<PlaceIx>| p.and_then(|i| self.rules.get(usize::from(i)).copied());
        let (t, l) = (rule(talker), rule(listener));
        if t == Some(Rule::Quiet) {
            return None;
        }
        let mut keep = 1.0;
        if talker != listener {
            if let Some(Rule::Booth(leak)) = t {
                keep *= leak;
            }
            if let Some(Rule::Booth(leak)) = l {
                keep *= leak;
            }
        }
        if keep <= 0.0 {
            return None;
        }
        let gain = match t {
            Some(Rule::Table(level)) if talker == listener => Some(level),
            Some(Rule::Stage { level, reach_m }) if reach_m.is_none_or(|r| distance_m <= r) => {
                Some(distance.gain(distance_m).map_or(level, |g| g.max(level)))
            }
            _ => distance.gain(distance_m),
        }?;
        Some(gain * keep)
    }
}

/// A talker's pitch, roughly: its zero crossings per second, smoothed
/// over frames. A table evens out the head's shadow at it
/// (`HeadModel::evening`), which depends on frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pitch(f32);

impl Default for Pitch {
    fn default() -> Self {
        Self(500.0)
    }
}

impl Pitch {
    /// Takes one mono frame (48 kHz).
    pub fn hear(&mut self, pcm: &[f32]) {
        let crossings = pcm
            .windows(2)
            .filter(|w| (w[0] >= 0.0) != (w[1] >= 0.0))
            .count();
        if crossings == 0 {
            return;
        }
        let hz = (crossings as f32 / 2.0 * 48_000.0 / pcm.len().max(1) as f32).clamp(80.0, 4_000.0);
        self.0 += (hz - self.0) * 0.3;
    }

    /// The pitch to the nearest semitone: steady for a steady voice, so
    /// that what depends on it (a table's evening) stays put and the
    /// panner keeps its cheap path for a voice that does not move.
    #[must_use]
    pub fn hz(self) -> f32 {
        440.0 * 2f32.powf((12.0 * (self.0 / 440.0).log2()).round() / 12.0)
    }
}

/// One listener's view of one talker across place changes: the places
/// the pair stood in, and a glide under way from the gain it had.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Glide {
    places: (Option<PlaceIx>, Option<PlaceIx>),
    /// The gain when the places last changed, and frames since.
    from: f32,
    frames: u32,
    /// The gain this gave last frame.
    last: f32,
    /// The table's evening last computed: for where, at which pitch.
    evened: Option<(Geometry, f32, f32)>,
}

impl Glide {
    /// A pair first seen in these places: no glide.
    #[must_use]
    pub fn new(places: (Option<PlaceIx>, Option<PlaceIx>)) -> Self {
        Self {
            places,
            from: 0.0,
            frames: GLIDE_FRAMES,
            last: 0.0,
            evened: None,
        }
    }

    /// `HeadModel::evening` for this pair at `g` and `hz`, computed again
    /// only when either has changed.
    pub fn evening(&mut self, head: &HeadModel, g: &Geometry, hz: f32) -> f32 {
        match self.evened {
            Some((pg, phz, e)) if pg == *g && phz == hz => e,
            _ => {
                let e = head.evening(g, hz);
                self.evened = Some((*g, hz, e));
                e
            }
        }
    }

    /// This frame's gain for a pair in `places` whose rule gives `target`
    /// (0 for none): after a change of places, a straight line from the
    /// gain it had to the target over [`GLIDE_FRAMES`] (the target itself
    /// moving meanwhile as the two walk).
    pub fn step(&mut self, places: (Option<PlaceIx>, Option<PlaceIx>), target: f32) -> f32 {
        if places != self.places {
            self.places = places;
            self.from = self.last;
            self.frames = 0;
        }
        let g = if self.frames < GLIDE_FRAMES {
            self.frames += 1;
            let w = self.frames as f32 / GLIDE_FRAMES as f32;
            self.from + (target - self.from) * w
        } else {
            target
        };
        self.last = g;
        g
    }

    /// Whether a glide is under way.
    #[must_use]
    pub fn gliding(&self) -> bool {
        self.frames < GLIDE_FRAMES
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::places::Shape;

    fn place(id: &str, min: [f32; 2], max: [f32; 2], kind: Kind) -> Place {
        Place {
            id: id.into(),
            shape: Shape::Box { min, max },
            kind,
        }
    }

    fn zone() -> Places {
        Places::new(&[
            place(
                "booth",
                [0.0, 0.0],
                [2.0, 2.0],
                Kind::Booth { leak_db: None },
            ),
            place(
                "damped",
                [10.0, 0.0],
                [12.0, 2.0],
                Kind::Booth {
                    leak_db: Some(-20.0),
                },
            ),
            place(
                "table",
                [-4.0, -4.0],
                [-1.0, -1.0],
                Kind::Table { level_db: -6.0 },
            ),
            place(
                "stage",
                [-2.0, 20.0],
                [2.0, 22.0],
                Kind::Stage {
                    level_db: -12.0,
                    reach_m: None,
                },
            ),
            place("quiet", [20.0, 20.0], [22.0, 22.0], Kind::Quiet),
        ])
    }

    const BOOTH: Option<PlaceIx> = Some(0);
    const DAMPED: Option<PlaceIx> = Some(1);
    const TABLE: Option<PlaceIx> = Some(2);
    const STAGE: Option<PlaceIx> = Some(3);
    const QUIET: Option<PlaceIx> = Some(4);

    fn db(g: Option<f32>) -> f32 {
        20.0 * g.expect("heard").log10()
    }

    #[test]
    fn a_booth_seals_both_ways_and_a_leak_damps_both_ways() {
        let (z, d) = (zone(), DistanceModel::default());
        assert_eq!(z.gain(&d, BOOTH, BOOTH, 1.0), Some(1.0));
        assert_eq!(z.gain(&d, BOOTH, None, 1.0), None);
        assert_eq!(z.gain(&d, None, BOOTH, 1.0), None);
        assert_eq!(z.gain(&d, BOOTH, TABLE, 1.0), None);
        assert_eq!(z.gain(&d, STAGE, BOOTH, 1.0), None, "not even the stage");
        assert!((db(z.gain(&d, DAMPED, None, 1.0)) + 20.0).abs() < 1e-3);
        assert!((db(z.gain(&d, None, DAMPED, 1.0)) + 20.0).abs() < 1e-3);
        // Inside it the distance model rules as anywhere.
        assert_eq!(z.gain(&d, DAMPED, DAMPED, 4.0), d.gain(4.0));
    }

    #[test]
    fn a_table_is_one_level_inside_and_plain_distance_outside() {
        let (z, d) = (zone(), DistanceModel::default());
        for m in [0.5, 1.0, 3.0, 25.0] {
            assert!(
                (db(z.gain(&d, TABLE, TABLE, m)) + 6.0).abs() < 1e-3,
                "{m} m"
            );
        }
        assert_eq!(z.gain(&d, TABLE, None, 3.0), d.gain(3.0));
        assert_eq!(z.gain(&d, None, TABLE, 3.0), d.gain(3.0));
    }

    #[test]
    fn a_stage_reaches_the_whole_zone_at_its_level_at_least() {
        let (z, d) = (zone(), DistanceModel::default());
        assert!((db(z.gain(&d, STAGE, None, 35.0)) + 12.0).abs() < 1e-3);
        assert!((db(z.gain(&d, STAGE, TABLE, 500.0)) + 12.0).abs() < 1e-3);
        // Near it, louder than its level as anyone that near would be.
        assert_eq!(z.gain(&d, STAGE, None, 1.0), Some(1.0));
        // A listener on the stage does not carry the way a talker on it does.
        assert_eq!(z.gain(&d, None, STAGE, 35.0), None);
        let reach = Places::new(&[place(
            "s",
            [0.0, 0.0],
            [1.0, 1.0],
            Kind::Stage {
                level_db: -12.0,
                reach_m: Some(30.0),
            },
        )]);
        assert!((db(reach.gain(&d, Some(0), None, 29.0)) + 12.0).abs() < 1e-3);
        assert_eq!(reach.gain(&d, Some(0), None, 31.0), None);
    }

    #[test]
    fn quiet_sends_nothing_even_to_its_own() {
        let (z, d) = (zone(), DistanceModel::default());
        assert_eq!(z.gain(&d, QUIET, QUIET, 1.0), None);
        assert_eq!(z.gain(&d, QUIET, None, 1.0), None);
        // It hears the others.
        assert_eq!(z.gain(&d, None, QUIET, 1.0), Some(1.0));
        assert_eq!(z.at(21.0, 21.0), QUIET);
        assert_eq!(z.at(5.0, 5.0), None);
    }

    #[test]
    fn a_change_of_places_glides_straight_over_the_glide_frames() {
        let mut g = Glide::new((None, None));
        assert_eq!(g.step((None, None), 0.5), 0.5);
        assert_eq!(g.step((None, None), 0.4), 0.4, "no glide without a change");
        let mut seen = Vec::new();
        for _ in 0..GLIDE_FRAMES + 2 {
            seen.push(g.step((None, BOOTH), 0.0));
        }
        for (i, v) in seen.iter().enumerate().take(GLIDE_FRAMES as usize) {
            let want = 0.4 * (1.0 - (i + 1) as f32 / GLIDE_FRAMES as f32);
            assert!((v - want).abs() < 1e-6, "frame {i}: {v}, want {want}");
        }
        assert_eq!(seen[GLIDE_FRAMES as usize..], [0.0, 0.0]);
        assert!(!g.gliding());
        // Back out halfway through: from where it was, not from the top.
        g.step((None, None), 0.4);
        assert!(g.gliding());
        let mid = g.step((None, BOOTH), 0.0);
        assert!((mid - 0.04 * 0.9).abs() < 1e-5, "{mid}");
    }
}
