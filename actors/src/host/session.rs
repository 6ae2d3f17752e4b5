//! The Session actor: one per WebSocket connection on the host.
//!
//! It turns frames into typed messages for the Zone and the Zone's messages
//! into frames. Every inbound byte is hostile: each bad frame is answered
//! with an [`ErrorMsg`] naming the problem, and a session that keeps sending
//! bad frames (more than `max_strikes` within `strike_window`) is closed.
//! Reading is the actor's stream; writing goes through a bounded
//! [`Outlet`] to a writer task, so a slow socket never blocks the actor and
//! never makes the host buffer without end: a member that cannot keep up is
//! disconnected with [`LeaveReason::Behind`] (see [`crate::conn::outbox`]). Every
//! frame a member sends is counted against its rate limits
//! ([`crate::conn::rate`]); a breach is answered with [`ErrorCode::RateLimited`]
//! now and then, and counts as a strike. An intent over its limit is also
//! answered, every time, with its outcome: refused, `rate_limited`, with
//! when to send it again.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use actix::prelude::*;
use axum::extract::ws::{CloseFrame, Message};
use net::codec::is_foreign_hello;
use net::{
    ClientMsg, Encoding, ErrorCode, ErrorMsg, Frame, HostPong, IntentOutcome, LeaveReason, Limits,
    Outcome, Reject, RejectReason, ServerMsg, WireMessage, decode, encode,
};
use world::AvatarId;
use world::objects::{Intent, Refusal};
use world::steer::Steer;

use crate::avatars;
use crate::conn::nearby::Nearby;
use crate::conn::outbox::{Behind, Kind, OutboxLimits, Outlet};
use crate::conn::outgoing::{Conn, Outbound, to_message};
use crate::conn::rate::{Limited, Limiter, RateLimits};
use crate::host::mixer::{Audio, Forget, Listen, VoiceIn};
use crate::host::zone::{Admissible, ApplyIntent, Join, Leave, Look, Meet, Rtt, UpdateState, Zone};
use audio::clock::MixerClock;

/// WebSocket close codes we use: [`net::close`], shared with the clients.
pub use net::close as close_code;

/// How often the host samples a pilot it runs from input (60 Hz, as a
/// native pilot samples its driver).
const STEER_EVERY: Duration = Duration::from_micros(16_667);

/// A head turn smaller than this (degrees) is not worth a look gesture.
const LOOK_STEP_DEG: f32 = 1.0;

/// Numbers every connection of the process, so none is mistaken for
/// another.
static NEXT_CONN: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// How long a closing session waits for the peer's answering close.
const CLOSE_GRACE: Duration = Duration::from_secs(1);

/// Limits and timing of every session on a host.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub limits: Limits,
    /// How often the host pings a quiet client.
    pub heartbeat: Duration,
    /// Silence after which a joined session is dropped.
    pub timeout: Duration,
    /// How long a connection may take to send its hello (at least
    /// `timeout`). A message is heard only once it has all arrived, and a
    /// hello may carry a 4 MiB avatar: on a 1 Mbit/s uplink that takes half
    /// a minute, all of it silence by `timeout`'s measure.
    pub hello_timeout: Duration,
    /// Bad frames tolerated within `strike_window` before closing.
    pub max_strikes: usize,
    pub strike_window: Duration,
    /// What each connection may send.
    pub rates: RateLimits,
    /// How much may wait to be sent to each connection.
    pub outbox: OutboxLimits,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            limits: Limits::default(),
            heartbeat: Duration::from_secs(1),
            timeout: Duration::from_secs(5),
            hello_timeout: Duration::from_secs(60),
            max_strikes: 10,
            strike_window: Duration::from_secs(10),
            rates: RateLimits::default(),
            outbox: OutboxLimits::default(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    AwaitingHello,
    Joined(AvatarId),
    Closed,
}

