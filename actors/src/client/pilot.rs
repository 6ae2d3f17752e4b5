//! The Pilot actor: samples the participant's viewpoint (a driver) at 60 Hz
//! and runs dead reckoning on it (`world::reckon`): it sends the Client an
//! update only when the shared prediction drifts past the zone's
//! thresholds, when motion starts or stops, or on a heartbeat.
//!
//! Scripted drivers that know their own velocity and turn rate (still,
//! line, circle) are direct control: the pilot sends on input changes only
//! and the drones are exact between. Recorded motion (BVH) is sampled and
//! estimated, with the stride forecast (`ours`).
//!
//! It also says which acoustic place (`world::places`) the viewpoint has
//! come into as it crosses a boundary ([`InPlace`]).
//!
//! The pilot also checks the host's echo of its drone against the truth at
//! the same instant of the pilot's clock (that is what the others see, and
//! goes into the report), and against what the drones should be showing
//! (a difference means an update went missing, and is repaired at once).

use std::time::{Duration, Instant};

use actix::prelude::*;
use net::DroneEcho;
use world::angle::wrap_angle;
use world::reckon::{Model, PilotReckoner, Policy};
use world::{AvatarState, Driver, Viewpoint};

/// A state the pilot wants sent.
#[derive(Message, Debug, Clone, Copy)]
#[rtype(result = "()")]
pub struct PilotState(pub AvatarState);

/// The viewpoint came into this acoustic place (its id), or out of
/// every place (`None`).
#[derive(Message, Debug, Clone)]
#[rtype(result = "()")]
pub struct InPlace(pub Option<String>);

/// The host's drone of this avatar, to be compared with the truth.
#[derive(Message, Debug, Clone, Copy)]
#[rtype(result = "()")]
pub struct Echo(pub DroneEcho);

/// Send the next sample whatever its drift (the client is on a new
/// connection, to a host that may hold no state of this avatar).
#[derive(Message, Debug, Clone, Copy)]
#[rtype(result = "()")]
pub struct Resend;

/// How far the host's drone was from the truth at one echo.
#[derive(Message, Debug, Clone, Copy)]
#[rtype(result = "()")]
pub struct DroneError {
    pub pos_m: f32,
    pub heading_deg: f32,
}

pub struct Pilot {
    driver: Driver,
    start: Viewpoint,
    reckoner: PilotReckoner,
    t0: Instant,
    sample_every: Duration,
    client: Recipient<PilotState>,
    errors: Recipient<DroneError>,
    /// The zone's places, the one the viewpoint is in, and who to tell
    /// when that changes.
    places: Vec<world::places::Place>,
    place: Option<usize>,
    placed: Option<Recipient<InPlace>>,
}

impl Pilot {
    /// `sample_hz` is the driver's sampling rate; `policy` the zone's.
    #[must_use]
    pub fn new(
        driver: Driver,
        start: Viewpoint,
        sample_hz: f32,
        policy: Policy,
        client: Recipient<PilotState>,
        errors: Recipient<DroneError>,
    ) -> Self {
        let model = if driver.rates_at(start, 0.0).is_some() {
            Model::Circle
        } else {
            Model::Ours
        };
        Self {
            driver,
            start,
            reckoner: PilotReckoner::new(model, policy),
            t0: Instant::now(),
            sample_every: Duration::from_secs_f32(1.0 / sample_hz.max(1.0)),
            client,
            errors,
            places: Vec::new(),
            place: None,
            placed: None,
        }
    }

    /// Tells `to` which of `places` the viewpoint is in whenever that
    /// changes (it starts in none).
    #[must_use]
    pub fn with_places(
        mut self,
        places: Vec<world::places::Place>,
        to: Recipient<InPlace>,
    ) -> Self {
        self.places = places;
        self.placed = Some(to);
        self
    }

    fn tick(&mut self, ctx: &mut Context<Self>) {
        let t = self.t0.elapsed();
        let time_us = u64::try_from(t.as_micros()).unwrap_or(u64::MAX);
        let t_s = t.as_secs_f32();
        let vp = self.driver.viewpoint_at(self.start, t_s);
        if let Some(to) = &self.placed {
            let now = world::places::place_at(&self.places, vp.pos_world.x, vp.pos_world.z);
            if now != self.place {
                self.place = now;
                let _ = to.try_send(InPlace(now.map(|i| self.places[i].id.clone())));
            }
        }
        let update = match self.driver.rates_at(self.start, t_s) {
            Some((v, w)) => self
                .reckoner
                .direct(time_us, vp.pos_world, vp.heading, v, w),
            None => self.reckoner.sample_body(
                time_us,
                vp.pos_world,
                vp.heading,
                self.driver.feet_at(self.start, t_s),
            ),
        };
        if let Some(u) = update
            && self.client.try_send(PilotState(u.state)).is_err()
        {
            // The client is gone (or hopelessly behind): stop sampling.
            ctx.stop();
        }
    }
}

impl Actor for Pilot {
    type Context = Context<Self>;

    fn started(&mut self, ctx: &mut Self::Context) {
        self.t0 = Instant::now();
        ctx.run_interval(self.sample_every, Self::tick);
    }
}

impl Handler<Echo> for Pilot {
    type Result = ();

    /// Compares the host's drone with where the driver really had the
    /// viewpoint at the echo's instant.
    fn handle(&mut self, msg: Echo, ctx: &mut Self::Context) {
        let e = msg.0;
        // An echo that disagrees with what the drones should show means an
        // update went missing: repair it.
        if let Some(u) = self.reckoner.echo(e.time_us, e.pos_world, e.heading)
            && self.client.try_send(PilotState(u.state)).is_err()
        {
            ctx.stop();
        }
        let truth = self
            .driver
            .viewpoint_at(self.start, e.time_us as f32 * 1e-6);
        let _ = self.errors.try_send(DroneError {
            pos_m: (e.pos_world - truth.pos_world).length(),
            heading_deg: wrap_angle(e.heading - truth.heading).abs().to_degrees(),
        });
    }
}

impl Handler<Resend> for Pilot {
    type Result = ();

    fn handle(&mut self, _msg: Resend, _ctx: &mut Self::Context) {
        self.reckoner.resend();
    }
}
