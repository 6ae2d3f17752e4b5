//! The near band, relayed from the sender's session thread.
//!
//! A relayed state used to cross three threads in the host: the sender's
//! session (read, decode), the zone (interest, encode, a push into each
//! receiver's queue), the receiver's writer. The near band — every state,
//! at once, to those within `near_m` (`world::interest`) — is the one the
//! load's latency goal judges, and its crossing through the zone's thread
//! waited for that thread (its own work: drones, passes, the far band) and
//! for a core. Now the sender's session pushes the state straight into the
//! near receivers' queues, from [`Nearby`]: a copy of who is connected
//! here and where each stood, which the zone publishes and the session
//! threads read. The zone stays the authority: it admits and removes
//! members (and so who is in [`Nearby`]), still gets every state (drones,
//! the latest state for newcomers, the far band, the rest of the range on
//! a start or a stop, other hosts), and sends everyone the session did not
//! ([`world::interest::Relay::update_sent`]). A session sends only its own
//! avatar's states, after its rate limits, as before; one whose connection
//! the zone no longer holds for its member (replaced by a resume) relays
//! nothing this way.
//!
//! The places are at most one zone pass old (the zone's pass, every 20 ms): a
//! receiver that has walked into the band since gets the state from the
//! zone, as before, and one that has walked out has it a little early.

use std::collections::HashMap;
use std::sync::{Arc, RwLock};

use axum::extract::ws::Message;
use glam::Vec2;
use net::{PeerState, ServerMsg};
use world::{AvatarId, AvatarState};

use crate::conn::outbox::Outlet;
use crate::conn::outgoing::{Conn, Outgoing};

/// Who is connected here and where each stands, as the zone last published
/// it; read by the session threads to relay the near band.
pub struct Nearby {
    near_m: f32,
    // `std::sync::RwLock`s held only to clone an `Arc` (readers) or swap
    // one in (the zone): never across an `.await`, and never while
    // pushing.
    conns: RwLock<Arc<HashMap<AvatarId, Conn>>>,
    places: RwLock<Arc<[(AvatarId, Vec2)]>>,
}

impl Nearby {
    #[must_use]
    pub fn new(near_m: f32) -> Self {
        Self {
            near_m,
            conns: RwLock::new(Arc::new(HashMap::new())),
            places: RwLock::new(Arc::from([])),
        }
    }

    /// The members connected here now (the zone's roster).
    pub fn publish_conns(&self, conns: HashMap<AvatarId, Conn>) {
        *self.conns.write().unwrap_or_else(|p| p.into_inner()) = Arc::new(conns);
    }

    /// Where the members connected here stand on the floor (those that
    /// have said).
    pub fn publish_places(&self, places: Vec<(AvatarId, Vec2)>) {
        *self.places.write().unwrap_or_else(|p| p.into_inner()) = Arc::from(places);
    }

    /// Sends `from`'s new `state` to the members in its near band, if `own`
    /// is the connection the zone holds for `from`: who got it, sorted,
    /// for the zone to leave out.
    pub fn relay(
        &self,
        from: AvatarId,
        own: &Arc<Outlet<Message>>,
        state: AvatarState,
    ) -> Vec<AvatarId> {
        let conns = self.conns.read().unwrap_or_else(|p| p.into_inner()).clone();
        if !conns
            .get(&from)
            .is_some_and(|c| Arc::ptr_eq(&c.outlet, own))
        {
            return Vec::new();
        }
        let places = self
            .places
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let mut sent: Vec<AvatarId> =
            world::interest::near_band(&places, from, state.pos_world, self.near_m)
                .filter(|id| conns.contains_key(id))
                .collect();
        if sent.is_empty() {
            return sent;
        }
        let out = Outgoing::new(ServerMsg::State(PeerState { id: from, state }));
        for id in &sent {
            conns[id].send(&out);
        }
        sent.sort_unstable();
        sent
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use actix::prelude::*;
    use net::Encoding;

    use crate::conn::outbox::OutboxLimits;
    use crate::conn::outgoing::Outbound;

    struct Sink;
    impl Actor for Sink {
        type Context = Context<Self>;
    }
    impl Handler<Outbound> for Sink {
        type Result = ();
        fn handle(&mut self, _: Outbound, _: &mut Self::Context) {}
    }

    fn conn(session: &Addr<Sink>) -> Conn {
        Conn {
            session: session.clone().recipient(),
            outlet: Arc::new(Outlet::new(OutboxLimits::default())),
            encoding: Encoding::Binary,
        }
    }

    fn at(x: f32) -> AvatarState {
        AvatarState {
            pos_world: glam::Vec3::new(x, 0.0, 0.0),
            time_us: 7,
            ..AvatarState::default()
        }
    }

    #[actix_rt::test]
    async fn the_near_band_gets_the_state_from_the_senders_thread_and_nobody_else() {
        let session = Sink.start();
        let nearby = Nearby::new(8.0);
        let conns: HashMap<AvatarId, Conn> = (1..=4).map(|id| (id, conn(&session))).collect();
        nearby.publish_conns(conns.clone());
        // 1 the sender, 2 near, 3 beyond near_m, 4 not placed yet (the
        // zone's to reach: it hears everyone).
        nearby.publish_places(vec![
            (1, Vec2::ZERO),
            (2, Vec2::new(5.0, 0.0)),
            (3, Vec2::new(10.0, 0.0)),
        ]);
        assert_eq!(nearby.relay(1, &conns[&1].outlet, at(1.0)), [2]);
        assert_eq!(conns[&2].outlet.queued(), 1);
        for id in [1, 3, 4] {
            assert_eq!(conns[&id].outlet.queued(), 0, "{id} got nothing");
        }
        // A connection that is not the member's (one it has since
        // replaced by resuming) relays nothing this way.
        let stale = Arc::new(Outlet::new(OutboxLimits::default()));
        assert!(nearby.relay(1, &stale, at(1.0)).is_empty());
        // Nor does a member the zone has not published (a newcomer, or
        // one gone): the zone relays its states itself.
        assert!(nearby.relay(9, &conns[&1].outlet, at(1.0)).is_empty());
        assert_eq!(conns[&2].outlet.queued(), 1);
    }
}
