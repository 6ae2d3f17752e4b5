//! The zone's bus: subject names, what a host says about its members
//! ([`BusEvent`]) in its [`Envelope`] and their (de)coding (postcard,
//! bounded, values checked as the wire's are), and the messages the bus
//! brings to the host's actors ([`FromBus`] for the Zone, [`RemoteVoice`]
//! for the mixer). Imports nothing else of the crate but `cluster::{error, limits}`.

use std::time::Instant;

use actix::prelude::*;
use net::{Member, MemberLeft, PeerState, ServerMsg, WireMessage};
use serde::{Deserialize, Serialize};
use world::AvatarId;
use world::objects::Applied;

use crate::cluster::error::{ClusterError, check_name};
use crate::cluster::limits::{CLUSTER_FORMAT, MAX_BUS_BYTES};

/// The zone's subjects: `livingspace.ZONE.host.HOST` carries everything
/// one host says about its members.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subjects {
    zone: String,
}

impl Subjects {
    pub fn new(zone: &str) -> Result<Self, ClusterError> {
        check_name("zone name", zone)?;
        Ok(Self {
            zone: zone.to_string(),
        })
    }

    /// Where `host` publishes.
    #[must_use]
    pub fn host(&self, host: &str) -> String {
        format!("livingspace.{}.host.{host}", self.zone)
    }

    /// What every host of the zone subscribes to.
    #[must_use]
    pub fn all_hosts(&self) -> String {
        format!("livingspace.{}.host.*", self.zone)
    }
}

/// What a host says about its own members. Variant order is part of the
/// encoding: append, never reorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BusEvent {
    /// I am alive, and these are all my members (with their latest
    /// states): how a host that starts later learns who is where, and how
    /// a lost join or leave is made good.
    Beat {
        members: Vec<Member>,
    },
    Joined(Member),
    Left(MemberLeft),
    State(PeerState),
    /// A member gestured (an `Express` intent applied by its host).
    Gesture(Applied),
    /// I am shutting down: my members are gone.
    Bye,
    /// One voice frame of a member of this host, as it sent it (once per
    /// frame, whatever the number of hosts and listeners): every other
    /// host mixes it for its own listeners.
    Voice {
        id: AvatarId,
        seq: u16,
        timestamp: u32,
        packet: Vec<u8>,
    },
    /// A member came back here with its resume token (from another host,
    /// alive or dead, or from this one): it is this host's now. The
    /// membership's record says so first (the membership records), so of two
    /// hosts only one ever says this of a member at a time.
    Took(Member),
}

/// One bus message: who says it, in which format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub format: u16,
    pub host: String,
    pub event: BusEvent,
}

/// Encodes what `host` says.
#[must_use]
pub fn encode(host: &str, event: &BusEvent) -> Vec<u8> {
    #[derive(Serialize)]
    struct Out<'a> {
        format: u16,
        host: &'a str,
        event: &'a BusEvent,
    }
    // Serializing these types into a Vec cannot fail.
    postcard::to_allocvec(&Out {
        format: CLUSTER_FORMAT,
        host,
        event,
    })
    .unwrap_or_default()
}

/// Decodes a bus message, bounding its size and checking its values as the
/// wire's decoder does for the same types.
pub fn decode(bytes: &[u8]) -> Result<Envelope, ClusterError> {
    if bytes.len() > MAX_BUS_BYTES {
        return Err(ClusterError::TooLarge(bytes.len()));
    }
    // The format and host come first, so that another format is named as
    // such rather than reported as garbage.
    let (format, rest): (u16, &[u8]) =
        postcard::take_from_bytes(bytes).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    let (host, _): (String, &[u8]) =
        postcard::take_from_bytes(rest).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    if format != CLUSTER_FORMAT {
        return Err(ClusterError::Format {
            host,
            theirs: format,
        });
    }
    let env: Envelope =
        postcard::from_bytes(bytes).map_err(|e| ClusterError::Malformed(e.to_string()))?;
    check_name("host id", &env.host).map_err(|_| {
        ClusterError::Malformed(format!("host id '{}' is not a subject token", env.host))
    })?;
    let states: Vec<PeerState> = match &env.event {
        BusEvent::Beat { members } => members
            .iter()
            .filter_map(|m| m.state.map(|state| PeerState { id: m.id, state }))
            .collect(),
        BusEvent::Joined(m) | BusEvent::Took(m) => m
            .state
            .map(|state| PeerState { id: m.id, state })
            .into_iter()
            .collect(),
        BusEvent::State(s) => vec![s.clone()],
        BusEvent::Voice { packet, .. } => {
            if packet.len() > net::voice::MAX_OPUS_BYTES {
                return Err(ClusterError::BadValue {
                    host: env.host,
                    reason: format!(
                        "a voice packet of {} bytes, over Opus's largest ({})",
                        packet.len(),
                        net::voice::MAX_OPUS_BYTES
                    ),
                });
            }
            Vec::new()
        }
        BusEvent::Left(_) | BusEvent::Gesture(_) | BusEvent::Bye => Vec::new(),
    };
    for s in states {
        ServerMsg::State(s)
            .validate()
            .map_err(|e| ClusterError::BadValue {
                host: env.host.clone(),
                reason: e.to_string(),
            })?;
    }
    Ok(env)
}

