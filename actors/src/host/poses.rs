//! The host's one pose source: a table of every member's published pose,
//! each entry written by that member's Avatar actor (host/avatar.rs)
//! and read, without asking it anything, by the
//! Zone (where everyone stands, the pose frames viewers are sent) and the
//! mixer (where each voice comes from and each listener hears from). An
//! entry holds the member's drone itself (what the host predicts of it,
//! evaluated at any time by whoever reads) and its character's latest
//! frame. Times are seconds on the host's clock ([`Poses::now_s`], the
//! mixer's frame zero). Plain code over `std::sync`; imports nothing of
//! this crate.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock};
use std::time::Instant;

use glam::Vec3;
use world::AvatarId;
use world::reckon::{Drone, Model};

/// One member's published pose.
#[derive(Debug)]
pub struct Entry {
    /// The host's drone of the member: fed its states, evaluated at the
    /// reader's time.
    pub drone: Drone,
    /// Its character as drawn at the avatar's last frame; `None` while it
    /// is not animated (nobody sees it and it is not busy).
    pub frame: Option<net::AvatarPose>,
}

/// One member's entry, shared by its avatar (the writer) and the readers.
#[derive(Debug)]
pub struct Slot(Mutex<Entry>);

impl Slot {
    #[must_use]
    pub fn new() -> Self {
        Self(Mutex::new(Entry {
            drone: Drone::new(Model::Ours),
            frame: None,
        }))
    }

    /// The entry, locked for a moment (hold it for no longer than a read or
    /// a write: the mixer's tick reads every member's).
    pub fn lock(&self) -> MutexGuard<'_, Entry> {
        // Plain data written whole: a poisoned lock is still good.
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Where the drone stands at `now_s`: root and heading.
    #[must_use]
    pub fn place(&self, now_s: f64) -> Option<(Vec3, f32)> {
        self.lock().drone.pose(now_s)
    }

    /// The walker's stride at `now_s` as the drone's gait gives it: period
    /// (s) and phase (0..1); `None` without a gait.
    #[must_use]
    pub fn stride(&self, now_s: f64) -> Option<(f32, f32)> {
        self.lock().drone.stride(now_s)
    }
}

impl Default for Slot {
    fn default() -> Self {
        Self::new()
    }
}

/// Every member's entry, and the count of avatar actors running.
#[derive(Debug)]
pub struct Poses {
    t0: Instant,
    slots: RwLock<HashMap<AvatarId, Arc<Slot>>>,
    live: AtomicUsize,
}

impl Poses {
    /// An empty table on the clock that starts at `t0`.
    #[must_use]
    pub fn new(t0: Instant) -> Self {
        Self {
            t0,
            slots: RwLock::new(HashMap::new()),
            live: AtomicUsize::new(0),
        }
    }

    /// The host's clock now, seconds.
    #[must_use]
    pub fn now_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, HashMap<AvatarId, Arc<Slot>>> {
        self.slots.read().unwrap_or_else(PoisonError::into_inner)
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, HashMap<AvatarId, Arc<Slot>>> {
        self.slots.write().unwrap_or_else(PoisonError::into_inner)
    }

    /// A member's entry, made if it has none.
    pub fn slot(&self, id: AvatarId) -> Arc<Slot> {
        if let Some(s) = self.read().get(&id) {
            return s.clone();
        }
        self.write().entry(id).or_default().clone()
    }

    /// A member's entry, if it has one.
    #[must_use]
    pub fn get(&self, id: AvatarId) -> Option<Arc<Slot>> {
        self.read().get(&id).cloned()
    }

    /// Forgets a member's entry.
    pub fn remove(&self, id: AvatarId) {
        self.write().remove(&id);
    }

    /// Members with an entry.
    #[must_use]
    pub fn len(&self) -> usize {
        self.read().len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Where every member's drone stands at `now_s`.
    #[cfg(test)]
    #[must_use]
    pub fn places(&self, now_s: f64) -> Vec<(AvatarId, (Vec3, f32))> {
        self.read()
            .iter()
            .filter_map(|(id, s)| Some((*id, s.place(now_s)?)))
            .collect()
    }

    /// Every animated member's latest frame, by id.
    #[must_use]
    pub fn frames(&self) -> Vec<net::AvatarPose> {
        let mut out: Vec<net::AvatarPose> = self
            .read()
            .values()
            .filter_map(|s| s.lock().frame.clone())
            .collect();
        out.sort_by_key(|p| p.id);
        out
    }

    /// An avatar actor started (`true`) or stopped.
    pub fn count_avatar(&self, started: bool) {
        if started {
            self.live.fetch_add(1, Ordering::Relaxed);
        } else {
            self.live.fetch_sub(1, Ordering::Relaxed);
        }
    }

    /// Avatar actors running now.
    #[must_use]
    pub fn avatars(&self) -> usize {
        self.live.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::AvatarState;

    #[test]
    fn one_entry_per_member_read_by_anyone_at_their_time() {
        let poses = Poses::new(Instant::now());
        let a = poses.slot(1);
        assert!(Arc::ptr_eq(&a, &poses.slot(1)));
        let walking = AvatarState {
            velocity_world: Vec3::X,
            motion: world::MotionState::Walking,
            ..AvatarState::default()
        };
        a.lock().drone.receive(walking, 0.0);
        poses.slot(2);
        assert_eq!(poses.len(), 2);
        // Member 2 has no state yet: not placed.
        let places = poses.places(0.5);
        assert_eq!(places.len(), 1);
        assert!((places[0].1.0.x - 0.5).abs() < 0.05, "{places:?}");
        poses.remove(1);
        assert!(poses.get(1).is_none());
        assert!(poses.frames().is_empty());
    }

    #[test]
    fn the_stride_is_the_gait_the_member_sent() {
        let slot = Slot::new();
        assert_eq!(slot.stride(0.0), None, "no state, no stride");
        let walking = AvatarState {
            velocity_world: Vec3::Z,
            motion: world::MotionState::Walking,
            gait: Some(world::state::Gait::new(
                0,
                1.2,
                [0.05, 0.0, 0.0, 0.0],
                [[0.0; 4]; 3],
            )),
            ..AvatarState::default()
        };
        slot.lock().drone.receive(walking, 0.0);
        let (period, phase) = slot.stride(0.3).expect("a stride");
        assert!((period - 1.2).abs() < 1e-3, "{period}");
        assert!((phase - 0.25).abs() < 0.02, "{phase}");
    }
}
