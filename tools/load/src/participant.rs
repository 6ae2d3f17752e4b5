//! One simulated participant: joins (a hello, or straight in at the
//! floor), then walks, talks or presses until told to stop, counting what
//! it sends and measuring what it receives.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use futures_util::{FutureExt, SinkExt, StreamExt};
use glam::Vec3;
use net::{ClientMsg, Encoding, Frame, Hello, Limits, PROTOCOL_VERSION, ServerMsg};
use tokio::sync::{Semaphore, mpsc, watch};
use tokio_tungstenite::tungstenite::Message;
use world::objects::slideboard::BoardAction;
use world::objects::{Intent, SlideTo};
use world::reckon::{Model, PilotReckoner, Policy};
use world::{AvatarState, Viewpoint};

use crate::shared::{Role, Server, Shared};
use crate::walk::Wanderer;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

pub(crate) struct Participant {
    pub(crate) i: usize,
    pub(crate) role: Role,
    pub(crate) server: Server,
    pub(crate) url: String,
    pub(crate) token: Option<String>,
    pub(crate) seed: u64,
    pub(crate) press_every: Duration,
    pub(crate) near_m: f32,
    /// When it joined: its walk's clock starts here.
    pub(crate) joined_at: Instant,
    pub(crate) walk: Wanderer,
    pub(crate) shared: Arc<Shared>,
}

/// What a participant learnt on joining.
struct Joined {
    policy: Policy,
    room: Option<world::objects::Room>,
}

impl Participant {
    pub(crate) async fn run(
        mut self,
        gate: Arc<Semaphore>,
        stop: watch::Receiver<bool>,
        joined: mpsc::UnboundedSender<Result<(), String>>,
    ) {
        let permit = gate.acquire().await;
        let got = tokio::time::timeout(Duration::from_secs(30), self.join()).await;
        drop(permit);
        let (mut ws, welcome) = match got {
            Ok(Ok(j)) => j,
            Ok(Err(e)) => {
                self.shared.error(e.clone());
                let _ = joined.send(Err(e));
                return;
            }
            Err(_) => {
                let e = "no welcome within 30 s".to_string();
                self.shared.error(e.clone());
                let _ = joined.send(Err(e));
                return;
            }
        };
        if self.role != Role::Actor {
            self.shared.walkers_joined.fetch_add(1, Ordering::Relaxed);
        }
        let _ = joined.send(Ok(()));
        if let Err(e) = self.live(&mut ws, welcome, stop).await {
            self.shared.error(e);
        }
    }

    async fn join(&self) -> Result<(Ws, Joined), String> {
        // No Nagle: a state is small and must leave at once.
        let config = tokio_tungstenite::tungstenite::protocol::WebSocketConfig::default()
            .read_buffer_size(actors::READ_BUFFER);
        let (mut ws, _) =
            tokio_tungstenite::connect_async_with_config(&self.url, Some(config), true)
                .await
                .map_err(|e| format!("cannot connect: {e}"))?;
        if self.server == Server::Floor {
            return Ok((
                ws,
                Joined {
                    policy: Policy::default(),
                    room: None,
                },
            ));
        }
        let hello = ClientMsg::Hello(Hello {
            protocol: PROTOCOL_VERSION,
            name: format!("load-{}-{}", self.seed, self.i),
            token: self.token.clone(),
            encoding: Encoding::Binary,
            avatar: None,
            watch: false,
            resume: None,
            password: None,
            moderator_token: None,
        });
        ws.send(Message::Binary(binary(&hello)?.into()))
            .await
            .map_err(|e| format!("cannot say hello: {e}"))?;
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        while let Some(msg) = ws.next().await {
            let msg = msg.map_err(|e| format!("connection error before the welcome: {e}"))?;
            let Message::Binary(b) = msg else {
                if let Message::Close(c) = msg {
                    return Err(format!(
                        "closed before the welcome: {}",
                        c.map(|c| c.reason.to_string()).unwrap_or_default()
                    ));
                }
                continue;
            };
            match net::decode::<ServerMsg>(Frame::Binary(&b), Some(Encoding::Binary), &limits) {
                Ok(ServerMsg::Welcome(w)) => {
                    return Ok((
                        ws,
                        Joined {
                            policy: w.reckoning,
                            room: Some(w.room),
                        },
                    ));
                }
                Ok(ServerMsg::Reject(r)) => return Err(format!("refused: {}", r.message)),
                Ok(_) => {}
                Err(e) => return Err(format!("bad message before the welcome: {e}")),
            }
        }
        Err("closed before the welcome".into())
    }