pub struct Session {
    /// Where errors and rate-limit drops are counted, if anywhere.
    metrics: Option<crate::host::metrics::Metrics>,
    zone: Addr<Zone>,
    cfg: Arc<SessionConfig>,
    out: Arc<Outlet<Message>>,
    /// False once the close is queued: nothing more is written.
    writing: bool,
    peer: SocketAddr,
    phase: Phase,
    encoding: Option<Encoding>,
    last_heard: Instant,
    strikes: VecDeque<Instant>,
    leave_reason: LeaveReason,
    /// The peer has sent its close frame.
    peer_closed: bool,
    nonce: u64,
    /// This connection's number in the host, for the zone to tell it from
    /// a resumed member's later one.
    conn: u64,
    /// The last ping sent and when, for round-trip times.
    ping_sent: Option<(u64, Instant)>,
    /// The host's mixer, when voice is on.
    audio: Option<Addr<Audio>>,
    /// Where a participant steering by input starts, the room's bounds and
    /// the zone's policy (from the welcome).
    steer_from: Option<(
        world::Viewpoint,
        world::objects::room::Bounds,
        world::reckon::Policy,
    )>,
    /// The pilot the host runs for this participant, once it sends input.
    steer: Option<Steer>,
    /// The steered pilot's clock starts here.
    steer_t0: Instant,
    /// The head look last handed to the zone, degrees.
    look: (f32, f32),
    clock: Option<MixerClock>,
    limiter: Limiter,
    /// Who is connected here and where, as the zone published it: this
    /// member's states go to its near band from this thread.
    nearby: Option<Arc<Nearby>>,
}

impl Session {
    #[must_use]
    pub fn new(
        zone: Addr<Zone>,
        cfg: Arc<SessionConfig>,
        out: Arc<Outlet<Message>>,
        peer: SocketAddr,
    ) -> Self {
        Self {
            limiter: Limiter::new(cfg.rates, Instant::now()),
            zone,
            cfg,
            out,
            writing: true,
            peer,
            phase: Phase::AwaitingHello,
            encoding: None,
            last_heard: Instant::now(),
            strikes: VecDeque::new(),
            leave_reason: LeaveReason::Disconnected,
            peer_closed: false,
            nonce: 0,
            conn: NEXT_CONN.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            ping_sent: None,
            audio: None,
            steer_from: None,
            steer: None,
            steer_t0: Instant::now(),
            look: (0.0, 0.0),
            clock: None,
            nearby: None,
            metrics: None,
        }
    }

    /// Counts errors sent and rate-limit drops into `metrics`.
    #[must_use]
    pub fn with_metrics(mut self, metrics: crate::host::metrics::Metrics) -> Self {
        self.metrics = Some(metrics);
        self
    }

    /// Relays this member's states to its near band itself, from `nearby`
    /// (see [`crate::conn::nearby`]); without it, the zone relays them all.
    #[must_use]
    pub fn with_nearby(mut self, nearby: Arc<Nearby>) -> Self {
        self.nearby = Some(nearby);
        self
    }

    /// A pilot update, native or the host's own: to the zone (which feeds
    /// the member's avatar, whose drone the mixer places its voice by).
    fn publish(&self, id: AvatarId, state: world::AvatarState) {
        // The near band from here, at once; the zone sends the rest.
        let sent = self
            .nearby
            .as_ref()
            .map_or_else(Vec::new, |n| n.relay(id, &self.out, state));
        self.zone.do_send(UpdateState { id, state, sent });
    }

