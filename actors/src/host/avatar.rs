//! A member's avatar on the host: the Avatar actor, one per member of the
//! zone (here or on another host of a cluster), owning the member's drone
//! (dead reckoning, fed its states), its animated `world::anim::Character`
//! built from the member's own skeleton, and the gestures the zone tells
//! it of (press, point, sit, stand, wave, nod, look, a raised hand). It publishes both in
//! its entry of the host's pose source ([`crate::host::poses`]), where the
//! zone and the mixer read them. Animation runs here, from high-level
//! state, never from joint angles over the wire.
//!
//! Only what someone will see is animated: an avatar some watcher hears
//! of (the zone says so, [`Wanted`]), or one whose character is
//! [`busy`](Character::busy) (a gesture, a nod, sitting, a head turning),
//! which time must move on whether seen or not. The rest only follow
//! their drones, with no timer running; one left alone is placed where
//! its drone stands when it is wanted again.
//!
//! The zone feeds the drone through [`AvatarHandle`] (a short lock of the
//! avatar's entry, never a wait on the actor) and tells the actor the rest
//! fire-and-forget. Uses `crate::host::poses`.

use std::sync::Arc;
use std::time::Duration;

use actix::prelude::*;
use glam::Vec3;
use world::anim::{Character, Pose};
use world::body::Body;
use world::objects::{Chair, Expression, Gesture};
use world::{AvatarId, AvatarState};

use crate::host::poses::{Poses, Slot};

/// How often a wanted (or busy) avatar is animated: 30 frames a second,
/// what viewers are streamed.
pub const ANIMATE_EVERY: Duration = Duration::from_millis(33);

/// A member's animated body as the host shows it: the pose, its joints in
/// the world, and the beam or the reached palm of a gesture.
#[derive(Debug, Clone)]
pub struct Animation {
    pub pose: Pose,
    pub world: world::anim::World,
    pub beam: Option<(Vec3, Vec3)>,
    pub palm: Option<(Vec3, bool)>,
    pub sitting: bool,
}

/// The character of one member and how it was last drawn: plain code the
/// actor runs.
pub struct Figure {
    character: Character,
    /// Drawn at the last frame: time, floor position and heading; `None`
    /// when not animated at the last frame (so to be placed afresh).
    last: Option<(f64, Vec3, f32)>,
    /// `pose` is the character's at the last frame (not a stale one from
    /// before it was left alone, nor the rest pose before its first).
    posed: bool,
    /// Sitting (or walking to sit): the character moves itself.
    seated: bool,
    pose: Pose,
}

impl Figure {
    /// A character of the member's own body; `None` (with the reason in
    /// the log) when the body cannot be rigged.
    #[must_use]
    pub fn new(id: AvatarId, body: &Body) -> Option<Self> {
        match Character::new(body.clone()) {
            Ok(character) => {
                let pose = character.rig().rest_pose();
                Some(Self {
                    character,
                    last: None,
                    posed: false,
                    seated: false,
                    pose,
                })
            }
            Err(e) => {
                tracing::warn!(id, error = %e, "cannot animate this member's avatar");
                None
            }
        }
    }

    /// Whether time must move it on though nobody sees it.
    #[must_use]
    pub fn busy(&self) -> bool {
        self.character.busy()
    }

    /// Not animated any more until wanted: placed afresh next time.
    pub fn leave_alone(&mut self) {
        self.last = None;
        self.posed = false;
    }