    /// Walks (talks, presses) until told to stop; an error ends it early.
    async fn live(
        &mut self,
        ws: &mut Ws,
        joined: Joined,
        mut stop: watch::Receiver<bool>,
    ) -> Result<(), String> {
        let sh = self.shared.clone();
        let mut pilot = PilotReckoner::new(Model::Circle, joined.policy);
        let heartbeat = Duration::from_secs_f32(joined.policy.heartbeat_s.max(0.05));
        // The presenters stand in front of the board's "next" button.
        let mut press = None;
        if self.role == Role::Actor
            && let Some((id, board)) = joined.room.as_ref().and_then(|r| r.boards.iter().next())
        {
            let button = board.button_world(BoardAction::Next);
            let n = board.normal_world();
            let at = Vec3::new(button.x, 0.0, button.z) + n * 0.5;
            self.walk = Wanderer::standing(Viewpoint::new(at, (-n.x).atan2(-n.z)));
            press = Some(id.clone());
        }
        let mut phone = if self.role == Role::Talker {
            let source = if self.i.is_multiple_of(2) {
                audio::SourceSpec::Chirp
            } else {
                audio::SourceSpec::Sine(180.0 + 20.0 * (self.i % 10) as f32)
            };
            Some(
                audio::phone::Phone::open(Some(&source), None)
                    .map_err(|e| format!("voice: {e}"))?,
            )
        } else {
            None
        };
        let mut voice = tokio::time::interval(Duration::from_millis(20));
        let mut presses = tokio::time::interval_at(
            tokio::time::Instant::now() + self.press_every.mul_f32(1.0 + (self.i % 7) as f32 / 7.0),
            self.press_every,
        );
        let mut seq = 0u32;
        let mut reset_board = false;
        self.joined_at = Instant::now();
        let joined_at = self.joined_at;
        let mut last_sent = Instant::now();
        let wake = tokio::time::sleep_until(tokio::time::Instant::now());
        tokio::pin!(wake);
        let limits = Limits {
            max_message_bytes: usize::MAX,
        };
        loop {
            tokio::select! {
                _ = stop.changed() => break,
                msg = ws.next() => {
                    let mut msg = Some(msg);
                    // Take everything already here before looking at the
                    // timers again.
                    while let Some(m) = msg {
                        let m = match m {
                            None => return Err("the connection ended without a close".into()),
                            Some(Err(e)) => return Err(format!("connection error: {e}")),
                            Some(Ok(m)) => m,
                        };
                        if let Some(reply) = self.on_message(&m, &limits, &mut reset_board)? {
                            self.send(ws, &reply).await?;
                        }
                        msg = ws.next().now_or_never();
                    }
                }
                () = &mut wake => {
                    if sh.measuring() {
                        let late = Instant::now().saturating_duration_since(wake.deadline().into_std());
                        sh.wake_lag.record(u64::try_from(late.as_micros()).unwrap_or(u64::MAX));
                    }
                    let t = joined_at.elapsed().as_secs_f32();
                    let changes = self.walk.advance(t);
                    let walking = self.role != Role::Actor;
                    if walking {
                        sh.count(&sh.walker_changes, changes);
                    }
                    let (vp, v, w) = self.walk.at(t);
                    let now = sh.now_us();
                    if let Some(u) = pilot.direct(now, vp.pos_world, vp.heading, v, w) {
                        self.send(ws, &ClientMsg::State(u.state)).await?;
                        sh.count(&sh.updates_sent, 1);
                        if walking {
                            sh.count(&sh.walker_updates, 1);
                        }
                        last_sent = Instant::now();
                    }
                    // Wake for the next course change or the heartbeat,
                    // whichever is first (and a few samples' worth for the
                    // pilot's first update).
                    let change = joined_at + Duration::from_secs_f32(self.walk.next_change_s().min(1e6));
                    let beat = last_sent + heartbeat + Duration::from_millis(1);
                    let soon = Instant::now() + Duration::from_millis(16);
                    let at = if pilot.last_sent().is_none() { soon } else { change.min(beat) };
                    wake.as_mut().reset(tokio::time::Instant::from_std(at));
                }
                _ = voice.tick(), if phone.is_some() => {
                    let Some(p) = phone.as_mut() else { continue };
                    if let Some(c) = p.capture().map_err(|e| format!("voice: {e}"))? {
                        let bytes = net::VoiceFrame::uplink(c.seq, c.timestamp, c.packet).encode();
                        sh.count(&sh.bytes_up, bytes.len() as u64);
                        ws.send(Message::Binary(bytes.into())).await.map_err(|e| format!("cannot send: {e}"))?;
                        sh.count(&sh.voice_sent, 1);
                    }
                }
                _ = presses.tick(), if press.is_some() => {
                    let Some(board) = press.clone() else { continue };
                    let intent = if std::mem::take(&mut reset_board) {
                        Intent::Slide { board, to: SlideTo::Index(0) }
                    } else {
                        let sensor = format!("{board}.next");
                        let Some(s) = joined.room.as_ref().and_then(|r| r.sensor(&sensor)) else {
                            continue;
                        };
                        Intent::Touch { sensor, point: s.position, normal: s.normal }
                    };
                    seq += 1;
                    self.send(ws, &ClientMsg::Intent(net::IntentMsg { seq, intent })).await?;
                    sh.count(&sh.intents[0], 1);
                }
            }
        }
        if self.server == Server::Host {
            let _ = self
                .send(
                    ws,
                    &ClientMsg::Leave(net::Leave {
                        reason: "load run over".into(),
                    }),
                )
                .await;
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), ws.close(None)).await;
        Ok(())
    }

    /// One message from the server: counted, measured, and answered when
    /// it needs an answer (a ping).
    fn on_message(
        &self,
        msg: &Message,
        limits: &Limits,
        reset_board: &mut bool,
    ) -> Result<Option<ClientMsg>, String> {
        let sh = &self.shared;
        let bytes = match msg {
            Message::Binary(b) => &b[..],
            Message::Close(c) => {
                return Err(format!(
                    "the server closed the connection: {}",
                    c.as_ref().map(|c| c.reason.to_string()).unwrap_or_default()
                ));
            }
            Message::Text(_) => return Err("a text frame on a binary session".into()),
            _ => return Ok(None),
        };
        sh.count(&sh.bytes_down, bytes.len() as u64);
        if net::is_voice(bytes) {
            sh.count(&sh.voice_received, 1);
            return Ok(None);
        }
        let now = sh.now_us();
        let frame = Frame::Binary(bytes);
        if self.server == Server::Floor {
            match net::decode::<ClientMsg>(frame, Some(Encoding::Binary), limits) {
                Ok(ClientMsg::State(s)) => self.received(&s, now),
                Ok(_) => {}
                Err(e) => sh.error(format!("bad frame from the floor: {e}")),
            }
            return Ok(None);
        }
        match net::decode::<ServerMsg>(frame, Some(Encoding::Binary), limits) {
            Ok(ServerMsg::State(p)) => self.received(&p.state, now),
            Ok(ServerMsg::Ping(p)) => {
                return Ok(Some(ClientMsg::Pong(net::Pong { nonce: p.nonce })));
            }
            Ok(ServerMsg::Error(e)) => {
                sh.error(format!("host error ({:?}): {}", e.code, e.message))
            }
            Ok(ServerMsg::Closing(c)) => return Err(format!("the host is closing: {}", c.reason)),
            Ok(ServerMsg::Outcome(o)) => match o.outcome {
                net::Outcome::Applied { .. } => sh.count(&sh.intents[1], 1),
                net::Outcome::Refused { .. } => {
                    sh.count(&sh.intents[2], 1);
                    *reset_board = true;
                }
            },
            Ok(_) => {}
            Err(e) => sh.error(format!("bad message from the host: {e}")),
        }
        Ok(None)
    }

    fn received(&self, s: &AvatarState, now_us: u64) {
        let sh = &self.shared;
        if sh.measuring() {
            sh.updates_received.fetch_add(1, Ordering::Relaxed);
            let us = now_us.saturating_sub(s.time_us);
            sh.latency_all.record(us);
            // Where this participant stands now, not at its last wake (a
            // third of a second and half a metre ago, or more): the host
            // holds back a far state it judged beyond `near_m`, and a
            // receiver placed by its last wake took some of those for near
            // ones, 300-400 ms late. A metre's slack still: the host judges
            // by where the receiver's drone stood at its last pass.
            let here = self
                .walk
                .at(self.joined_at.elapsed().as_secs_f32())
                .0
                .pos_world;
            let d = Vec3::new(s.pos_world.x - here.x, 0.0, s.pos_world.z - here.z).length();
            if d <= self.near_m - 1.0 {
                sh.latency.record(us);
            }
        }
    }

    async fn send(&self, ws: &mut Ws, msg: &ClientMsg) -> Result<(), String> {
        let bytes = binary(msg)?;
        self.shared.count(&self.shared.bytes_up, bytes.len() as u64);
        ws.send(Message::Binary(bytes.into()))
            .await
            .map_err(|e| format!("cannot send: {e}"))
    }
}

/// A message in the binary encoding.
fn binary(msg: &ClientMsg) -> Result<Vec<u8>, String> {
    match net::encode(msg, Encoding::Binary) {
        Ok(net::OwnedFrame::Binary(b)) => Ok(b),
        Ok(net::OwnedFrame::Text(_)) => Err("the binary encoding gave a text frame".into()),
        Err(e) => Err(format!("cannot encode: {e}")),
    }
}