    fn steer_time_us(&self) -> u64 {
        u64::try_from(self.steer_t0.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    /// Input from a participant whose pilot the host runs: the first one
    /// places the avatar and starts sampling; each one moves the pilot on
    /// with the keys it held and tells the drones of the new keys at once.
    fn on_input(&mut self, id: AvatarId, input: net::InputMsg, ctx: &mut Context<Self>) {
        if self.steer.is_none() {
            let Some((start, bounds, policy)) = self.steer_from else {
                return;
            };
            self.steer_t0 = Instant::now();
            self.steer = Some(Steer::new(start, Some(&bounds), policy, 0));
            ctx.run_interval(STEER_EVERY, move |act, _| {
                let t = act.steer_time_us();
                if let Some(u) = act.steer.as_mut().and_then(|s| s.advance(t)) {
                    act.publish(id, u.state);
                }
            });
        }
        let t = self.steer_time_us();
        if let Some(u) = self.steer.as_mut().and_then(|s| s.input(t, input.keys)) {
            self.publish(id, u.state);
        }
        if let Some((yaw, pitch)) = world::steer::look(input.look_yaw_deg, input.look_pitch_deg)
            && ((yaw - self.look.0).abs() >= LOOK_STEP_DEG
                || (pitch - self.look.1).abs() >= LOOK_STEP_DEG
                || ((yaw, pitch) == (0.0, 0.0) && self.look != (0.0, 0.0)))
        {
            self.look = (yaw, pitch);
            self.zone.do_send(Look {
                id,
                yaw_deg: yaw,
                pitch_deg: pitch,
            });
        }
    }

    /// Routes this session's voice frames to (and its mix from) `audio`.
    #[must_use]
    /// Voice goes to `audio`, which ticks on `clock` (pongs tell when).
    pub fn with_audio(mut self, audio: Addr<Audio>, clock: MixerClock) -> Self {
        self.audio = Some(audio);
        self.clock = Some(clock);
        self
    }

    fn send_raw(&mut self, kind: Kind, msg: Message, ctx: &mut Context<Self>) {
        if !self.writing {
            return;
        }
        if let Err(behind) = self.out.push(kind, msg) {
            self.fall_behind(behind, ctx);
        }
    }

    fn send(&mut self, msg: &ServerMsg, encoding: Encoding, ctx: &mut Context<Self>) {
        match encode(msg, encoding) {
            Ok(f) => self.send_raw(crate::conn::outgoing::kind_of(msg), to_message(f), ctx),
            Err(e) => tracing::error!(peer = %self.peer, error = %e, "cannot encode"),
        }
    }

    /// Gives up on a member that cannot keep up: whatever waits is dropped,
    /// and it gets only the reason (an error, then the close frame).
    fn fall_behind(&mut self, behind: Behind, ctx: &mut Context<Self>) {
        let stats = self.out.stats();
        tracing::warn!(
            peer = %self.peer,
            reason = %behind,
            replaced = stats.replaced,
            voice_dropped = stats.voice_dropped,
            "disconnecting a member that fell behind"
        );
        let message = behind.to_string();
        let error = self.encoding.and_then(|enc| {
            encode(
                &ServerMsg::Error(ErrorMsg {
                    code: ErrorCode::Behind,
                    message: message.clone(),
                }),
                enc,
            )
            .ok()
        });
        self.out.close(
            error
                .map(to_message)
                .into_iter()
                .chain([close_message(close_code::BEHIND, &message)]),
            false,
        );
        self.writing = false;
        self.leave_reason = LeaveReason::Behind;
        self.leave_zone();
        // Keep reading for the close's grace, as `close` does, so that the
        // socket ends with a FIN rather than a reset: a member that reads
        // again within it still learns why.
        ctx.run_later(CLOSE_GRACE, |_, ctx| ctx.stop());
    }

    /// Sends a close frame and nothing after it.
    fn close(&mut self, code: u16, reason: &str, ctx: &mut Context<Self>) {
        if !self.writing {
            return;
        }
        self.out.close([close_message(code, reason)], true);
        self.writing = false;
        self.leave_zone();
        // Keep reading until the peer answers the close (or a second has
        // passed): a socket dropped with unread bytes is reset by TCP, and a
        // reset makes the peer throw away what it has not read yet — our
        // last messages and the close among them. A silent peer gets no
        // grace.
        if self.peer_closed || code == close_code::TIMEOUT {
            ctx.stop();
        } else {
            ctx.run_later(CLOSE_GRACE, |_, ctx| ctx.stop());
        }
    }

    /// Tells the zone this member is gone, once, with the reason recorded.
    fn leave_zone(&mut self) {
        if let Phase::Joined(id) = self.phase {
            if let Some(audio) = &self.audio {
                audio.do_send(Forget {
                    id,
                    conn: self.conn,
                });
            }
            self.zone.do_send(Leave {
                id,
                reason: self.leave_reason,
                conn: self.conn,
            });
        }
        self.phase = Phase::Closed;
    }

    fn reply_error(
        &mut self,
        code: ErrorCode,
        message: String,
        enc: Encoding,
        ctx: &mut Context<Self>,
    ) {
        tracing::debug!(peer = %self.peer, ?code, %message, "bad input");
        if let Some(m) = &self.metrics {
            m.error(code);
        }
        let last = message.clone();
        self.send(&ServerMsg::Error(ErrorMsg { code, message }), enc, ctx);
        let now = Instant::now();
        self.strikes.push_back(now);
        while self
            .strikes
            .front()
            .is_some_and(|t| now.duration_since(*t) > self.cfg.strike_window)
        {
            self.strikes.pop_front();
        }
        if self.strikes.len() > self.cfg.max_strikes {
            let message = format!(
                "more than {} bad messages within {} s; closing this session (the last: {last})",
                self.cfg.max_strikes,
                self.cfg.strike_window.as_secs()
            );
            tracing::warn!(peer = %self.peer, "expelling a session for bad input");
            self.send(
                &ServerMsg::Error(ErrorMsg {
                    code: ErrorCode::TooManyErrors,
                    message: message.clone(),
                }),
                enc,
                ctx,
            );
            self.leave_reason = LeaveReason::Expelled;
            self.close(close_code::POLICY, &message, ctx);
        }
    }

    fn reject(&mut self, reason: RejectReason, enc: Encoding, ctx: &mut Context<Self>) {
        let reject = Reject::new(reason);
        tracing::info!(peer = %self.peer, reason = %reject.message, "hello rejected");
        self.send(&ServerMsg::Reject(reject.clone()), enc, ctx);
        self.phase = Phase::Closed;
        self.close(close_code::REJECTED, &reject.message, ctx);
    }

    fn on_frame(&mut self, frame: Frame<'_>, ctx: &mut Context<Self>) {
        self.last_heard = Instant::now();
        match self.phase {
            Phase::AwaitingHello => self.before_hello(frame, ctx),
            Phase::Joined(id) => self.joined(id, frame, ctx),
            Phase::Closed => {}
        }
    }

    fn before_hello(&mut self, frame: Frame<'_>, ctx: &mut Context<Self>) {
        let enc = frame.encoding();
        if let Some(theirs) = is_foreign_hello(frame) {
            return self.reject(
                RejectReason::ProtocolMismatch {
                    ours: net::PROTOCOL_VERSION,
                    theirs,
                },
                enc,
                ctx,
            );
        }
        // A hello may carry an avatar file: it gets a larger allowance than
        // other control messages (docs/protocol.md, "Avatars").
        let hello_limits = net::Limits {
            max_message_bytes: self.cfg.limits.max_message_bytes.max(net::MAX_HELLO_BYTES),
        };
        let hello = match decode::<ClientMsg>(frame, None, &hello_limits) {
            Ok(ClientMsg::Hello(h)) => h,
            Ok(other) => {
                let kind = kind_of(&other);
                return self.reply_error(
                    ErrorCode::NotJoined,
                    format!("'{kind}' before hello: send a hello first"),
                    enc,
                    ctx,
                );
            }
            Err(e) => return self.reply_error(e.code(), e.to_string(), enc, ctx),
        };
        if hello.encoding != enc {
            return self.reply_error(
                ErrorCode::WrongFrameType,
                format!(
                    "the hello chose encoding {} but came in a {} frame: JSON goes in text frames, binary in binary frames",
                    hello.encoding,
                    if enc == Encoding::Json { "text" } else { "binary" }
                ),
                enc,
                ctx,
            );
        }
        self.encoding = Some(enc);
        // The zone writes to this connection's queue itself (the welcome
        // first), and tells the session only what it must act on.
        let out = Conn {
            session: ctx.address().recipient(),
            outlet: self.out.clone(),
            encoding: enc,
        };
        let zone = self.zone.clone();
        let conn = self.conn;
        // An avatar is parsed on the blocking pool, after the zone has said
        // the hello would be admitted, so neither a stranger's file nor a
        // slow parse holds up the zone; the zone checks the hello again when
        // the member joins, since someone may have taken the name meanwhile.
        let admit = async move {
            let checked = match &hello.avatar {
                None => None,
                Some(bytes) => {
                    let mut bare = hello.clone();
                    bare.avatar = None;
                    zone.send(Admissible { hello: bare })
                        .await
                        .map_err(|e| Reject::new(RejectReason::HostFailure(e.to_string())))??;
                    let bytes = bytes.clone();
                    let checked = tokio::task::spawn_blocking(move || avatars::check(&bytes))
                        .await
                        .map_err(|e| Reject::new(RejectReason::HostFailure(e.to_string())))?
                        .map_err(|why| Reject::new(RejectReason::BadAvatar(why)))?;
                    Some(checked)
                }
            };
            zone.send(Join {
                hello,
                out,
                checked,
                conn,
            })
            .await
            .map_err(|e| Reject::new(RejectReason::HostFailure(e.to_string())))?
        };
        // `wait` holds back every other frame until the zone has answered,
        // so a state sent right after the hello is not taken for one sent
        // before it.
        ctx.wait(
            admit
                .into_actor(self)
                .map(move |res: Result<_, Reject>, act, ctx| match res {
                    Ok(welcome) => {
                        act.phase = Phase::Joined(welcome.you);
                        act.steer_from = Some((
                            world::steer::spawn_point(&welcome.room, welcome.you),
                            welcome.room.bounds,
                            welcome.reckoning,
                        ));
                        if let Some(audio) = &act.audio {
                            // The mixer queues the member's mixes
                            // itself, as the zone does its states.
                            audio.do_send(Listen {
                                id: welcome.you,
                                out: Conn {
                                    session: ctx.address().recipient(),
                                    outlet: act.out.clone(),
                                    encoding: enc,
                                },
                                conn: act.conn,
                            });
                        }
                    }
                    Err(reject) => act.reject(reject.reason, enc, ctx),
                }),
        );
    }

    fn joined(&mut self, id: AvatarId, frame: Frame<'_>, ctx: &mut Context<Self>) {
        let enc = self.encoding.unwrap_or(Encoding::Binary);
        let now = Instant::now();
        let voice = matches!(frame, Frame::Binary(b) if net::is_voice(b));
        if let Err(limited) = self.limiter.frame(frame.len(), voice, now) {
            return self.limited(limited, now, enc, ctx);
        }
        // Voice frames are binary on every session, JSON ones included.
        if let Frame::Binary(bytes) = frame
            && voice
        {
            return match net::VoiceFrame::parse(bytes) {
                Ok(frame) => {
                    if let Some(audio) = &self.audio {
                        audio.do_send(VoiceIn {
                            id,
                            frame,
                            arrived: std::time::Instant::now(),
                        });
                    }
                }
                Err(e) => self.reply_error(e.code(), e.to_string(), enc, ctx),
            };
        }
        match decode::<ClientMsg>(frame, self.encoding, &self.cfg.limits) {
            Ok(ClientMsg::Hello(_)) => self.reply_error(
                ErrorCode::DuplicateHello,
                format!("already joined as avatar {id}: a session says hello once"),
                enc,
                ctx,
            ),
            Ok(ClientMsg::State(_)) if self.steer.is_some() => self.reply_error(
                ErrorCode::BadValue,
                "this session steers its avatar with input messages, and the host runs its pilot: \
                 send input or states, not both"
                    .into(),
                enc,
                ctx,
            ),
            Ok(ClientMsg::State(state)) => self.publish(id, state),
            Ok(ClientMsg::Input(input)) => self.on_input(id, input, ctx),
            Ok(ClientMsg::Meeting(msg)) => self.zone.do_send(Meet { id, msg }),
            Ok(ClientMsg::Intent(msg)) => {
                if matches!(msg.intent, Intent::Stroke { .. })
                    && let Err(limited) = self.limiter.stroke(now)
                {
                    // The intent gets its outcome like any other, so a
                    // sender waiting on it hears why and when to retry.
                    let retry = self.limiter.stroke_wait(now);
                    let reason = Refusal::RateLimited {
                        limit: limited.to_string(),
                        retry_after_ms: u64::try_from(retry.as_millis()).unwrap_or(u64::MAX).max(1),
                    };
                    let outcome = IntentOutcome {
                        seq: msg.seq,
                        outcome: Outcome::Refused {
                            message: reason.to_string(),
                            reason,
                        },
                    };
                    self.send(&ServerMsg::Outcome(outcome), enc, ctx);
                    return self.limited(limited, now, enc, ctx);
                }
                self.zone.do_send(ApplyIntent { id, msg });
            }
            Ok(ClientMsg::Ping(p)) => {
                // A host without a mixer says 0: talkers then keep their
                // own timing.
                let mixer_tick_in_us = self.clock.map_or(0, |c| c.tick_in_us());
                let pong = HostPong {
                    nonce: p.nonce,
                    mixer_tick_in_us,
                };
                self.send(&ServerMsg::Pong(pong), enc, ctx);
            }
            Ok(ClientMsg::Pong(p)) => {
                if let Some((nonce, at)) = self.ping_sent
                    && nonce == p.nonce
                {
                    self.ping_sent = None;
                    self.zone.do_send(Rtt {
                        id,
                        rtt_s: at.elapsed().as_secs_f64(),
                    });
                }
            }
            Ok(ClientMsg::Leave(l)) => {
                tracing::debug!(id, reason = %l.reason, "leave");
                self.leave_reason = LeaveReason::Left;
                self.close(close_code::NORMAL, "goodbye", ctx);
            }
            Err(e) => self.reply_error(e.code(), e.to_string(), enc, ctx),
        }
    }
}

impl Session {
    /// A frame over a rate limit: dropped; the sender hears of it now and
    /// then, and each time it does counts as a strike, so a persistent
    /// flood is closed within a few seconds.
    fn limited(&mut self, what: Limited, now: Instant, enc: Encoding, ctx: &mut Context<Self>) {
        if let Some(m) = &self.metrics {
            m.limited(what.name());
        }
        if self.limiter.should_report(what, now) {
            tracing::debug!(peer = %self.peer, limit = %what, "rate limited");
            self.reply_error(ErrorCode::RateLimited, what.to_string(), enc, ctx);
        }
    }
}

fn close_message(code: u16, reason: &str) -> Message {
    // Close reasons are limited to 123 bytes by the protocol.
    let mut reason = reason.to_string();
    while reason.len() > 123 {
        reason.pop();
    }
    Message::Close(Some(CloseFrame {
        code,
        reason: reason.into(),
    }))
}

fn kind_of(msg: &ClientMsg) -> &'static str {
    let i = match msg {
        ClientMsg::Hello(_) => 0,
        ClientMsg::State(_) => 1,
        ClientMsg::Ping(_) => 2,
        ClientMsg::Pong(_) => 3,
        ClientMsg::Leave(_) => 4,
        ClientMsg::Intent(_) => 5,
        ClientMsg::Input(_) => 6,
        ClientMsg::Meeting(_) => 7,
    };
    ClientMsg::KINDS[i]
}

impl Actor for Session {
    type Context = Context<Self>;

