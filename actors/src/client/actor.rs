//! The Client actor: owns the connection (reading, writing, heartbeats,
//! reconnecting with the resume token), feeds the pilot's states out and
//! the host's messages into the tally, acts, voice and events. Uses the
//! rest of `client`.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use actix::prelude::*;
use futures_util::StreamExt;
use net::{
    ClientMsg, Encoding, Frame, Hello, IntentMsg, Leave, Limits, Ping, Pong, ServerMsg, Welcome,
    decode, encode,
};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::Message;
use world::AvatarId;

use audio::phone::Phone;

use crate::client::acts::Act;
use crate::client::connect::{
    Tagged, Writer, WriterCmd, Ws, backoff, handshake, tagged, to_message, write_loop,
};
use crate::client::meet::Meet;
use crate::client::pilot::{DroneError, Echo, PilotState, Resend};
use crate::client::report::{PeerReport, Shared, SpeakerShare, tally};
use crate::client::{ClientEvent, JoinError};

#[derive(Message)]
#[rtype(result = "()")]
pub(crate) struct LeaveNow {
    pub(crate) reason: String,
}

#[derive(Message)]
#[rtype(result = "()")]
pub(crate) struct Vanish;

pub(crate) struct Client {
    pub(crate) out: Option<mpsc::UnboundedSender<WriterCmd>>,
    pub(crate) shared: Shared,
    pub(crate) events: mpsc::UnboundedSender<ClientEvent>,
    pub(crate) last_heard: Instant,
    pub(crate) heartbeat: Duration,
    pub(crate) host_timeout: Duration,
    pub(crate) nonce: u64,
    pub(crate) pilot: Recipient<Echo>,
    /// Asks the pilot for a state at once, on a new connection.
    pub(crate) resend: Recipient<Resend>,
    pub(crate) acts: crate::client::acts::Pending,
    pub(crate) meets: crate::client::meet::Meets,
    /// `None` once the connection is over (the sink is closed).
    pub(crate) phone: Option<Phone>,
    pub(crate) uplink: Option<audio::link::Conditioner>,
    pub(crate) t0: Instant,
    /// Frame 0 of the voice clock: moved to time frames to the host's
    /// mixer (audio::clock).
    pub(crate) voice_t0: Instant,
    pub(crate) voice_ticks: u64,
    /// The last ping's nonce and when it left, for its round trip.
    pub(crate) ping_sent: Option<(u64, Instant)>,
    pub(crate) link: Reconnection,
    /// Our own microphone is off (`mute`): frames are captured, not sent.
    pub(crate) mic_muted: bool,
}

/// What it takes to connect again, and where reconnecting stands.
pub(crate) struct Reconnection {
    /// The host joined first, then the fallbacks.
    pub(crate) urls: Vec<String>,
    /// Which of `urls` the connection is (or was last) on.
    pub(crate) at: usize,
    pub(crate) hello: Hello,
    pub(crate) connect_timeout: Duration,
    pub(crate) reconnect: bool,
    /// From the last welcome.
    pub(crate) resume_token: String,
    pub(crate) resume_window: Duration,
    /// Since when the connection has been down, while reconnecting.
    pub(crate) reconnecting: Option<Instant>,
    pub(crate) attempt: u32,
    /// The connection being read: frames of older ones are ignored.
    pub(crate) generation: u64,
    pub(crate) reading: Option<SpawnHandle>,
    pub(crate) writer: Writer,
}

impl Client {
    /// The connection is gone: reconnect with the resume token (see the
    /// module docs), or end when that is not to be.
    fn connection_lost(&mut self, why: String, ctx: &mut Context<Self>) {
        if let Some(h) = self.link.reading.take() {
            ctx.cancel_future(h);
        }
        self.link.generation += 1;
        if !self.link.reconnect || self.link.resume_window.is_zero() {
            self.error(why);
            return self.finish("connection lost".into(), ctx);
        }
        self.error(format!("{why}; reconnecting"));
        // Dropping the sender ends the old writer.
        self.out = None;
        // Outcomes that were due on the old connection will not come.
        self.acts.forget();
        self.meets.forget();
        self.link.reconnecting.get_or_insert_with(Instant::now);
        self.link.attempt = 0;
        self.reconnect(ctx);
    }

