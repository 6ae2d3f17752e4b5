//! What the host has yet to write to one member, bounded.
//!
//! A member whose socket stops draining (a stalled laptop, a cut network
//! that TCP has not noticed, a client that stopped reading) must not make the
//! host hold an ever-growing backlog, and must not slow anyone else. So each
//! connection's outgoing messages wait in an [`Outbox`], which keeps every
//! kind of message in its own way:
//!
//! - *latest-only* messages (an avatar's state, the pose frame, the drone
//!   echo): a newer one replaces the queued one in its place, since only the
//!   newest matters;
//! - *voice* frames: at most [`OutboxLimits::max_voice`] wait; more are
//!   dropped (late voice is worse than none, and the jitter buffer conceals);
//! - *control* messages that must arrive (joins, leaves, changes, outcomes,
//!   errors, pongs): kept, up to [`OutboxLimits::max_control`].
//!
//! A member still behind after that — the control bound reached, or the
//! oldest queued message older than [`OutboxLimits::max_behind`] — is
//! [`Behind`], and the session disconnects it with that reason. The
//! [`Outbox`] is plain code; [`Outlet`] shares it between the session actor
//! (which pushes) and the writer task (which drains it into the socket,
//! [`drain`]).

use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use futures_util::{Sink, SinkExt};
use tokio::sync::Notify;
use world::AvatarId;

/// How a queued message may be thinned when the member falls behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Only the newest of this key matters.
    Latest(Key),
    /// A voice frame: dropped when too many wait.
    Voice,
    /// Must arrive, in order.
    Control,
}

/// What a latest-only message is the latest of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Key {
    /// An avatar's state.
    Avatar(AvatarId),
    /// Everyone's animated pose (viewers).
    Poses,
    /// Where the host's drone of the member stands.
    Echo,
}

/// The bounds of one member's outbox.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutboxLimits {
    /// Control messages that may wait; one more and the member is behind.
    pub max_control: usize,
    /// Voice frames that may wait (50 are a second of voice).
    pub max_voice: usize,
    /// The oldest waiting message may be this old; older, the member is
    /// behind.
    pub max_behind: Duration,
}

impl Default for OutboxLimits {
    /// Generous for a client that is merely slow (a second of voice, 1,024
    /// control messages, 10 s), tight enough that a dead one is let go
    /// before it costs the host anything.
    fn default() -> Self {
        Self {
            max_control: 1024,
            max_voice: 50,
            max_behind: Duration::from_secs(10),
        }
    }
}

/// Why a member was given up on.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Behind {
    #[error(
        "your connection fell behind: {waiting} messages that must arrive were waiting to be sent; \
         the host disconnected you (is the connection too slow, or did the client stop reading?)"
    )]
    TooManyWaiting { waiting: usize },
    #[error(
        "your connection fell behind: nothing sent could be delivered for {secs:.1} s; \
         the host disconnected you (is the connection too slow, or did the client stop reading?)"
    )]
    Stalled { secs: f32 },
}

/// Counters of what an outbox thinned out.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OutboxStats {
    /// Latest-only messages replaced by a newer one before being sent.
    pub replaced: u64,
    /// Voice frames dropped.
    pub voice_dropped: u64,
}

struct Slot<T> {
    kind: Kind,
    /// A latest-only message's place in its key's order (an avatar
    /// state's `time_us`), 0 when it has none.
    order: u64,
    at: Instant,
    item: T,
}

/// One member's bounded queue of outgoing messages (see the module docs).
pub struct Outbox<T> {
    limits: OutboxLimits,
    queue: VecDeque<Slot<T>>,
    /// Sequence number of `queue[0]`: slot `s` sits at `s - head`.
    head: u64,
    /// Where each key's queued message sits (its sequence number).
    latest: HashMap<Key, u64>,
    control: usize,
    voice: usize,
    stats: OutboxStats,
}

