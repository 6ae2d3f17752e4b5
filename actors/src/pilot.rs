//! The Pilot actor: samples the participant's viewpoint (a driver) and hands
//! avatar states to the Client to send.
//!
//! For now it sends at a fixed modest rate, plus at once whenever the motion
//! state changes; the dead-reckoning issue replaces the rate with the
//! threshold policy of `world::reckon`.

use std::time::{Duration, Instant};

use actix::prelude::*;
use world::{AvatarState, Driver, Sampler, Viewpoint};

/// A state the pilot wants sent.
#[derive(Message, Debug, Clone, Copy)]
#[rtype(result = "()")]
pub struct PilotState(pub AvatarState);

pub struct Pilot {
    driver: Driver,
    start: Viewpoint,
    sampler: Sampler,
    t0: Instant,
    sample_every: Duration,
    send_every: Duration,
    last_sent: Option<(Instant, world::MotionState)>,
    samples: u64,
    client: Recipient<PilotState>,
}

impl Pilot {
    /// `sample_hz` is the driver's sampling rate, `send_hz` the update rate.
    #[must_use]
    pub fn new(
        driver: Driver,
        start: Viewpoint,
        sample_hz: f32,
        send_hz: f32,
        client: Recipient<PilotState>,
    ) -> Self {
        Self {
            driver,
            start,
            sampler: Sampler::new(),
            t0: Instant::now(),
            sample_every: Duration::from_secs_f32(1.0 / sample_hz.max(1.0)),
            send_every: Duration::from_secs_f32(1.0 / send_hz.max(0.1)),
            last_sent: None,
            samples: 0,
            client,
        }
    }

    fn tick(&mut self, ctx: &mut Context<Self>) {
        let now = Instant::now();
        let t = now.duration_since(self.t0);
        let time_us = u64::try_from(t.as_micros()).unwrap_or(u64::MAX);
        let vp = self.driver.viewpoint_at(self.start, t.as_secs_f32());
        let state = self.sampler.sample(time_us, vp);
        let due = match self.last_sent {
            None => true,
            Some((at, motion)) => {
                motion != state.motion || now.duration_since(at) >= self.send_every
            }
        };
        self.samples += 1;
        // The very first sample has no velocity yet; wait for the second.
        if due && self.samples >= 2 {
            if self.client.try_send(PilotState(state)).is_err() {
                // The client is gone (or hopelessly behind): stop sampling.
                ctx.stop();
                return;
            }
            self.last_sent = Some((now, state.motion));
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
