//! A board's deck replaced as one change: the rules a new deck must meet
//! ([`Room::deck`]) and its replay from the log. Whose deck it may be, and
//! whether its images were uploaded, is the zone's to check (it knows the
//! meeting and the store); here a slide's image is only a hash
//! ([`super::picture::is_hash`]).

use super::picture::is_hash;
use super::room::{Change, Refusal, Room};
use super::slideboard::Slide;

/// Most slides in one deck.
pub const MAX_DECK_SLIDES: usize = 200;
/// Longest slide title, characters.
pub const MAX_TITLE_CHARS: usize = 200;
/// Most bullet lines on a slide, and the longest, characters.
pub const MAX_BULLETS: usize = 32;
pub const MAX_BULLET_CHARS: usize = 300;

/// Why `slides` cannot be a deck, if it cannot.
pub fn deck_problem(slides: &[Slide]) -> Option<String> {
    if slides.is_empty() {
        return Some("a deck needs at least one slide".into());
    }
    if slides.len() > MAX_DECK_SLIDES {
        return Some(format!(
            "{} slides is over the limit of {MAX_DECK_SLIDES}; split the deck",
            slides.len()
        ));
    }
    for (i, s) in slides.iter().enumerate() {
        let n = i + 1;
        if s.title.chars().count() > MAX_TITLE_CHARS {
            return Some(format!(
                "slide {n}'s title is over {MAX_TITLE_CHARS} characters"
            ));
        }
        if s.bullets.len() > MAX_BULLETS
            || s.bullets
                .iter()
                .any(|b| b.chars().count() > MAX_BULLET_CHARS)
        {
            return Some(format!(
                "slide {n} has over {MAX_BULLETS} bullets or one over {MAX_BULLET_CHARS} characters"
            ));
        }
        if let Some(h) = &s.image
            && !is_hash(h)
        {
            return Some(format!(
                "slide {n}'s image is named by the 64 hex digits of its SHA-256 (as POST /slides answers), not '{h}'"
            ));
        }
    }
    None
}

impl Room {
    /// Replaces `board`'s slides with `slides`: the first shown, no strokes.
    pub(super) fn deck(&mut self, board: &str, slides: &[Slide]) -> Result<Change, Refusal> {
        if let Some(why) = deck_problem(slides) {
            return Err(Refusal::BadDeck(why));
        }
        let b = self.boards.get_mut(board).ok_or_else(|| Refusal::Unknown {
            kind: "slideboard".into(),
            id: board.to_string(),
        })?;
        b.slides = slides.to_vec();
        b.current = 0;
        b.strokes = vec![Vec::new(); slides.len()];
        Ok(Change::Deck {
            board: board.to_string(),
            slides: slides.to_vec(),
        })
    }

    /// A deck change replayed from the log; false when the board is gone.
    pub(super) fn redo_deck(&mut self, board: &str, slides: &[Slide]) -> bool {
        match self.boards.get_mut(board) {
            Some(b) if !slides.is_empty() => {
                b.slides = slides.to_vec();
                b.current = 0;
                b.strokes = vec![Vec::new(); slides.len()];
                true
            }
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::room::{Actor, Intent, SlideTo};

    fn image(n: u8) -> Slide {
        Slide {
            title: format!("s{n}"),
            bullets: Vec::new(),
            image: Some(format!("{n:02x}").repeat(32)),
        }
    }

    #[test]
    fn a_deck_replaces_the_slides_in_the_boards_version_order_and_replays() {
        let mut room = crate::scene::conference_room();
        let start = room.clone();
        let board = room.boards.keys().next().unwrap().clone();
        let me = Actor::average(1, glam::Vec3::ZERO, 0.0);
        let turn = Intent::Slide {
            board: board.clone(),
            to: SlideTo::Next,
        };
        let a1 = room.apply(&me, &turn).unwrap();
        let deck = Intent::Deck {
            board: board.clone(),
            slides: vec![image(1), image(2)],
        };
        let a2 = room.apply(&me, &deck).unwrap();
        assert_eq!((a1.version, a2.version), (1, 2));
        let b = &room.boards[&board];
        assert_eq!((b.slides.len(), b.current, b.strokes.len()), (2, 0, 2));
        let a3 = room.apply(&me, &turn).unwrap();
        assert_eq!(room.boards[&board].current, 1);
        let mut again = start;
        for a in [&a1, &a2, &a3] {
            assert!(again.redo(a));
        }
        assert_eq!(again, room);
    }

    #[test]
    fn a_bad_deck_is_refused_and_changes_nothing() {
        let mut room = crate::scene::conference_room();
        let before = room.clone();
        let board = room.boards.keys().next().unwrap().clone();
        let me = Actor::average(1, glam::Vec3::ZERO, 0.0);
        let mut bad = image(1);
        bad.image = Some("../../etc/passwd".into());
        for (slides, says) in [
            (Vec::new(), "at least one"),
            (vec![image(1); MAX_DECK_SLIDES + 1], "split the deck"),
            (vec![bad], "64 hex digits"),
        ] {
            let e = room
                .apply(
                    &me,
                    &Intent::Deck {
                        board: board.clone(),
                        slides,
                    },
                )
                .unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
        }
        assert_eq!(room, before);
    }
}