    /// Starts the heartbeat: ping a quiet client, drop a silent one.
    fn started(&mut self, ctx: &mut Self::Context) {
        ctx.run_interval(self.cfg.heartbeat, |act, ctx| {
            let allowed = match act.phase {
                Phase::AwaitingHello => act.cfg.hello_timeout.max(act.cfg.timeout),
                _ => act.cfg.timeout,
            };
            if act.last_heard.elapsed() > allowed {
                tracing::info!(peer = %act.peer, "heartbeat timeout");
                act.leave_reason = LeaveReason::TimedOut;
                act.close(
                    close_code::TIMEOUT,
                    "heard nothing within the heartbeat timeout",
                    ctx,
                );
            } else if let (Phase::Joined(_), Some(enc)) = (act.phase, act.encoding) {
                act.nonce += 1;
                act.ping_sent = Some((act.nonce, Instant::now()));
                act.send(&ServerMsg::Ping(net::Ping { nonce: act.nonce }), enc, ctx);
            }
        });
    }

    /// Tells the zone this member is gone, with the reason recorded, and
    /// makes sure the writer does not outlive the session by more than the
    /// close's grace (a peer that does not read would keep it waiting).
    fn stopped(&mut self, _ctx: &mut Self::Context) {
        self.leave_zone();
        let out = self.out.clone();
        actix_rt::spawn(async move {
            tokio::time::sleep(CLOSE_GRACE).await;
            out.abort();
        });
    }
}

impl StreamHandler<Result<Message, axum::Error>> for Session {
    fn handle(&mut self, item: Result<Message, axum::Error>, ctx: &mut Self::Context) {
        match item {
            Ok(Message::Text(t)) => self.on_frame(Frame::Text(t.as_str()), ctx),
            Ok(Message::Binary(b)) => self.on_frame(Frame::Binary(&b), ctx),
            Ok(Message::Ping(_) | Message::Pong(_)) => self.last_heard = Instant::now(),
            Ok(Message::Close(_)) => {
                if matches!(self.phase, Phase::Joined(_)) {
                    self.leave_reason = LeaveReason::Left;
                }
                self.peer_closed = true;
                if !self.writing {
                    // The answer to our own close.
                    ctx.stop();
                } else {
                    self.close(close_code::NORMAL, "goodbye", ctx);
                }
            }
            Err(_) if !self.writing => ctx.stop(),
            Err(e) => {
                tracing::info!(peer = %self.peer, error = %e, "connection error");
                // The socket may still take a close frame that says why.
                self.close(close_code::POLICY, &e.to_string(), ctx);
            }
        }
    }
}

impl Handler<Outbound> for Session {
    type Result = ();

    fn handle(&mut self, msg: Outbound, ctx: &mut Self::Context) {
        let Some(enc) = self.encoding else { return };
        match msg {
            Outbound::Close(closing) => {
                let reason = closing.reason.clone();
                self.send(&ServerMsg::Closing(closing), enc, ctx);
                self.close(close_code::GOING_AWAY, &reason, ctx);
            }
            // Found by the zone's push; the session's own pushes find it
            // themselves (`send_raw`).
            Outbound::Behind(behind) if self.writing => self.fall_behind(behind, ctx),
            Outbound::Behind(_) => {}
            Outbound::Move(reason) => {
                tracing::debug!(peer = %self.peer, "moved: the host is drained");
                self.close(close_code::MOVED, &reason, ctx);
            }
            Outbound::Restart(reason) => {
                tracing::debug!(peer = %self.peer, "the host is restarting");
                self.close(close_code::RESTARTING, &reason, ctx);
            }
        }
    }
}