/// What the zone must do about remote members after hearing the bus.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// A member of another host, new to this one.
    Join(Member),
    /// A known remote member's latest state.
    State(PeerState),
    /// A remote member left, as its host says (the host stands it up if
    /// it sat).
    Leave(MemberLeft),
    /// A remote member is gone with its host (silent, or said goodbye):
    /// nobody on that host will stand it up, and it may come back to any
    /// host within the resume window.
    Gone(MemberLeft),
    /// A member this host knew of from no other host (one of its own, one
    /// gone with its host, or a stranger) came back on another host.
    Took(Member),
    /// A remote member moved from one other host to another, with its
    /// resume token: the same member, nothing to tell anyone.
    Moved(Member),
}

/// A bus message from another host, for the Zone.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct FromBus(pub Envelope);
/// A voice frame of a member of another host, off the bus, and when it
/// was read.
#[derive(Message, Debug)]
#[rtype(result = "()")]
pub struct RemoteVoice {
    pub host: String,
    pub id: AvatarId,
    pub seq: u16,
    pub timestamp: u32,
    pub packet: Vec<u8>,
    pub arrived: Instant,
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use net::LeaveReason;
    use world::AvatarState;

    pub(crate) fn member(id: AvatarId, name: &str) -> Member {
        Member {
            id,
            name: name.into(),
            state: None,
            avatar: None,
        }
    }

    pub(crate) fn env(host: &str, event: BusEvent) -> Envelope {
        Envelope {
            format: CLUSTER_FORMAT,
            host: host.into(),
            event,
        }
    }

    #[test]
    fn subjects_name_the_zone_and_host_and_refuse_bad_tokens() {
        let s = Subjects::new("lobby").unwrap();
        assert_eq!(s.host("h-1"), "livingspace.lobby.host.h-1");
        assert_eq!(s.all_hosts(), "livingspace.lobby.host.*");
        for bad in ["", "a.b", "a b", "*", ">", &"x".repeat(65)] {
            let e = Subjects::new(bad).unwrap_err().to_string();
            assert!(e.contains("letters, digits"), "{e}");
        }
        assert!(check_name("host id", "host_2-b").is_ok());
    }

    #[test]
    fn messages_round_trip_and_bad_ones_are_named() {
        let mut m = member(5, "ada");
        m.state = Some(AvatarState {
            time_us: 9,
            ..AvatarState::default()
        });
        for event in [
            BusEvent::Beat {
                members: vec![m.clone()],
            },
            BusEvent::Joined(m.clone()),
            BusEvent::Left(MemberLeft {
                id: 5,
                reason: LeaveReason::Left,
            }),
            BusEvent::State(PeerState {
                id: 5,
                state: m.state.unwrap(),
            }),
            BusEvent::Bye,
            BusEvent::Voice {
                id: 5,
                seq: 9,
                timestamp: 960,
                packet: vec![1, 2, 3],
            },
        ] {
            let bytes = encode("h1", &event);
            assert_eq!(decode(&bytes).unwrap(), env("h1", event));
        }
        // Another format is named as such.
        let mut other = postcard::to_allocvec(&(CLUSTER_FORMAT + 1, "h9")).unwrap();
        other.extend_from_slice(&[0; 4]);
        let e = decode(&other).unwrap_err();
        assert!(
            matches!(e, ClusterError::Format { ref host, theirs } if host == "h9" && theirs == CLUSTER_FORMAT + 1),
            "{e}"
        );
        assert!(matches!(decode(&[1, 2]), Err(ClusterError::Malformed(_))));
        assert!(matches!(
            decode(&vec![0; MAX_BUS_BYTES + 1]),
            Err(ClusterError::TooLarge(_))
        ));
        // Values are checked as the wire checks them.
        let mut nan = m.state.unwrap();
        nan.pos_world.x = f32::NAN;
        let bytes = encode("h1", &BusEvent::State(PeerState { id: 5, state: nan }));
        assert!(matches!(decode(&bytes), Err(ClusterError::BadValue { .. })));
        // A voice packet over the wire's bound is refused.
        let big = BusEvent::Voice {
            id: 5,
            seq: 0,
            timestamp: 0,
            packet: vec![0; net::voice::MAX_OPUS_BYTES + 1],
        };
        assert!(matches!(
            decode(&encode("h1", &big)),
            Err(ClusterError::BadValue { .. })
        ));
        // A host id that is not a subject token is refused.
        let bytes = encode("h.1", &BusEvent::Bye);
        assert!(matches!(decode(&bytes), Err(ClusterError::Malformed(_))));
    }
}