    /// One attempt, after the backoff; on failure the next, until the
    /// host's resume window has passed.
    fn reconnect(&mut self, ctx: &mut Context<Self>) {
        let Some(since) = self.link.reconnecting else {
            return;
        };
        if since.elapsed() >= self.link.resume_window {
            let secs = self.link.resume_window.as_secs_f64();
            self.error(format!("could not reconnect within {secs:.0} s"));
            return self.finish("connection lost".into(), ctx);
        }
        let delay = backoff(self.link.attempt);
        self.link.attempt += 1;
        let mut hello = self.link.hello.clone();
        hello.resume = Some(self.link.resume_token.clone());
        // The host it was on first (the drop may have been the network's),
        // then each fallback in turn.
        let n = self.link.urls.len();
        let at = (self.link.at + self.link.attempt as usize - 1) % n;
        let url = self.link.urls[at].clone();
        let within = self.link.connect_timeout.min(Duration::from_secs(5));
        let attempt = async move {
            tokio::time::sleep(delay).await;
            handshake(&url, &hello, within).await
        };
        ctx.spawn(attempt.into_actor(self).map(move |res, act, ctx| match res {
            Ok(back) => {
                act.link.at = at;
                act.reconnected(back, ctx);
            }
            // A host going away may leave others of the zone to try.
            Err(JoinError::Rejected(r))
                if act.link.urls.len() > 1 && r.reason == net::RejectReason::ShuttingDown =>
            {
                tracing::debug!(url = %act.link.urls[at], "that host is shutting down; trying the next");
                act.reconnect(ctx);
            }
            Err(JoinError::Rejected(r)) => {
                act.error(format!("the host would not take us back: {}", r.message));
                act.finish("connection lost".into(), ctx);
            }
            Err(e) => {
                tracing::debug!(error = %e, "reconnection attempt failed");
                act.reconnect(ctx);
            }
        }));
    }

