//! The host animates every member: a `world::anim::Character` built from
//! the member's own skeleton, its root carried by the host's drone of that
//! member (dead reckoning), and the gestures the zone hands out (press,
//! point, sit, stand, wave, nod, look) played on it. Animation runs here,
//! from high-level state, never from joint angles over the wire; the poses
//! are what viewers are shown.
//!
//! Only what someone will see is animated: a member some watcher hears of,
//! or one whose character is [`busy`](Character::busy) (a gesture, a nod,
//! sitting, a head turning), which time must move on whether seen or not.
//! The rest only follow their drones, and a room of 200 with nobody
//! watching cost the host a fifth of its CPU at 30 frames a second, on the
//! zone's thread that also relays every state. A member left alone is
//! placed where its drone stands when it is wanted again.

use std::collections::HashMap;

use glam::Vec3;
use world::AvatarId;
use world::anim::{Character, Pose};
use world::body::Body;
use world::objects::{Expression, Gesture, Room};
use world::reckon::Drone;

struct Animated {
    character: Character,
    /// Drawn at the last tick: floor position and heading; `None` when not
    /// animated at the last tick (so to be placed afresh).
    last: Option<(f64, Vec3, f32)>,
    /// `pose` is the character's at the last tick (not a stale one from
    /// before it was left alone, nor the rest pose before its first).
    posed: bool,
    /// Sitting (or walking to sit): the character moves itself.
    seated: bool,
    pose: Pose,
}

/// Every member's character.
#[derive(Default)]
pub struct Animator {
    members: HashMap<AvatarId, Animated>,
}

impl Animated {
    /// One frame at `now_s`: the first after being left alone places the
    /// character where the drone stands; the next ones follow it.
    fn step(&mut self, drone: &Drone, now_s: f64) {
        let Some((p, h)) = drone.pose(now_s) else {
            return;
        };
        let floor = Vec3::new(p.x, 0.0, p.z);
        let Some((t0, p0, h0)) = self.last else {
            self.character.place(floor, h);
            self.last = Some((now_s, floor, h));
            return;
        };
        let dt = (now_s - t0) as f32;
        if dt <= 0.0 {
            return;
        }
        self.pose = if self.seated {
            self.character.advance(dt)
        } else {
            let v = (floor - p0) / dt;
            let w = world::angle::wrap_angle(h - h0) / dt;
            self.character.track(floor, h, v, w, dt)
        };
        self.posed = true;
        self.last = Some((now_s, floor, h));
    }
}

impl Animator {
    /// Gives a member a character of its own body. A body that cannot be
    /// rigged is left unanimated (and says why in the log).
    pub fn add(&mut self, id: AvatarId, body: &Body) {
        match Character::new(body.clone()) {
            Ok(character) => {
                let pose = character.rig().rest_pose();
                self.members.insert(
                    id,
                    Animated {
                        character,
                        last: None,
                        posed: false,
                        seated: false,
                        pose,
                    },
                );
            }
            Err(e) => tracing::warn!(id, error = %e, "cannot animate this member's avatar"),
        }
    }

    pub fn remove(&mut self, id: AvatarId) {
        self.members.remove(&id);
    }

    /// Plays a gesture the zone applied, on the character brought to
    /// `now_s` first (the arm to use depends on where it stands). A gesture
    /// the body cannot make (no arm, no legs) is skipped, with the reason
    /// in the log.
    pub fn gesture(
        &mut self,
        id: AvatarId,
        g: &Gesture,
        room: &Room,
        drones: &HashMap<AvatarId, Drone>,
        now_s: f64,
    ) {
        self.refresh(id, drones, now_s);
        let Some(m) = self.members.get_mut(&id) else {
            return;
        };
        let c = &mut m.character;
        let done = match g {
            Gesture::Press { point, normal } => c.press(*point, *normal),
            Gesture::Point { target } => c.point(*target),
            Gesture::Sit { chair } => match room.chairs.get(chair) {
                Some(chair) => {
                    m.seated = true;
                    c.go_sit(chair)
                }
                None => Ok(()),
            },
            Gesture::Stand { .. } => {
                m.seated = false;
                c.stand_up()
            }
            Gesture::Express { expression } => match expression {
                Expression::Wave => c.wave(),
                Expression::Nod => c.nod(),
                Expression::Look { pitch_deg, yaw_deg } => {
                    c.look(yaw_deg.to_radians(), pitch_deg.to_radians())
                }
            },
        };
        if let Err(e) = done {
            tracing::info!(id, error = %e, "gesture not played");
        }
    }