impl<T> Outbox<T> {
    #[must_use]
    pub fn new(limits: OutboxLimits) -> Self {
        Self {
            limits,
            queue: VecDeque::new(),
            head: 0,
            latest: HashMap::new(),
            control: 0,
            voice: 0,
            stats: OutboxStats::default(),
        }
    }

    /// Queues `item` at `now`. A latest-only item replaces its key's
    /// waiting one in place; a voice frame beyond the bound is dropped.
    /// Errs when the member is behind (the item is not queued).
    #[cfg(test)]
    pub fn push(&mut self, kind: Kind, item: T, now: Instant) -> Result<(), Behind> {
        self.push_ordered(kind, 0, item, now)
    }

    /// [`Outbox::push`] for a latest-only item that has a place in its
    /// key's order (an avatar state's `time_us`): one older than its key's
    /// waiting one is dropped instead of replacing it. A state reaches a
    /// member from two threads — the sender's session (the near band) and
    /// the zone (the rest, held states, newcomers to its range) — and the
    /// zone's may be the older one.
    pub fn push_ordered(
        &mut self,
        kind: Kind,
        order: u64,
        item: T,
        now: Instant,
    ) -> Result<(), Behind> {
        if let Some(front) = self.queue.front() {
            let waited = now.saturating_duration_since(front.at);
            if waited > self.limits.max_behind {
                return Err(Behind::Stalled {
                    secs: waited.as_secs_f32(),
                });
            }
        }
        match kind {
            Kind::Latest(key) => {
                if let Some(seq) = self.latest.get(&key) {
                    let i = usize::try_from(seq - self.head).unwrap_or(usize::MAX);
                    if let Some(slot) = self.queue.get_mut(i) {
                        // The old one's place, so it goes out no later than
                        // it would have; its age stays, so a stall shows.
                        if order >= slot.order {
                            slot.item = item;
                            slot.order = order;
                        }
                        self.stats.replaced += 1;
                        return Ok(());
                    }
                }
                self.latest.insert(key, self.head + self.queue.len() as u64);
            }
            Kind::Voice => {
                if self.voice >= self.limits.max_voice {
                    self.stats.voice_dropped += 1;
                    return Ok(());
                }
                self.voice += 1;
            }
            Kind::Control => {
                if self.control >= self.limits.max_control {
                    return Err(Behind::TooManyWaiting {
                        waiting: self.control,
                    });
                }
                self.control += 1;
            }
        }
        self.queue.push_back(Slot {
            kind,
            order,
            at: now,
            item,
        });
        Ok(())
    }

    /// The next message to write.
    pub fn pop(&mut self) -> Option<T> {
        let slot = self.queue.pop_front()?;
        let seq = self.head;
        self.head += 1;
        match slot.kind {
            Kind::Latest(key) => {
                if self.latest.get(&key) == Some(&seq) {
                    self.latest.remove(&key);
                }
            }
            Kind::Voice => self.voice -= 1,
            Kind::Control => self.control -= 1,
        }
        Some(slot.item)
    }