    /// Back on a new connection: the same member if the welcome says it
    /// resumed, a new one if not.
    fn reconnected(&mut self, back: (Ws, Welcome, u64, u64), ctx: &mut Context<Self>) {
        let (ws, welcome, sent, received) = back;
        let (sink, stream) = ws.split();
        let (out_tx, out_rx) = mpsc::unbounded_channel();
        *self
            .link
            .writer
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) =
            Some(tokio::spawn(write_loop(sink, out_rx)));
        self.out = Some(out_tx);
        self.link.generation += 1;
        self.link.reading = Some(ctx.add_stream(tagged(stream, self.link.generation)));
        self.link.reconnecting = None;
        self.link.attempt = 0;
        self.link.resume_token = welcome.resume_token.clone();
        self.last_heard = Instant::now();
        self.ping_sent = None;
        {
            let mut t = tally(&self.shared);
            t.report.reconnects += 1;
            t.report.host.clone_from(&self.link.urls[self.link.at]);
            t.report.bytes_sent += sent;
            t.report.bytes_received += received;
            if !welcome.resumed {
                let note = format!(
                    "the host no longer knew us (it restarted, or we were away too long): joined afresh as avatar {}",
                    welcome.you
                );
                t.report.id = welcome.you;
                t.report.name = welcome.name.clone();
                t.report.errors.push(note);
                t.peers = welcome
                    .members
                    .iter()
                    .map(|m| (m.id, PeerReport::seen(m)))
                    .collect();
            } else {
                // Whoever left while we were away.
                for p in t.peers.values_mut() {
                    p.present = welcome.members.iter().any(|m| m.id == p.id);
                }
            }
            t.room = welcome.room.clone();
        }
        // The host may hold no state of us (a fresh member, or one that
        // never knew us and took us in from our record): where we are goes
        // at once, not at the pilot's next heartbeat.
        let _ = self.resend.try_send(Resend);
        tracing::info!(id = welcome.you, resumed = welcome.resumed, "reconnected");
        let _ = self.events.send(ClientEvent::Reconnected {
            id: welcome.you,
            resumed: welcome.resumed,
        });
    }

    /// Every 20 ms: sends the microphone's next frame and plays the next
    /// frame of the host's mix.
    /// Runs every voice frame that is due by the wall clock (a late timer
    /// catches up; more than five frames behind, it skips ahead).
    fn voice_catch_up(&mut self, ctx: &mut Context<Self>) {
        let due = u64::try_from(self.voice_t0.elapsed().as_micros()).unwrap_or(u64::MAX) / 20_000;
        if due > self.voice_ticks + 5 {
            self.voice_ticks = due - 1;
        }
        while self.voice_ticks < due && self.phone.is_some() {
            self.voice_tick(ctx);
        }
        // The next frame at its due time, not on a polling interval: a
        // sender's timing jitter is the host's jitter buffer's depth.
        if self.phone.is_some() {
            let wait = audio::clock::until_frame(self.voice_t0, self.voice_ticks + 1);
            ctx.run_later(wait, |act, ctx| act.voice_catch_up(ctx));
        }
    }

    fn voice_tick(&mut self, ctx: &mut Context<Self>) {
        self.voice_ticks += 1;
        let Some(phone) = self.phone.as_mut() else {
            return;
        };
        let captured = phone.capture();
        let played = phone.play();
        let mut problems = Vec::new();
        match captured {
            Ok(Some(_)) if self.mic_muted => {}
            Ok(Some(c)) => {
                let bytes = net::VoiceFrame::uplink(c.seq, c.timestamp, c.packet).encode();
                let n = bytes.len() as u64;
                let fate = self.uplink.as_mut().map(|c| c.route());
                match fate {
                    None => self.send_voice(bytes, n),
                    // Lost on the conditioned link.
                    Some(None) => {}
                    Some(Some(delay)) => {
                        ctx.run_later(delay, move |act, _| act.send_voice(bytes, n));
                    }
                }
            }
            Ok(None) => {}
            Err(e) => problems.push(format!("voice capture: {e}")),
        }
        if let Err(e) = played {
            problems.push(format!("voice playback: {e}"));
        }
        if !problems.is_empty() {
            // A broken sink or source stops voice, not the connection.
            for p in problems {
                self.error(p);
            }
            self.close_phone();
            return;
        }
        if self.voice_ticks.is_multiple_of(10) {
            self.report_voice();
        }
    }

    /// Times the voice clock so that frames land just before the host's
    /// mixer ticks (audio::clock says why), from a pong to our last ping.
    fn align_voice(&mut self, pong: net::HostPong) {
        use audio::clock::{MARGIN_US, REALIGN_US, phase_offset_us, send_phase_us};
        let Some((nonce, sent)) = self.ping_sent else {
            return;
        };
        if nonce != pong.nonce || pong.mixer_tick_in_us == 0 || self.phone.is_none() {
            return;
        }
        let now = Instant::now();
        let micros = |d: Duration| u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let rtt = micros(now - sent);
        let recv = micros(now - self.voice_t0);
        let tick_in = u64::from(pong.mixer_tick_in_us);
        let phase = send_phase_us(recv, rtt, tick_in, MARGIN_US, 20_000);
        let off = phase_offset_us(0, phase, 20_000);
        if off.unsigned_abs() <= REALIGN_US {
            return;
        }
        // Frame 0 moves to the new phase, a frame back so it stays in the
        // past; the frames already sent count as done.
        self.voice_t0 = self.voice_t0 + Duration::from_micros(phase) - Duration::from_millis(20);
        self.voice_ticks = micros(now - self.voice_t0) / 20_000;
    }

    /// Copies the phone's counters into the report.
    fn report_voice(&mut self) {
        let Some(phone) = self.phone.as_ref() else {
            return;
        };
        let (stats, shares) = (phone.stats(), phone.speaker_shares());
        let mut t = tally(&self.shared);
        let names: BTreeMap<AvatarId, String> = t
            .peers
            .iter()
            .map(|(id, p)| (*id, p.name.clone()))
            .collect();
        let places: BTreeMap<AvatarId, String> = t
            .peers
            .iter()
            .filter_map(|(id, p)| {
                let [x, _, z] = p.last_position?;
                let i = world::places::place_at(&t.room.places, x, z)?;
                Some((*id, t.room.places[i].id.clone()))
            })
            .collect();
        let v = &mut t.report.voice;
        v.stats = stats;
        let mut speakers: Vec<SpeakerShare> = shares
            .iter()
            .map(|(id, share)| SpeakerShare {
                id: *id,
                name: names.get(id).cloned(),
                share: *share,
                place: places.get(id).cloned(),
            })
            .collect();
        speakers.sort_by(|a, b| b.share.total_cmp(&a.share));
        v.speakers = speakers;
    }

    /// Final counters, then the sink closed (an Ogg file ends its stream).
    fn close_phone(&mut self) {
        self.report_voice();
        if let Some(mut phone) = self.phone.take()
            && let Err(e) = phone.finish()
        {
            self.error(format!("voice sink: {e}"));
        }
    }

    fn on_voice(&mut self, bytes: &[u8]) {
        match net::VoiceFrame::parse(bytes) {
            Ok(f) => {
                let now = u64::try_from(self.t0.elapsed().as_micros()).unwrap_or(u64::MAX);
                if let Some(phone) = self.phone.as_mut() {
                    phone.receive(f.seq, f.timestamp, now, f.packet, f.mix.as_deref());
                }
            }
            Err(e) => self.error(format!("bad voice frame from the host: {e}")),
        }
    }

    /// Queues an encoded voice frame of `n` bytes, counting it as sent.
    fn send_voice(&self, bytes: Vec<u8>, n: u64) {
        if let Some(out) = &self.out
            && out
                .send(WriterCmd::Send(Message::Binary(bytes.into())))
                .is_ok()
        {
            tally(&self.shared).report.bytes_sent += n;
        }
    }

    pub(crate) fn send(&mut self, msg: &ClientMsg) -> bool {
        let Some(out) = &self.out else { return false };
        match encode(msg, Encoding::Binary) {
            Ok(frame) => {
                let n = frame.len() as u64;
                if out.send(WriterCmd::Send(to_message(frame))).is_ok() {
                    tally(&self.shared).report.bytes_sent += n;
                    return true;
                }
                false
            }
            Err(e) => {
                self.error(format!("cannot encode: {e}"));
                false
            }
        }
    }

    fn error(&mut self, what: String) {
        tracing::warn!(error = %what, "client error");
        tally(&self.shared).report.errors.push(what);
    }

    /// Ends the connection: records why, closes the socket, stops.
    fn finish(&mut self, reason: String, ctx: &mut Context<Self>) {
        self.close_phone();
        {
            let mut t = tally(&self.shared);
            if t.report.closed.is_none() {
                t.report.duration_s = t.started.elapsed().as_secs_f64();
                t.report.closed = Some(reason.clone());
            }
        }
        if let Some(out) = self.out.take() {
            let _ = out.send(WriterCmd::Send(Message::Close(None)));
        }
        let _ = self.events.send(ClientEvent::Closed { reason });
        ctx.stop();
    }

    fn on_server(&mut self, msg: ServerMsg, ctx: &mut Context<Self>) {
        match msg {
            ServerMsg::State(p) => {
                let mut t = tally(&self.shared);
                t.report.updates_received += 1;
                match t.peers.get_mut(&p.id) {
                    Some(peer) => {
                        peer.updates_received += 1;
                        peer.last_position = Some(p.state.pos_world.to_array());
                    }
                    None => {
                        drop(t);
                        self.error(format!("state for avatar {} which never joined", p.id));
                    }
                }
            }
            ServerMsg::MemberJoined(m) => {
                tally(&self.shared).peers.insert(m.id, PeerReport::seen(&m));
                let _ = self.events.send(ClientEvent::MemberJoined {
                    id: m.id,
                    name: m.name,
                });
            }
            ServerMsg::MemberLeft(l) => {
                if let Some(p) = tally(&self.shared).peers.get_mut(&l.id) {
                    p.present = false;
                    p.left = Some(l.reason);
                }
                let _ = self.events.send(ClientEvent::MemberLeft {
                    id: l.id,
                    reason: l.reason,
                });
            }
            ServerMsg::Ping(p) => {
                self.send(&ClientMsg::Pong(Pong { nonce: p.nonce }));
            }
            ServerMsg::Pong(p) => self.align_voice(p),
            ServerMsg::Error(e) => {
                self.error(format!("host error ({:?}): {}", e.code, e.message));
                let _ = self.events.send(ClientEvent::Error(e));
            }
            ServerMsg::Closing(c) => {
                self.finish(format!("host closing: {}", c.reason), ctx);
            }
            ServerMsg::Outcome(o) => self.acts.resolve(&self.shared, o),
            // Only watchers (the viewer page) ask for poses.
            ServerMsg::Poses(_) => {}
            ServerMsg::Changed(a) => crate::client::acts::changed(&self.shared, a),
            ServerMsg::Chat(m) => {
                if crate::client::meet::chat_seen(&self.shared, &m) {
                    let _ = self.events.send(ClientEvent::Chat(m));
                }
            }
            ServerMsg::MeetingOutcome(o) => self.meets.resolve(&self.shared, o),
            ServerMsg::Meeting(s) => {
                crate::client::meet::meeting_seen(&self.shared, &s);
                let _ = self.events.send(ClientEvent::Meeting(s));
            }
            ServerMsg::Mix(m) => crate::client::meet::mix_seen(&self.shared, m),
            ServerMsg::DroneEcho(e) => {
                let _ = self.pilot.try_send(Echo(e));
            }
            ServerMsg::Welcome(_) | ServerMsg::Reject(_) => {
                self.error("the host sent a second welcome or reject".into());
            }
        }
    }
}