    /// Turns a member's head: yaw left and pitch up, degrees (within ±80°).
    pub fn look(&mut self, id: AvatarId, yaw_deg: f32, pitch_deg: f32) {
        if let Some(m) = self.members.get_mut(&id)
            && let Err(e) = m
                .character
                .look(yaw_deg.to_radians(), pitch_deg.to_radians())
        {
            tracing::debug!(id, error = %e, "look not played");
        }
    }

    /// Advances to local time `now_s`, carried by its drone, every
    /// character that is `wanted` (someone will see it) or busy; the others
    /// are left alone until wanted.
    pub fn tick(
        &mut self,
        drones: &HashMap<AvatarId, Drone>,
        now_s: f64,
        wanted: impl Fn(AvatarId) -> bool,
    ) {
        for (id, m) in &mut self.members {
            if !(m.character.busy() || wanted(*id)) {
                m.last = None;
                m.posed = false;
                continue;
            }
            if let Some(d) = drones.get(id) {
                m.step(d, now_s);
            }
        }
    }

    /// Brings one member's character to `now_s` if the ticks left it
    /// alone, so that what is asked of it is current: placed where its
    /// drone stands, at rest there.
    pub fn refresh(&mut self, id: AvatarId, drones: &HashMap<AvatarId, Drone>, now_s: f64) {
        let (Some(m), Some(d)) = (self.members.get_mut(&id), drones.get(&id)) else {
            return;
        };
        if m.posed {
            return;
        }
        m.step(d, now_s);
        if let Some((_, floor, h)) = m.last
            && !m.posed
        {
            m.pose = m.character.track(floor, h, Vec3::ZERO, 0.0, 0.0);
            m.posed = true;
        }
    }

    /// A member's character now.
    #[must_use]
    pub fn character(&self, id: AvatarId) -> Option<&Character> {
        self.members.get(&id).map(|m| &m.character)
    }

    /// Every member animated at the last tick, as a frame for watchers:
    /// pelvis, heading, the
    /// joints relative to the pelvis in millimetres (`Part::ALL` order),
    /// and a pointing beam (4 m long) if any.
    #[must_use]
    pub fn frame(&self) -> Vec<net::AvatarPose> {
        use world::body::Part;
        let mut out: Vec<net::AvatarPose> = self
            .members
            .iter()
            .filter(|(_, m)| m.posed)
            .filter_map(|(id, m)| {
                let (_, _, heading) = m.last?;
                let w = m.character.world();
                let root = w.pos(Part::Pelvis);
                let mm = |v: Vec3| {
                    let d = (v - root) * 1000.0;
                    [d.x, d.y, d.z].map(|x| x.round().clamp(-32_000.0, 32_000.0) as i16)
                };
                Some(net::AvatarPose {
                    id: *id,
                    root,
                    heading,
                    joints_mm: Part::ALL.iter().map(|p| mm(w.pos(*p))).collect(),
                    beam: m.character.beam().map(|(o, d)| [o, o + d * 4.0]),
                })
            })
            .collect();
        out.sort_by_key(|p| p.id);
        out
    }

    /// A member's latest pose.
    #[must_use]
    pub fn pose(&self, id: AvatarId) -> Option<&Pose> {
        self.members.get(&id).map(|m| &m.pose)
    }
}
