//! What the audio benches share.

use glam::Vec3;
use world::AvatarState;

/// Member `id` of `n`, standing on a sunflower spiral 10 m across: every
/// member at its own distance and bearing from the others.
pub fn state_of(id: u64, n: u64) -> AvatarState {
    let a = id as f32 * 2.399; // golden angle
    let r = 10.0 * (id as f32 / n as f32).sqrt();
    AvatarState {
        pos_world: Vec3::new(r * a.cos(), 0.0, r * a.sin()),
        ..AvatarState::default()
    }
}

/// A hub with drones of its own to place its members (on a host, the
/// avatars' pose source does): fed with `pose`, read at each `tick`'s time.
pub struct Placed {
    pub hub: audio::hub::Hub,
    pub drones: audio::hub::Drones,
}

impl Placed {
    pub fn new(hub: audio::hub::Hub) -> Self {
        Self {
            hub,
            drones: audio::hub::Drones::default(),
        }
    }

    pub fn pose(&mut self, id: u64, state: AvatarState, now_us: u64) {
        self.drones.pose(id, state, now_us);
    }

    pub fn tick(
        &mut self,
        now_us: u64,
        send: impl FnMut(u64, audio::hub::MixedFrame),
    ) -> audio::hub::TickStats {
        let drones = &self.drones;
        self.hub.tick(now_us, |id, t| drones.place(id, t), send)
    }
}

impl std::ops::Deref for Placed {
    type Target = audio::hub::Hub;
    fn deref(&self) -> &Self::Target {
        &self.hub
    }
}

impl std::ops::DerefMut for Placed {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.hub
    }
}