impl Actor for Client {
    type Context = Context<Self>;

    /// Pings the host every heartbeat; gives up on a silent host.
    fn started(&mut self, ctx: &mut Self::Context) {
        self.t0 = Instant::now();
        self.voice_t0 = self.t0;
        ctx.run_later(audio::clock::until_frame(self.voice_t0, 1), |act, ctx| {
            act.voice_catch_up(ctx);
        });
        // A ping at once: its pong times the voice clock to the mixer.
        self.ping();
        ctx.run_interval(self.heartbeat, |act, ctx| {
            act.acts.expire(&act.shared, Instant::now());
            act.meets.expire(Instant::now());
            if act.link.reconnecting.is_some() {
                return;
            }
            if act.last_heard.elapsed() > act.host_timeout {
                let secs = act.host_timeout.as_secs_f32();
                act.connection_lost(format!("heard nothing from the host for {secs:.1} s"), ctx);
                return;
            }
            act.ping();
        });
    }
}

impl Client {
    fn ping(&mut self) {
        self.nonce += 1;
        let nonce = self.nonce;
        self.ping_sent = Some((nonce, Instant::now()));
        self.send(&ClientMsg::Ping(Ping { nonce }));
    }
}

impl Handler<PilotState> for Client {
    type Result = ();

    fn handle(&mut self, msg: PilotState, _ctx: &mut Self::Context) {
        if self.send(&ClientMsg::State(msg.0)) {
            tally(&self.shared).report.updates_sent += 1;
        }
    }
}