    /// One frame at `now_s`, the drone standing at `place`: the first after
    /// being left alone places the character there; the next ones follow
    /// it.
    pub fn step(&mut self, place: Option<(Vec3, f32)>, now_s: f64) {
        let Some((p, h)) = place else {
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

    /// Brings the character to `now_s` if the frames left it alone, so
    /// that what is asked of it is current: placed where its drone stands,
    /// at rest there.
    pub fn refresh(&mut self, place: Option<(Vec3, f32)>, now_s: f64) {
        if self.posed {
            return;
        }
        self.step(place, now_s);
        if let Some((_, floor, h)) = self.last
            && !self.posed
        {
            self.pose = self.character.track(floor, h, Vec3::ZERO, 0.0, 0.0);
            self.posed = true;
        }
    }

    /// Plays a gesture the zone applied (`chair`: the one a `Sit` names),
    /// on the character brought to `now_s` first (the arm to use depends
    /// on where it stands). One the body cannot make (no arm, no legs) is
    /// skipped, with the reason in the log.
    pub fn gesture(
        &mut self,
        id: AvatarId,
        g: &Gesture,
        chair: Option<&Chair>,
        place: Option<(Vec3, f32)>,
        now_s: f64,
    ) {
        self.refresh(place, now_s);
        let c = &mut self.character;
        let done = match g {
            Gesture::Press { point, normal } => c.press(*point, *normal),
            Gesture::Point { target } => c.point(*target),
            Gesture::Sit { .. } => match chair {
                Some(chair) => {
                    self.seated = true;
                    c.go_sit(chair)
                }
                None => Ok(()),
            },
            Gesture::Stand { .. } => {
                self.seated = false;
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

    /// The member's loudness as a talker, 0 to 1 (its head moves with it).
    pub fn talk(&mut self, level: f32) {
        self.character.talk(level);
    }

    /// Turns the head: yaw left and pitch up, degrees (within ±80°).
    pub fn look(&mut self, id: AvatarId, yaw_deg: f32, pitch_deg: f32) {
        if let Err(e) = self
            .character
            .look(yaw_deg.to_radians(), pitch_deg.to_radians())
        {
            tracing::debug!(id, error = %e, "look not played");
        }
    }

    /// The character as drawn at the last frame, for watchers: pelvis,
    /// heading, the joints relative to the pelvis in millimetres and every
    /// part's rotation (`Part::ALL` order), and a pointing beam (4 m long) if any; `None`
    /// when it was not animated then.
    #[must_use]
    pub fn frame(&self, id: AvatarId) -> Option<net::AvatarPose> {
        use world::body::Part;
        if !self.posed {
            return None;
        }
        let (_, _, heading) = self.last?;
        let w = self.character.world();
        let root = w.pos(Part::Pelvis);
        let mm = |v: Vec3| {
            let d = (v - root) * 1000.0;
            [d.x, d.y, d.z].map(|x| x.round().clamp(-32_000.0, 32_000.0) as i16)
        };
        Some(net::AvatarPose {
            id,
            root,
            heading,
            joints_mm: Part::ALL.iter().map(|p| mm(w.pos(*p))).collect(),
            rot: world::anim::quant::wire_rotations(&self.pose),
            beam: self.character.beam().map(|(o, d)| [o, o + d * 4.0]),
        })
    }

    /// The character now, as [`Animation`].
    #[must_use]
    pub fn animation(&self) -> Animation {
        let c = &self.character;
        Animation {
            pose: self.pose,
            world: c.world(),
            beam: c.beam(),
            palm: c.palm_reached(),
            sitting: c.sitting().is_some(),
        }
    }
}

/// The actor shell: one member's figure, its entry in the pose source,
/// and whether someone will see it.
pub struct Avatar {
    id: AvatarId,
    figure: Option<Figure>,
    slot: Arc<Slot>,
    poses: Arc<Poses>,
    wanted: bool,
    /// The frame timer, while wanted or busy.
    ticking: Option<SpawnHandle>,
}

/// Someone will see it (a watcher hears of it), or nobody will.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Wanted(pub bool);

/// The member wears a body (its own, once fetched from a cluster).
#[derive(Message)]
#[rtype(result = "()")]
pub struct Wear(pub Arc<Body>);

/// What the zone made the member do: a gesture it applied (sat on
/// `chair`, pressed, pointed, stood, expressed).
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Did {
    pub gesture: Gesture,
    /// The chair a `Sit` names, as the room holds it.
    pub chair: Option<Chair>,
}

/// Where a member steered by the host looks, degrees.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct LookAt {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
}

/// How loud the member talks now, 0 (silent) to 1: its head moves with
/// it (`world::anim::talk`).
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Talking(pub f32);

/// Raise the member's hand and keep it up (`true`), or lower it.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct RaiseHand(pub bool);

/// The character now (brought up to date if nobody watches it).
#[derive(Message, Debug)]
#[rtype(result = "Option<Animation>")]
pub struct Animate;

/// The member left: the actor stops.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct Stop;

impl Avatar {
    fn now_s(&self) -> f64 {
        self.poses.now_s()
    }

    fn place(&self, now_s: f64) -> Option<(Vec3, f32)> {
        self.slot.place(now_s)
    }

    /// Keeps the frame timer running while there is something to draw.
    fn wake(&mut self, ctx: &mut Context<Self>) {
        let busy = self.figure.as_ref().is_some_and(Figure::busy);
        if self.ticking.is_none() && self.figure.is_some() && (self.wanted || busy) {
            self.ticking = Some(ctx.run_interval(ANIMATE_EVERY, |act, ctx| act.tick(ctx)));
        }
    }

    /// One frame, published; an avatar nobody sees and that is not busy is
    /// left alone and its timer stopped.
    fn tick(&mut self, ctx: &mut Context<Self>) {
        let now = self.now_s();
        let place = self.place(now);
        let Some(f) = self.figure.as_mut() else {
            return;
        };
        if !(self.wanted || f.busy()) {
            f.leave_alone();
            self.slot.lock().frame = None;
            if let Some(h) = self.ticking.take() {
                ctx.cancel_future(h);
            }
            return;
        }
        // The walk cycle runs at the stride the member's gait sends.
        f.character.set_stride_clock(self.slot.stride(now));
        f.step(place, now);
        let frame = f.frame(self.id);
        self.slot.lock().frame = frame;
    }
}

impl Actor for Avatar {
    type Context = Context<Self>;

    fn started(&mut self, ctx: &mut Self::Context) {
        self.poses.count_avatar(true);
        self.wake(ctx);
    }

    fn stopped(&mut self, _ctx: &mut Self::Context) {
        self.poses.count_avatar(false);
    }
}

impl Handler<Wanted> for Avatar {
    type Result = ();

    fn handle(&mut self, msg: Wanted, ctx: &mut Self::Context) {
        self.wanted = msg.0;
        self.wake(ctx);
    }
}

impl Handler<Wear> for Avatar {
    type Result = ();

    fn handle(&mut self, msg: Wear, ctx: &mut Self::Context) {
        self.figure = Figure::new(self.id, &msg.0);
        self.slot.lock().frame = None;
        self.wake(ctx);
    }
}

impl Handler<Did> for Avatar {
    type Result = ();

    fn handle(&mut self, msg: Did, ctx: &mut Self::Context) {
        let now = self.now_s();
        let place = self.place(now);
        if let Some(f) = self.figure.as_mut() {
            f.gesture(self.id, &msg.gesture, msg.chair.as_ref(), place, now);
        }
        self.wake(ctx);
    }
}

impl Handler<RaiseHand> for Avatar {
    type Result = ();

    fn handle(&mut self, msg: RaiseHand, ctx: &mut Self::Context) {
        let now = self.now_s();
        let place = self.place(now);
        if let Some(f) = self.figure.as_mut() {
            f.refresh(place, now);
            if let Err(e) = f.character.raise_hand(msg.0) {
                tracing::info!(id = self.id, error = %e, "raised hand not shown");
            }
        }
        self.wake(ctx);
    }
}

impl Handler<LookAt> for Avatar {
    type Result = ();

    fn handle(&mut self, msg: LookAt, ctx: &mut Self::Context) {
        if let Some(f) = self.figure.as_mut() {
            f.look(self.id, msg.yaw_deg, msg.pitch_deg);
        }
        self.wake(ctx);
    }
}

impl Handler<Talking> for Avatar {
    type Result = ();

    fn handle(&mut self, msg: Talking, ctx: &mut Self::Context) {
        if let Some(f) = self.figure.as_mut() {
            f.talk(msg.0);
        }
        self.wake(ctx);
    }
}

impl Handler<Animate> for Avatar {
    type Result = Option<Animation>;

    fn handle(&mut self, _msg: Animate, _ctx: &mut Self::Context) -> Self::Result {
        let now = self.now_s();
        let place = self.place(now);
        let f = self.figure.as_mut()?;
        f.refresh(place, now);
        Some(f.animation())
    }
}

impl Handler<Stop> for Avatar {
    type Result = ();

    fn handle(&mut self, _msg: Stop, ctx: &mut Self::Context) {
        ctx.stop();
    }
}

/// The zone's hold on one member's avatar: the actor's address, and its
/// entry of the pose source, which the zone feeds the member's states
/// into and reads where it stands from, without waiting on the actor.
pub struct AvatarHandle {
    addr: Addr<Avatar>,
    slot: Arc<Slot>,
    poses: Arc<Poses>,
    /// What the zone last told it of being seen.
    wanted: bool,
}

impl AvatarHandle {
    /// Starts member `id`'s avatar on `arbiter`, wearing `body`, its entry
    /// put in `poses`.
    #[must_use]
    pub fn start(id: AvatarId, body: &Body, poses: &Arc<Poses>, arbiter: &ArbiterHandle) -> Self {
        let slot = poses.slot(id);
        let figure = Figure::new(id, body);
        let (s, p) = (slot.clone(), poses.clone());
        let addr = Avatar::start_in_arbiter(arbiter, move |_| Avatar {
            id,
            figure,
            slot: s,
            poses: p,
            wanted: false,
            ticking: None,
        });
        Self {
            addr,
            slot,
            poses: poses.clone(),
            wanted: false,
        }
    }

    /// The member's latest state, taken into its drone now.
    pub fn feed(&self, state: AvatarState) {
        let now = self.poses.now_s();
        self.slot.lock().drone.receive(state, now);
    }

    /// Brings the drone to rest where it stands now; the state that says
    /// so, for the other drones (`None` before any state, or when it
    /// already stands still).
    pub fn halt(&self) -> Option<AvatarState> {
        let now = self.poses.now_s();
        self.slot.lock().drone.halt(now)
    }

    /// A round trip to the member measured, seconds.
    pub fn observe_rtt(&self, rtt_s: f64) {
        let now = self.poses.now_s();
        self.slot.lock().drone.observe_rtt(rtt_s, now);
    }

    /// Where the drone stands now.
    #[must_use]
    pub fn place(&self) -> Option<(Vec3, f32)> {
        self.slot.place(self.poses.now_s())
    }

    /// Where the drone stands now and the member's clock as it estimates
    /// it (µs), for the member's own echo.
    #[must_use]
    pub fn echo(&self) -> Option<(u64, Vec3, f32)> {
        let now = self.poses.now_s();
        let e = self.slot.lock();
        let (pos, heading) = e.drone.pose(now)?;
        Some((e.drone.sender_time_us(now), pos, heading))
    }

    /// Tells it whether someone will see it, if that changed.
    pub fn set_wanted(&mut self, wanted: bool) {
        if self.wanted != wanted {
            self.wanted = wanted;
            self.addr.do_send(Wanted(wanted));
        }
    }

    /// Tells it something, fire-and-forget.
    pub fn tell<M>(&self, msg: M)
    where
        M: Message<Result = ()> + Send + 'static,
        Avatar: Handler<M>,
    {
        self.addr.do_send(msg);
    }

    /// The character now.
    pub fn animation(&self) -> impl Future<Output = Option<Animation>> + 'static {
        let sent = self.addr.send(Animate);
        async move { sent.await.ok().flatten() }
    }

    /// The member left: its entry goes, the actor stops.
    pub fn stop(self, id: AvatarId) {
        self.poses.remove(id);
        self.addr.do_send(Stop);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        Figure::new(1, &world::hanim::default_avatar().body).expect("the default avatar rigs")
    }

    #[test]
    fn a_figure_left_alone_is_placed_afresh_then_follows_its_drone() {
        let mut f = figure();
        f.step(Some((Vec3::new(1.0, 0.0, 2.0), 0.0)), 0.0);
        assert!(f.frame(1).is_none(), "placed, not yet posed");
        f.step(Some((Vec3::new(1.1, 0.0, 2.0), 0.0)), 0.1);
        let frame = f.frame(1).expect("posed at the second frame");
        assert!((frame.root.x - 1.1).abs() < 0.2, "{:?}", frame.root);
        f.leave_alone();
        assert!(f.frame(1).is_none());
        f.step(Some((Vec3::new(5.0, 0.0, 0.0), 0.0)), 3.0);
        f.step(Some((Vec3::new(5.0, 0.0, 0.0), 0.0)), 3.033);
        let frame = f.frame(1).unwrap();
        assert!(
            (frame.root.x - 5.0).abs() < 0.2,
            "placed anew: {:?}",
            frame.root
        );
    }

    #[test]
    fn a_gesture_makes_it_busy_and_a_refresh_poses_it_where_the_drone_stands() {
        let mut f = figure();
        assert!(!f.busy());
        f.gesture(
            1,
            &Gesture::Express {
                expression: Expression::Wave,
            },
            None,
            Some((Vec3::new(0.0, 0.0, 3.0), 0.0)),
            0.0,
        );
        assert!(f.busy(), "a wave takes time");
        let a = f.animation();
        assert!(!a.sitting);
        assert!(f.frame(1).is_some(), "refreshed before the gesture");
    }

    #[actix_rt::test]
    async fn the_actor_publishes_frames_while_wanted_and_counts_itself() {
        let poses = Arc::new(Poses::new(std::time::Instant::now()));
        let body = world::hanim::default_avatar().body;
        let mut h = AvatarHandle::start(7, &body, &poses, &Arbiter::current());
        h.feed(AvatarState::default());
        assert!(h.place().is_some());
        h.set_wanted(true);
        tokio::time::sleep(ANIMATE_EVERY * 4).await;
        assert_eq!(poses.avatars(), 1);
        assert_eq!(poses.frames().len(), 1, "a wanted avatar is drawn");
        assert!(h.animation().await.is_some());
        h.set_wanted(false);
        tokio::time::sleep(ANIMATE_EVERY * 3).await;
        assert!(poses.frames().is_empty(), "nobody sees it: not drawn");
        h.stop(7);
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert_eq!(poses.avatars(), 0);
        assert!(poses.is_empty());
    }
}