    /// Drops everything waiting (a member given up on gets only its
    /// goodbye).
    pub fn clear(&mut self) {
        while self.pop().is_some() {}
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.queue.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    #[must_use]
    pub fn stats(&self) -> OutboxStats {
        self.stats
    }
}

/// An [`Outbox`] shared by the session that fills it and the writer task
/// that drains it.
pub struct Outlet<T> {
    // A `std::sync::Mutex`, not a Tokio one: it is held only to push or pop,
    // never across an `.await`.
    inner: Mutex<Inner<T>>,
    wake: Notify,
}

struct Inner<T> {
    outbox: Outbox<T>,
    /// No more pushes; the writer ends after what is queued.
    closed: bool,
    /// A push found the member behind: later pushes are dropped until the
    /// session, told once, closes the outlet with its goodbye.
    gave_up: bool,
    /// The writer ends now, whatever is queued or half-written.
    aborted: bool,
    /// The writer is to write what waits: a push woke it, or deferred
    /// messages were called for ([`Outlet::wake_deferred`]). Cleared when
    /// the queue runs empty; while it is false, what waits was deferred.
    due: bool,
    /// When the first of the deferred messages waiting was queued.
    deferred_since: Option<Instant>,
}

impl<T> Outlet<T> {
    #[must_use]
    pub fn new(limits: OutboxLimits) -> Self {
        Self {
            inner: Mutex::new(Inner {
                outbox: Outbox::new(limits),
                closed: false,
                gave_up: false,
                aborted: false,
                due: false,
                deferred_since: None,
            }),
            wake: Notify::new(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner<T>> {
        // Pushing and popping leave the queue consistent at every step, so
        // a panic elsewhere while holding the lock is no reason to stop.
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Queues a message for the writer (see [`Outbox::push`]); after
    /// [`Outlet::close`] it is dropped. Errs once, for the push that finds
    /// the member behind: whoever gets the error tells the session, and
    /// every push after it is dropped (the session, the zone and the mixer
    /// all push here, and the member needs telling only once).
    pub fn push(&self, kind: Kind, item: T) -> Result<(), Behind> {
        self.push_all([(kind, item)])
    }

    /// Queues several messages, in order, under one lock and with one wake
    /// of the writer (see [`Outlet::push`]: the same rules, each message
    /// its own). The zone's periodic passes send a member dozens of states
    /// at once; one by one, each was a lock that the writer on another
    /// thread contends for, and each could wake it.
    pub fn push_all(&self, items: impl IntoIterator<Item = (Kind, T)>) -> Result<(), Behind> {
        self.push_all_ordered(items.into_iter().map(|(kind, item)| (kind, 0, item)))
    }

    /// [`Outlet::push_all`] with each item's place in its key's order
    /// ([`Outbox::push_ordered`]).
    pub fn push_all_ordered(
        &self,
        items: impl IntoIterator<Item = (Kind, u64, T)>,
    ) -> Result<(), Behind> {
        self.queue(items, true)
    }

    /// [`Outlet::push_all_ordered`] without waking the writer: the
    /// messages go out with the next write a woken push makes (a voice
    /// frame, a near avatar's state, a control message), or when
    /// [`Outlet::wake_deferred`] calls for them. For what may wait some
    /// tens of milliseconds — the far band's states, two a second from
    /// each of a hundred avatars and more — so that they share the
    /// member's writes instead of each costing a write, a wake of the
    /// writer and one of the reader at the other end.
    pub fn push_all_deferred(
        &self,
        items: impl IntoIterator<Item = (Kind, u64, T)>,
    ) -> Result<(), Behind> {
        self.queue(items, false)
    }

    fn queue(
        &self,
        items: impl IntoIterator<Item = (Kind, u64, T)>,
        wake: bool,
    ) -> Result<(), Behind> {
        let mut inner = self.lock();
        if inner.closed || inner.gave_up {
            return Ok(());
        }
        let now = Instant::now();
        let mut pushed = false;
        let mut result = Ok(());
        for (kind, order, item) in items {
            if let Err(behind) = inner.outbox.push_ordered(kind, order, item, now) {
                inner.gave_up = true;
                result = Err(behind);
                break;
            }
            pushed = true;
        }
        let wake = wake && pushed;
        if wake {
            inner.due = true;
        } else if pushed && !inner.due {
            inner.deferred_since.get_or_insert(now);
        }
        drop(inner);
        if wake {
            self.wake.notify_one();
        }
        result
    }

    /// Has the writer write the deferred messages waiting
    /// ([`Outlet::push_all_deferred`]) if the first of them has waited
    /// `longer_than`. Whoever defers calls this for its bound: the zone,
    /// at each of its 20 ms passes. Answers whether deferred messages
    /// still wait for a later call (none do once a write is due: it
    /// takes them all).
    pub fn wake_deferred(&self, longer_than: Duration) -> bool {
        let mut inner = self.lock();
        if inner.due || inner.outbox.is_empty() || inner.closed {
            return false;
        }
        let Some(since) = inner.deferred_since else {
            return false;
        };
        if since.elapsed() < longer_than {
            return true;
        }
        inner.due = true;
        drop(inner);
        self.wake.notify_one();
        false
    }

    /// Queues the last messages; the writer closes the socket after them.
    /// With `flush` false, whatever still waits is dropped first.
    pub fn close(&self, last: impl IntoIterator<Item = T>, flush: bool) {
        let mut inner = self.lock();
        if inner.closed {
            return;
        }
        if !flush {
            inner.outbox.clear();
        }
        // The last messages go in past the bounds: they are the goodbye.
        for item in last {
            inner.outbox.control += 1;
            inner.outbox.queue.push_back(Slot {
                kind: Kind::Control,
                order: 0,
                at: Instant::now(),
                item,
            });
        }
        inner.closed = true;
        inner.due = true;
        drop(inner);
        self.wake.notify_one();
    }

    /// Ends the writer at once, even mid-write (the peer is gone or will
    /// not read).
    pub fn abort(&self) {
        self.lock().aborted = true;
        self.wake.notify_one();
    }

    #[must_use]
    pub fn stats(&self) -> OutboxStats {
        self.lock().outbox.stats()
    }

    /// How many messages wait to be written.
    #[must_use]
    pub fn queued(&self) -> usize {
        self.lock().outbox.len()
    }

    /// The next message, waiting for one; `None` when the writer should
    /// end.
    async fn next(&self) -> Option<T> {
        loop {
            {
                let mut inner = self.lock();
                if inner.aborted {
                    return None;
                }
                if inner.due || inner.closed {
                    if let Some(item) = Self::pop_locked(&mut inner) {
                        return Some(item);
                    }
                    if inner.closed {
                        return None;
                    }
                }
            }
            self.wake.notified().await;
        }
    }

    /// The next message if one waits now (and the writer should go on).
    fn try_pop(&self) -> Option<T> {
        let mut inner = self.lock();
        if inner.aborted {
            return None;
        }
        Self::pop_locked(&mut inner)
    }

    /// Pops the next message; the queue run empty, nothing is due.
    fn pop_locked(inner: &mut Inner<T>) -> Option<T> {
        let item = inner.outbox.pop();
        if inner.outbox.is_empty() {
            inner.due = false;
            inner.deferred_since = None;
        }
        item
    }

    async fn aborted(&self) {
        loop {
            if self.lock().aborted {
                return;
            }
            self.wake.notified().await;
        }
    }
}

/// The writer task: drains `outlet` into `sink` until it is closed (then
/// closes the sink) or aborted, or the sink fails. Whatever is queued goes
/// out in one flush: under load a burst of states costs one write, not one
/// each.
pub async fn drain<S, T>(outlet: std::sync::Arc<Outlet<T>>, mut sink: S)
where
    S: Sink<T> + Unpin,
{
    while let Some(first) = outlet.next().await {
        let batch = async {
            sink.feed(first).await?;
            while let Some(item) = outlet.try_pop() {
                sink.feed(item).await?;
            }
            sink.flush().await
        };
        tokio::select! {
            sent = batch => if sent.is_err() { return },
            () = outlet.aborted() => return,
        }
    }
    if !outlet.lock().aborted {
        let _ = sink.close().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> OutboxLimits {
        OutboxLimits {
            max_control: 3,
            max_voice: 2,
            max_behind: Duration::from_secs(5),
        }
    }

    fn drain_all(o: &mut Outbox<&'static str>) -> Vec<&'static str> {
        std::iter::from_fn(|| o.pop()).collect()
    }

    #[test]
    fn newer_states_replace_older_ones_in_place() {
        let now = Instant::now();
        let mut o = Outbox::new(limits());
        o.push(Kind::Latest(Key::Avatar(1)), "a1", now).unwrap();
        o.push(Kind::Control, "joined", now).unwrap();
        o.push(Kind::Latest(Key::Avatar(2)), "b1", now).unwrap();
        o.push(Kind::Latest(Key::Avatar(1)), "a2", now).unwrap();
        o.push(Kind::Latest(Key::Avatar(1)), "a3", now).unwrap();
        assert_eq!(o.len(), 3);
        assert_eq!(o.stats().replaced, 2);
        assert_eq!(o.pop(), Some("a3"));
        // Once sent, a key's next message queues anew, at the back.
        o.push(Kind::Latest(Key::Avatar(1)), "a4", now).unwrap();
        assert_eq!(drain_all(&mut o), ["joined", "b1", "a4"]);
    }

    #[test]
    fn an_older_state_from_another_thread_does_not_replace_a_newer_one() {
        let now = Instant::now();
        let mut o = Outbox::new(limits());
        let a = Kind::Latest(Key::Avatar(1));
        // The sender's session queued state 200; the zone's state 100 of
        // the same avatar comes after it: dropped, 200 keeps its place.
        o.push_ordered(a, 200, "a200", now).unwrap();
        o.push_ordered(Kind::Control, 0, "joined", now).unwrap();
        o.push_ordered(a, 100, "a100", now).unwrap();
        assert_eq!(o.len(), 2);
        o.push_ordered(a, 300, "a300", now).unwrap();
        assert_eq!(drain_all(&mut o), ["a300", "joined"]);
        // Once sent, the order starts afresh: a client whose clock went
        // back (a new pilot) is not shut out.
        o.push_ordered(a, 5, "a5", now).unwrap();
        assert_eq!(drain_all(&mut o), ["a5"]);
    }

    #[test]
    fn voice_beyond_the_bound_is_dropped_and_room_comes_back() {
        let now = Instant::now();
        let mut o = Outbox::new(limits());
        for v in ["v1", "v2", "v3", "v4"] {
            o.push(Kind::Voice, v, now).unwrap();
        }
        assert_eq!(o.stats().voice_dropped, 2);
        assert_eq!(o.pop(), Some("v1"));
        o.push(Kind::Voice, "v5", now).unwrap();
        assert_eq!(drain_all(&mut o), ["v2", "v5"]);
    }

    #[test]
    fn control_messages_are_kept_up_to_the_bound_then_the_member_is_behind() {
        let now = Instant::now();
        let mut o = Outbox::new(limits());
        for c in ["c1", "c2", "c3"] {
            o.push(Kind::Control, c, now).unwrap();
        }
        // States and voice still fit; one more control message does not.
        o.push(Kind::Latest(Key::Poses), "p", now).unwrap();
        assert_eq!(
            o.push(Kind::Control, "c4", now),
            Err(Behind::TooManyWaiting { waiting: 3 })
        );
        assert_eq!(drain_all(&mut o), ["c1", "c2", "c3", "p"]);
        o.push(Kind::Control, "c5", now).unwrap();
        assert_eq!(o.pop(), Some("c5"));
    }

    #[test]
    fn a_queue_whose_oldest_message_is_too_old_is_stalled() {
        let t0 = Instant::now();
        let mut o = Outbox::new(limits());
        o.push(Kind::Latest(Key::Avatar(1)), "a1", t0).unwrap();
        // Replacing keeps the slot's age: a stream of fresh states into a
        // socket that takes nothing still shows as a stall.
        o.push(
            Kind::Latest(Key::Avatar(1)),
            "a2",
            t0 + Duration::from_secs(4),
        )
        .unwrap();
        let e = o
            .push(Kind::Voice, "v", t0 + Duration::from_secs(6))
            .unwrap_err();
        assert!(matches!(e, Behind::Stalled { secs } if (secs - 6.0).abs() < 0.01));
        assert!(e.to_string().contains("fell behind"), "{e}");
        assert_eq!(drain_all(&mut o), ["a2"]);
        o.push(Kind::Voice, "v", t0 + Duration::from_secs(60))
            .unwrap();
    }

    #[tokio::test]
    async fn a_member_found_behind_is_reported_once_and_still_gets_its_goodbye() {
        let outlet = std::sync::Arc::new(Outlet::new(limits()));
        for c in ["c1", "c2", "c3"] {
            outlet.push(Kind::Control, c).unwrap();
        }
        // The zone's push finds it behind; the session's next one, and the
        // zone's after it, are dropped without a second report.
        assert_eq!(
            outlet.push(Kind::Control, "c4"),
            Err(Behind::TooManyWaiting { waiting: 3 })
        );
        outlet.push(Kind::Control, "c5").unwrap();
        outlet.push(Kind::Latest(Key::Avatar(1)), "a1").unwrap();
        // The session, told, drops what waits and says why.
        outlet.close(["why", "close"], false);
        let got = std::sync::Arc::new(Mutex::new(Vec::new()));
        let into = got.clone();
        let sink = futures_util::sink::unfold((), move |(), item: &'static str| {
            into.lock().unwrap().push(item);
            async { Ok::<_, ()>(()) }
        });
        drain(outlet, Box::pin(sink)).await;
        assert_eq!(*got.lock().unwrap(), ["why", "close"]);
    }

    #[test]
    fn pushed_together_as_pushed_apart() {
        let (apart, together) = (Outlet::new(limits()), Outlet::new(limits()));
        let items = [
            (Kind::Latest(Key::Avatar(1)), "a1"),
            (Kind::Control, "c1"),
            (Kind::Latest(Key::Avatar(1)), "a2"),
            (Kind::Voice, "v1"),
            (Kind::Control, "c2"),
            (Kind::Control, "c3"),
            (Kind::Control, "c4"),
            (Kind::Control, "c5"),
        ];
        let mut first_err = None;
        for (k, i) in items {
            if let Err(e) = apart.push(k, i) {
                first_err.get_or_insert(e);
            }
        }
        // The fourth control message finds the member behind; what follows
        // is dropped, and the error is told once.
        assert_eq!(
            together.push_all(items),
            Err(Behind::TooManyWaiting { waiting: 3 })
        );
        assert_eq!(first_err, Some(Behind::TooManyWaiting { waiting: 3 }));
        assert_eq!(together.push_all(items), Ok(()));
        let drained =
            |o: &Outlet<&'static str>| std::iter::from_fn(|| o.try_pop()).collect::<Vec<_>>();
        assert_eq!(drained(&apart), ["a2", "c1", "v1", "c2", "c3"]);
        assert_eq!(drained(&together), ["a2", "c1", "v1", "c2", "c3"]);
        assert_eq!(together.stats().replaced, 1);
    }

    #[tokio::test]
    async fn the_writer_drains_in_order_and_closes_after_the_goodbye() {
        let outlet = std::sync::Arc::new(Outlet::new(limits()));
        let got = std::sync::Arc::new(Mutex::new(Vec::new()));
        let into = got.clone();
        let sink = futures_util::sink::unfold((), move |(), item: &'static str| {
            into.lock().unwrap().push(item);
            async { Ok::<_, ()>(()) }
        });
        let writer = tokio::spawn(drain(outlet.clone(), Box::pin(sink)));
        outlet.push(Kind::Control, "hello").unwrap();
        outlet.push(Kind::Latest(Key::Echo), "echo").unwrap();
        outlet.close(["bye"], true);
        outlet.push(Kind::Control, "after").unwrap();
        writer.await.unwrap();
        assert_eq!(*got.lock().unwrap(), ["hello", "echo", "bye"]);
    }

    #[tokio::test]
    async fn deferred_messages_wait_for_a_woken_write_and_keep_their_place() {
        let outlet = std::sync::Arc::new(Outlet::new(limits()));
        // Each write the sink is given is one batch: what one wake drained.
        let writes = std::sync::Arc::new(Mutex::new(vec![Vec::new()]));
        let into = writes.clone();
        let sink = futures_util::sink::unfold((), move |(), item: &'static str| {
            into.lock().unwrap().last_mut().unwrap().push(item);
            async { Ok::<_, ()>(()) }
        });
        let into = writes.clone();
        let sink = Box::pin(FlushMarks {
            inner: Box::pin(sink),
            writes: into,
        });
        let writer = tokio::spawn(drain(outlet.clone(), sink));
        let far = |s| (Kind::Latest(Key::Avatar(9)), 0, s);
        outlet.push_all_deferred([far("far1")]).unwrap();
        tokio::time::sleep(Duration::from_millis(30)).await;
        assert_eq!(
            writes.lock().unwrap().concat(),
            Vec::<&str>::new(),
            "nothing woke the writer"
        );
        // A voice frame takes the deferred state with it, in one write, in
        // the order they were queued.
        outlet.push(Kind::Voice, "voice").unwrap();
        tokio::time::sleep(Duration::from_millis(30)).await;
        assert_eq!(*writes.lock().unwrap(), [vec!["far1", "voice"], vec![]]);
        // Called for once they have waited long enough, deferred states
        // go out on their own.
        outlet.push_all_deferred([far("far2")]).unwrap();
        assert!(
            outlet.wake_deferred(Duration::from_secs(60)),
            "still waiting"
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
        assert_eq!(writes.lock().unwrap().concat(), ["far1", "voice"]);
        assert!(!outlet.wake_deferred(Duration::from_millis(20)));
        tokio::time::sleep(Duration::from_millis(30)).await;
        assert_eq!(writes.lock().unwrap().concat(), ["far1", "voice", "far2"]);
        assert!(!outlet.wake_deferred(Duration::ZERO), "nothing waits");
        // A close writes what was deferred before the goodbye.
        outlet.push_all_deferred([far("far3")]).unwrap();
        outlet.close(["bye"], true);
        writer.await.unwrap();
        assert_eq!(
            writes.lock().unwrap().concat(),
            ["far1", "voice", "far2", "far3", "bye"]
        );
    }

    /// A sink that starts a new write at each flush.
    struct FlushMarks<S> {
        inner: std::pin::Pin<Box<S>>,
        writes: std::sync::Arc<Mutex<Vec<Vec<&'static str>>>>,
    }

    impl<S: Sink<&'static str, Error = ()>> Sink<&'static str> for FlushMarks<S> {
        type Error = ();
        fn poll_ready(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
        ) -> std::task::Poll<Result<(), ()>> {
            self.inner.as_mut().poll_ready(cx)
        }
        fn start_send(mut self: std::pin::Pin<&mut Self>, item: &'static str) -> Result<(), ()> {
            self.inner.as_mut().start_send(item)
        }
        fn poll_flush(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
        ) -> std::task::Poll<Result<(), ()>> {
            let r = self.inner.as_mut().poll_flush(cx);
            if r.is_ready() {
                self.writes.lock().unwrap().push(Vec::new());
            }
            r
        }
        fn poll_close(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
        ) -> std::task::Poll<Result<(), ()>> {
            self.inner.as_mut().poll_close(cx)
        }
    }

    #[tokio::test]
    async fn an_abort_ends_a_writer_stuck_on_a_full_socket() {
        let outlet = std::sync::Arc::new(Outlet::new(limits()));
        // A sink that never takes anything: a peer that stopped reading.
        let stuck = futures_util::sink::unfold((), |(), _item: &'static str| async {
            std::future::pending::<Result<(), ()>>().await
        });
        let writer = tokio::spawn(drain(outlet.clone(), Box::pin(stuck)));
        outlet.push(Kind::Control, "never delivered").unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert!(!writer.is_finished());
        outlet.abort();
        tokio::time::timeout(Duration::from_secs(2), writer)
            .await
            .expect("the writer ends")
            .unwrap();
    }
}