impl Handler<crate::client::pilot::InPlace> for Client {
    type Result = ();

    /// Keeps the place in the report and tells the events.
    fn handle(&mut self, msg: crate::client::pilot::InPlace, _ctx: &mut Self::Context) {
        let mut t = tally(&self.shared);
        let at_s = t.started.elapsed().as_secs_f64();
        t.report.place = msg.0.clone();
        t.report
            .places_entered
            .push(crate::client::report::PlaceEntered {
                at_s,
                place: msg.0.clone(),
            });
        drop(t);
        let _ = self.events.send(ClientEvent::Place(msg.0));
    }
}

impl Handler<DroneError> for Client {
    type Result = ();

    fn handle(&mut self, msg: DroneError, _ctx: &mut Self::Context) {
        tally(&self.shared)
            .drone_errors
            .push((msg.pos_m, msg.heading_deg));
    }
}

impl Handler<LeaveNow> for Client {
    type Result = ();

    fn handle(&mut self, msg: LeaveNow, ctx: &mut Self::Context) {
        self.send(&ClientMsg::Leave(Leave {
            reason: msg.reason.clone(),
        }));
        self.finish(format!("left: {}", msg.reason), ctx);
    }
}

impl Handler<Vanish> for Client {
    type Result = ();

    fn handle(&mut self, _msg: Vanish, ctx: &mut Self::Context) {
        self.close_phone();
        if let Some(out) = self.out.take() {
            let _ = out.send(WriterCmd::Freeze);
        }
        tally(&self.shared).report.closed = Some("vanished".into());
        ctx.stop();
    }
}

