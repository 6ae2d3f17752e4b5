//! The participant side of a connection: [`join`] says hello, waits for the
//! welcome, then starts a Client actor that owns the connection and a Pilot
//! that feeds it avatar states. The same code runs `livingspace join`, the
//! demo's bots and the integration tests' clients.
//!
//! The [`Report`] is the JSON that `join --report` writes (documented in
//! docs/report.md); the client keeps it current as it goes, so it can be
//! read at any time, including after the connection is gone.
//!
//! A connection that drops (an error, an end without a close, a silent
//! host) is not the end: the client reconnects by itself, backing off from
//! 100 ms to 1.6 s between tries, with the resume token of its last welcome,
//! for as long as the host holds members for a resume (the welcome's
//! `resume_window_ms`). Within it, it comes back as the same avatar, on its
//! seat, where it stood; a host that no longer knows the token (restarted,
//! or the window passed) takes it in afresh, and the report says so. With
//! fallback hosts (a cluster's, [`JoinOptions::fallback`]) it tries the
//! host it was on, then each fallback in turn: the token works on any host
//! of the zone.

mod actor;
pub mod acts;
pub(crate) mod connect;
pub(crate) mod meet;
pub mod pilot;
pub mod report;
pub mod slides;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use actix::prelude::*;
use futures_util::StreamExt;
use net::{Encoding, ErrorMsg, Hello, LeaveReason, PROTOCOL_VERSION, Reject, Welcome};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::{self};
use world::{AvatarId, Driver, Viewpoint};

use audio::phone::{Phone, PhoneError};
use audio::{SinkSpec, SourceSpec};

use crate::client::actor::{Client, LeaveNow, Reconnection, Vanish};
use crate::client::connect::{Writer, handshake, mend_url, tagged, write_loop};
use crate::client::pilot::Pilot;
pub use crate::client::report::{
    ActionReport, BoardReport, ChangeSeen, ChatSeen, ChatSent, GestureSeen, MeetingActReport,
    PeerReport, Report, SpeakerShare, VoiceReport,
};
use crate::client::report::{Shared, Tally, snapshot};

/// How to join, and how to move once in.
#[derive(Debug, Clone)]
pub struct JoinOptions {
    /// `ws://HOST:PORT/ws` (an `http://` URL or one without `/ws` is
    /// accepted and mended).
    pub url: String,
    pub name: String,
    pub token: Option<String>,
    pub driver: Driver,
    pub start: Viewpoint,
    /// Driver sampling rate, Hz.
    pub sample_hz: f32,
    /// Give up on the connection and welcome after this long.
    pub connect_timeout: Duration,
    /// Overrides the protocol version in the hello (tests of the version
    /// check; leave `None`).
    pub protocol_override: Option<u16>,
    /// The avatar file to wear, sent in the hello (`None`: the host's
    /// default avatar).
    pub avatar: Option<Vec<u8>>,
    /// What this participant says (`None`: silent).
    pub mic: Option<SourceSpec>,
    /// Where the host's mix goes (`None`: counted, then dropped).
    pub speaker: Option<SinkSpec>,
    /// Loses and delays this participant's outgoing voice frames (tests
    /// of the jitter buffer over a real host; leave `None`).
    pub uplink: Option<audio::link::LinkConfig>,
    /// The zone's password, if it has one.
    pub password: Option<String>,
    /// Reconnect by itself when the connection drops (see the module
    /// docs); `false` ends the client instead.
    pub reconnect: bool,
    /// Other hosts of the same zone (a cluster, docs/cluster.md) to
    /// reconnect to when `url`'s is gone: tried in turn after it, each
    /// with the resume token, which works on any host of the zone.
    pub fallback: Vec<String>,
    /// How long an intent waits for its outcome before `act` gives up with
    /// `None` (the host answers every intent it reads; one it drops unread
    /// over a rate limit gets no answer).
    pub act_timeout: Duration,
    /// The session's moderator token (`host --moderator-token`): joins as
    /// a moderator.
    pub moderator_token: Option<String>,
}

