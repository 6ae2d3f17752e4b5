//! Who talks, from the mixer's levels: kept for the next pose frames'
//! speaking indicators, and told to each talker's avatar, whose head then
//! moves with its level in the host's animation (`world::anim::talk`), so
//! that every viewer sees who speaks. Touches the zone's speaking list and
//! its avatars' handles.

use actix::prelude::*;

use super::Zone;
use crate::host::avatar::Talking;
use crate::host::mixer::SpeakerLevels;

/// A `net::Speaking` level (0 = −60 dBFS or quieter, 255 = full scale)
/// as the body's talking level, 0 to 1.
#[must_use]
pub fn talk_level(level: u8) -> f32 {
    f32::from(level) / 255.0
}

impl Handler<SpeakerLevels> for Zone {
    type Result = ();

    /// Keeps who is talking, for the next pose frames, and tells each
    /// avatar whose level changed (0 once it has fallen silent).
    fn handle(&mut self, msg: SpeakerLevels, _ctx: &mut Self::Context) {
        for s in &self.speaking.0 {
            if !msg.0.iter().any(|n| n.id == s.id)
                && let Some(a) = self.avatars.get(&s.id)
            {
                a.tell(Talking(0.0));
            }
        }
        for s in &msg.0 {
            if let Some(a) = self.avatars.get(&s.id) {
                a.tell(Talking(talk_level(s.level)));
            }
        }
        self.speaking = (msg.0, self.now_s());
    }
}