impl StreamHandler<Tagged> for Client {
    fn handle(&mut self, (generation, item): Tagged, ctx: &mut Self::Context) {
        if generation != self.link.generation {
            // A connection given up on.
            return;
        }
        let Some(item) = item else {
            if self.out.is_some() {
                self.connection_lost("the connection ended without a close".into(), ctx);
            }
            return;
        };
        self.last_heard = Instant::now();
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        let frame = match &item {
            Ok(Message::Binary(b)) => Frame::Binary(b),
            Ok(Message::Text(t)) => Frame::Text(t.as_str()),
            Ok(Message::Close(c)) => {
                let why = c
                    .as_ref()
                    .map(|c| c.reason.to_string())
                    .filter(|r| !r.is_empty())
                    .unwrap_or_else(|| "no reason given".into());
                // Dropped for silence or for falling behind: the network's
                // fault, so worth coming back.
                let code = c.as_ref().map(|c| u16::from(c.code));
                // A host drained for an upgrade: the zone goes on at the
                // next of the hosts we know, tried first.
                if code == Some(net::close::MOVED) && self.link.urls.len() > 1 {
                    self.link.at = (self.link.at + 1) % self.link.urls.len();
                }
                if code.is_some_and(net::close::reconnect) {
                    return self.connection_lost(format!("host closed the connection: {why}"), ctx);
                }
                return self.finish(format!("host closed the connection: {why}"), ctx);
            }
            Ok(_) => return,
            Err(e) => {
                return self.connection_lost(format!("connection error: {e}"), ctx);
            }
        };
        tally(&self.shared).report.bytes_received += frame.len() as u64;
        if let Frame::Binary(b) = frame
            && net::is_voice(b)
        {
            return self.on_voice(b);
        }
        match decode::<ServerMsg>(frame, Some(Encoding::Binary), &limits) {
            Ok(msg) => self.on_server(msg, ctx),
            Err(e) => self.error(format!("bad message from the host: {e}")),
        }
    }

    /// Each connection's end arrives as an item (see [`tagged`]); a
    /// finished stream must not stop the client, which may be reconnecting.
    fn finished(&mut self, _ctx: &mut Self::Context) {}
}

impl Handler<Act> for Client {
    type Result = ();

    fn handle(&mut self, msg: Act, _ctx: &mut Self::Context) {
        let (seq, row) = self.acts.number(&self.shared, &msg.intent);
        if self.send(&ClientMsg::Intent(IntentMsg {
            seq,
            intent: msg.intent,
        })) {
            self.acts.sent(seq, row, msg.reply);
        }
    }
}

impl Handler<Meet> for Client {
    type Result = ();

    fn handle(&mut self, msg: Meet, _ctx: &mut Self::Context) {
        if let net::MeetingAct::SelfMute { muted } = msg.act {
            self.mic_muted = muted;
        }
        let (seq, row) = self.meets.number(&self.shared, &msg.act);
        if self.send(&ClientMsg::Meeting(net::MeetingMsg { seq, act: msg.act })) {
            self.meets.sent(seq, row, msg.reply);
        }
    }
}