impl JoinOptions {
    #[must_use]
    pub fn new(url: impl Into<String>, name: impl Into<String>) -> Self {
        Self {
            url: url.into(),
            name: name.into(),
            token: None,
            driver: Driver::Still,
            start: Viewpoint::new(glam::Vec3::ZERO, 0.0),
            sample_hz: 60.0,
            connect_timeout: Duration::from_secs(10),
            protocol_override: None,
            avatar: None,
            mic: None,
            speaker: None,
            uplink: None,
            password: None,
            reconnect: true,
            fallback: Vec::new(),
            act_timeout: Duration::from_secs(30),
            moderator_token: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JoinError {
    #[error("bad host URL '{url}': {why}")]
    Url { url: String, why: String },
    #[error("cannot connect to {url}: {source} (is `livingspace host` running there?)")]
    Connect {
        url: String,
        source: Box<tungstenite::Error>,
    },
    #[error("the host refused to let us in: {}", .0.message)]
    Rejected(Reject),
    #[error("no welcome from {url} within {secs} s")]
    Timeout { url: String, secs: u64 },
    #[error("the host broke the protocol: {0}")]
    Protocol(String),
    #[error("the connection closed before the welcome")]
    Closed,
    #[error("voice: {0}")]
    Voice(#[from] PhoneError),
}

/// Something a test or a UI may want to react to.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    MemberJoined {
        id: AvatarId,
        name: String,
    },
    MemberLeft {
        id: AvatarId,
        reason: LeaveReason,
    },
    Error(ErrorMsg),
    /// The connection is over; why, in words.
    Closed {
        reason: String,
    },
    /// The connection dropped and is back: as the same member (`resumed`),
    /// or afresh as avatar `id` when the host no longer knew us.
    Reconnected {
        id: AvatarId,
        resumed: bool,
    },
    /// A chat message for the room or for us.
    Chat(net::ChatMessage),
    /// The meeting's state, as the host told it.
    Meeting(net::MeetingState),
    /// We came into this acoustic place (its id), or out of every place.
    Place(Option<String>),
}

/// Joins a host and starts piloting. Must run inside an actix system.
pub async fn join(opts: JoinOptions) -> Result<ClientHandle, JoinError> {
    let url = mend_url(&opts.url)?;
    let mut urls = vec![url.clone()];
    for u in &opts.fallback {
        urls.push(mend_url(u)?);
    }
    // Open the voice files first: a missing WAV should fail the join, not
    // a minute into it.
    let phone = Phone::open(opts.mic.as_ref(), opts.speaker.as_ref())?;
    let hello = Hello {
        protocol: opts.protocol_override.unwrap_or(PROTOCOL_VERSION),
        name: opts.name.clone(),
        token: opts.token.clone(),
        encoding: Encoding::Binary,
        avatar: opts.avatar.clone(),
        watch: false,
        resume: None,
        password: opts.password.clone(),
        moderator_token: opts.moderator_token.clone(),
    };
    let (ws, welcome, bytes_sent, bytes_received) =
        handshake(&url, &hello, opts.connect_timeout).await?;
    let peers = welcome
        .members
        .iter()
        .map(|m| (m.id, PeerReport::seen(m)))
        .collect();
    let shared: Shared = Arc::new(Mutex::new(Tally {
        started: Instant::now(),
        report: Report {
            id: welcome.you,
            name: welcome.name.clone(),
            host: url.clone(),
            protocol: welcome.protocol,
            duration_s: 0.0,
            updates_sent: 0,
            updates_per_s: 0.0,
            updates_received: 0,
            bytes_sent,
            bytes_received,
            peers: Vec::new(),
            errors: Vec::new(),
            closed: None,
            drone_error: None,
            actions: Vec::new(),
            gestures_seen: Vec::new(),
            changes_seen: Vec::new(),
            boards: BTreeMap::new(),
            voice: VoiceReport {
                mic: opts.mic.as_ref().map(ToString::to_string),
                speaker: opts.speaker.as_ref().map(ToString::to_string),
                ..VoiceReport::default()
            },
            reconnects: 0,
            chat_sent: Vec::new(),
            chat_received: Vec::new(),
            meeting_acts: Vec::new(),
            meeting: net::MeetingState::default(),
            mix: net::MixSettings::default(),
            place: None,
            places_entered: Vec::new(),
        },
        room: welcome.room.clone(),
        peers,
        drone_errors: Vec::new(),
    }));

    let (sink, stream) = ws.split();
    let (out_tx, out_rx) = mpsc::unbounded_channel();
    let writer = Arc::new(Mutex::new(Some(tokio::spawn(write_loop(sink, out_rx)))));
    let resume_window = Duration::from_millis(u64::from(welcome.resume_window_ms));
    let resume_token = welcome.resume_token.clone();
    let (reconnect, client_writer) = (opts.reconnect, writer.clone());
    let (connect_timeout, act_timeout) = (opts.connect_timeout, opts.act_timeout);
    let (ev_tx, ev_rx) = mpsc::unbounded_channel();
    let heartbeat = Duration::from_millis(u64::from(welcome.heartbeat_ms.max(100)));
    let host_timeout = Duration::from_millis(u64::from(welcome.timeout_ms.max(500)));
    let policy = welcome.reckoning;
    let places = welcome.room.places.clone();
    let (driver, start, sample_hz) = (opts.driver.clone(), opts.start, opts.sample_hz);
    let tally = shared.clone();
    let uplink = opts.uplink.map(audio::link::Conditioner::new);
    let addr = Client::start_in_arbiter(&Arbiter::current(), move |ctx| {
        let reading = Some(ctx.add_stream(tagged(stream, 1)));
        let me = ctx.address();
        let pilot = Pilot::new(
            driver,
            start,
            sample_hz,
            policy,
            me.clone().recipient(),
            me.clone().recipient(),
        )
        .with_places(places, me.recipient())
        .start();
        Client {
            out: Some(out_tx),
            shared: tally,
            events: ev_tx,
            last_heard: Instant::now(),
            heartbeat,
            host_timeout,
            nonce: 0,
            pilot: pilot.clone().recipient(),
            resend: pilot.recipient(),
            acts: crate::client::acts::Pending::new(act_timeout),
            meets: crate::client::meet::Meets::default(),
            mic_muted: false,
            phone: Some(phone),
            uplink,
            t0: Instant::now(),
            voice_t0: Instant::now(),
            voice_ticks: 0,
            ping_sent: None,
            link: Reconnection {
                urls,
                at: 0,
                hello,
                connect_timeout,
                reconnect,
                resume_token,
                resume_window,
                reconnecting: None,
                attempt: 0,
                generation: 1,
                reading,
                writer: client_writer,
            },
        }
    });
    Ok(ClientHandle {
        addr,
        welcome,
        shared,
        events: ev_rx,
        writer,
    })
}

/// A joined participant.
pub struct ClientHandle {
    addr: Addr<Client>,
    welcome: Welcome,
    shared: Shared,
    events: mpsc::UnboundedReceiver<ClientEvent>,
    /// The current connection's writer (a reconnect starts a new one).
    writer: Writer,
}

impl ClientHandle {
    #[must_use]
    pub fn id(&self) -> AvatarId {
        self.welcome.you
    }

    /// The welcome as the host sent it (the zone's snapshot at join).
    #[must_use]
    pub fn welcome(&self) -> &Welcome {
        &self.welcome
    }

    /// The report as of now.
    #[must_use]
    pub fn report(&self) -> Report {
        snapshot(&self.shared)
    }

    /// The next event, or `None` after `within` or once the client is gone.
    pub async fn next_event(&mut self, within: Duration) -> Option<ClientEvent> {
        tokio::time::timeout(within, self.events.recv())
            .await
            .ok()
            .flatten()
    }

    /// Waits up to `within` for an event that `pred` accepts, skipping others.
    pub async fn wait_for(
        &mut self,
        within: Duration,
        mut pred: impl FnMut(&ClientEvent) -> bool,
    ) -> Option<ClientEvent> {
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let ev = tokio::time::timeout_at(deadline, self.events.recv())
                .await
                .ok()??;
            if pred(&ev) {
                return Some(ev);
            }
        }
    }

    /// Says goodbye, waits (up to two seconds) for it to be written, and
    /// returns the final report.
    pub async fn leave(self, reason: &str) -> Report {
        let _ = self
            .addr
            .send(LeaveNow {
                reason: reason.to_string(),
            })
            .await;
        let writer = self
            .writer
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        if let Some(writer) = writer {
            let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
        }
        snapshot(&self.shared)
    }

    /// A handle for acting on the room (intents), which may be moved to
    /// another task.
    #[must_use]
    pub fn acts(&self) -> crate::client::acts::Acts {
        crate::client::acts::Acts::new(
            self.addr.clone().recipient(),
            self.addr.clone().recipient(),
            self.shared.clone(),
        )
    }

    /// Simulates a killed process or a cut cable: the client stops at once,
    /// says nothing, and leaves the TCP connection open, so the host hears
    /// only silence.
    pub fn vanish(self) {
        self.addr.do_send(Vanish);
    }
}
