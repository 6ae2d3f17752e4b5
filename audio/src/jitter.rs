//! A jitter buffer for one incoming voice stream.
//!
//! Packets arrive out of order, twice, late or never; the decoder wants one
//! frame every tick. The buffer holds packets by their (wrapping) sequence
//! number and hands out, per tick, what the decoder should do: decode the
//! packet, rebuild it from the FEC in the next packet, conceal, or stay
//! quiet.
//!
//! Its depth (how many frames it holds when a frame is played) follows
//! the interarrival jitter it measures (RFC 3550 §6.4.1): a new stream's
//! first three packets show it, and playout starts at the depth it calls
//! for, one frame on a steady link, so that each packet plays at the
//! first tick after it arrives and a steady link costs no more than the
//! wait for that tick. It grows only on jitter it has seen: a packet
//! missing at its turn while nothing after it has come is waited for (one
//! frame concealed, NetEq's "expand"), which delays everything after it
//! by a frame; if at the next tick it is still missing and so is the one
//! after it, it was lost, not late: the wait's concealment stands for it
//! and the buffer moves on, so that the FEC of a later packet can rebuild
//! the frame after (a burst of two losses is then one frame concealed, not
//! two in a row). It shrinks when for a whole window (a second) every frame
//! played had the next one already waiting, i.e. every packet came at
//! least a frame before it was needed, and never below the depth the
//! jitter calls for.

use std::collections::BTreeMap;

/// A wrapping 16-bit sequence number.
pub type Seq = u16;

/// True when `a` comes after `b`, across the wrap (naia's
/// `wrapping_number.rs`: half the range ahead counts as after).
#[must_use]
pub fn seq_after(a: Seq, b: Seq) -> bool {
    a != b && a.wrapping_sub(b) < 0x8000
}

/// `a - b` as a signed distance, across the wrap.
#[must_use]
pub fn seq_diff(a: Seq, b: Seq) -> i32 {
    i32::from(a.wrapping_sub(b) as i16)
}

/// What the decoder should do this tick.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Playout {
    /// Decode this packet.
    Packet(Vec<u8>),
    /// The packet is missing but the next one is here: decode its FEC.
    Fec(Vec<u8>),
    /// The packet is missing: conceal.
    Conceal,
    /// Nothing to play (not started, or the talker stopped).
    Idle,
}

/// Depth limits and behaviour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JitterConfig {
    /// Frame duration, microseconds.
    pub frame_us: u64,
    /// Fewest frames held while playing.
    pub min_depth: usize,
    /// Packets a new stream's first start waits for, to measure its
    /// jitter before choosing a depth; it then starts at the depth the
    /// jitter calls for, dropping the older packets held beyond it (with
    /// 1, no probe: it starts at the oldest packet held).
    pub probe: usize,
    /// Most frames held (latency cap).
    pub max_depth: usize,
    /// Most packets held at all; further ones are refused.
    pub capacity: usize,
    /// Concealed frames in a row after which the talker counts as stopped.
    pub max_conceal: u32,
    /// Frames played over which the buffer must always have held a frame
    /// more than the jitter calls for before it drops one to shrink (50:
    /// one second).
    pub window: u32,
}

impl Default for JitterConfig {
    fn default() -> Self {
        Self {
            frame_us: 20_000,
            min_depth: 1,
            probe: 3,
            max_depth: 8,
            capacity: 64,
            max_conceal: 5,
            window: 50,
        }
    }
}

/// Counters for the join report and the host's logs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JitterStats {
    pub received: u64,
    pub played: u64,
    pub fec: u64,
    pub concealed: u64,
    pub late: u64,
    pub duplicates: u64,
    /// Dropped to shrink the buffer back towards its target depth, or at
    /// a start to begin at that depth.
    pub skipped: u64,
    /// Longest run of concealed frames while playing.
    pub longest_conceal_run: u32,
}

#[derive(Debug)]
pub struct JitterBuffer {
    cfg: JitterConfig,
    /// Packets by unwrapped sequence, with their arrival times.
    packets: BTreeMap<i64, (Vec<u8>, u64)>,
    /// Arrival time of the packet last handed out for decoding.
    last_arrival_us: Option<u64>,
    /// Unwrapped sequence of the next frame to play, once playing.
    next: Option<i64>,
    /// Last unwrapped sequence seen, to unwrap the next one.
    last_seq: Option<i64>,
    /// Interarrival jitter estimate, microseconds (RFC 3550 J).
    jitter_us: f64,
    /// Previous (arrival − send time) transit, microseconds.
    last_transit: Option<i64>,
    /// Transit differences the estimate has taken (up to 16).
    jitter_samples: u32,
    conceal_run: u32,
    /// The last pop concealed the frame it played without moving on
    /// (waiting for a packet that may still come).
    waited: bool,
    /// Frames held at the last pop, the one played included.
    depth: usize,
    /// Fewest frames held at a pop in the current window, and how many
    /// pops the window has seen.
    window_min: usize,
    window_pops: u32,
    stats: JitterStats,
}

impl JitterBuffer {
    #[must_use]
    pub fn new(cfg: JitterConfig) -> Self {
        Self {
            cfg,
            packets: BTreeMap::new(),
            last_arrival_us: None,
            next: None,
            last_seq: None,
            jitter_us: 0.0,
            last_transit: None,
            jitter_samples: 0,
            conceal_run: 0,
            waited: false,
            depth: 0,
            window_min: usize::MAX,
            window_pops: 0,
            stats: JitterStats::default(),
        }
    }

    #[must_use]
    pub fn stats(&self) -> JitterStats {
        self.stats
    }

    /// Packets held right now.
    #[must_use]
    pub fn held(&self) -> usize {
        self.packets.len()
    }

    /// Frames the buffer held when it last played one, the one played
    /// included (1: each packet plays at the first tick after it came;
    /// each frame more adds a frame of latency). 0 while idle.
    #[must_use]
    pub fn depth(&self) -> usize {
        if self.playing() { self.depth } else { 0 }
    }

    /// Measured interarrival jitter, milliseconds.
    #[must_use]
    pub fn jitter_ms(&self) -> f64 {
        self.jitter_us / 1000.0
    }

    /// The fewest frames the measured jitter calls for: one, plus a frame
    /// for every frame's length (or part of one) by which a spread of
    /// three mean deviations exceeds a quarter frame. Below that (J under
    /// 1.7 ms at 20 ms frames: timer and scheduling noise) one frame; the
    /// rare packet that lands just after its tick then grows that stream's
    /// buffer by a frame (waited for, below). The buffer starts at this
    /// depth and never shrinks below it; deeper, under real jitter, it
    /// tells a lost packet from a late one by what has come after it.
    #[must_use]
    pub fn target_depth(&self) -> usize {
        let frame = self.cfg.frame_us as f64;
        let beyond = (3.0 * self.jitter_us - frame / 4.0).max(0.0);
        let frames = (beyond / frame).ceil() as usize + 1;
        frames.clamp(self.cfg.min_depth, self.cfg.max_depth)
    }

    /// The depth the buffer starts at and shrinks no further than: the
    /// target, and under real jitter (more than one frame called for) a
    /// frame more, since telling a lost packet from a late one, and
    /// finding FEC, needs later packets in hand.
    fn keep(&self) -> usize {
        let target = self.target_depth();
        if target > 1 { target + 1 } else { target }
    }

    /// When the packet the last [`JitterBuffer::pop`] returned arrived, and
    /// forgets it (for the host's arrival-to-departure latency).
    pub fn take_last_arrival(&mut self) -> Option<u64> {
        self.last_arrival_us.take()
    }

    /// True while frames are being played out.
    #[must_use]
    pub fn playing(&self) -> bool {
        self.next.is_some()
    }

    /// True once the stream's jitter is known (its estimate has taken its
    /// first sixteen packets) and calls for one frame: a steady stream,
    /// whose packets each play at the first tick after they come.
    #[must_use]
    pub fn steady(&self) -> bool {
        self.jitter_samples >= 16 && self.target_depth() == 1
    }

    /// True when the frame the next [`JitterBuffer::pop`] plays has come
    /// (the stream is playing and holds it): a mixer need not wait for
    /// this stream before its tick.
    #[must_use]
    pub fn next_ready(&self) -> bool {
        self.next.is_some_and(|n| self.packets.contains_key(&n))
    }

    fn unwrap_seq(&mut self, seq: Seq) -> i64 {
        let u = match self.last_seq {
            None => i64::from(seq),
            Some(last) => last + i64::from(seq_diff(seq, last as u16)),
        };
        if self.last_seq.is_none_or(|l| u > l) {
            self.last_seq = Some(u);
        }
        u
    }

    /// Takes a packet: `seq` its sequence number, `media_us` its media time
    /// (the sender's timestamp, microseconds) and `arrival_us` when it came
    /// (receiver's clock). Returns false when it was dropped (late,
    /// duplicate, or the buffer is full).
    pub fn push(&mut self, seq: Seq, media_us: u64, arrival_us: u64, packet: Vec<u8>) -> bool {
        let u = self.unwrap_seq(seq);
        let transit = arrival_us as i64 - media_us as i64;
        if let Some(prev) = self.last_transit {
            // RFC 3550's gain of 1/16, but a plain mean over the first
            // sixteen, so that the probe's few packets already tell.
            let d = (transit - prev).unsigned_abs() as f64;
            self.jitter_samples = (self.jitter_samples + 1).min(16);
            self.jitter_us += (d - self.jitter_us) / f64::from(self.jitter_samples);
        }
        self.last_transit = Some(transit);
        if self.next.is_some_and(|n| u < n) {
            self.stats.late += 1;
            return false;
        }
        if self.packets.contains_key(&u) {
            self.stats.duplicates += 1;
            return false;
        }
        if self.packets.len() >= self.cfg.capacity {
            // A stream far ahead of playout: the sender restarted or the
            // link stalled. Start over from what comes now.
            self.packets.clear();
            self.next = None;
        }
        self.stats.received += 1;
        self.packets.insert(u, (packet, arrival_us));
        true
    }

    /// Frames from `next` to the newest packet held (gaps included).
    fn span(&self, next: i64) -> usize {
        self.packets
            .keys()
            .next_back()
            .map_or(0, |&last| (last - next + 1).max(0) as usize)
    }

    /// Starts playing when enough has come: on a new stream once the
    /// probe's packets have shown its jitter, after a pause (the jitter
    /// known) as soon as the jitter allows. Either way it begins at the
    /// depth the jitter calls for, the older packets dropped.
    fn start(&mut self) -> bool {
        let probed = self.jitter_samples as usize + 1 >= self.cfg.probe;
        let target = self.target_depth();
        if !probed || self.packets.len() < target {
            return false;
        }
        let oldest = *self.packets.keys().next().expect("non-empty");
        let newest = *self.packets.keys().next_back().expect("non-empty");
        let first = if self.cfg.probe > 1 {
            (newest + 1 - self.keep() as i64).max(oldest)
        } else {
            oldest
        };
        let before = self.packets.len();
        self.packets.retain(|&u, _| u >= first);
        self.stats.skipped += (before - self.packets.len()) as u64;
        self.next = Some(first);
        self.conceal_run = 0;
        self.window_min = usize::MAX;
        self.window_pops = 0;
        true
    }

    /// What to play for the next frame.
    pub fn pop(&mut self) -> Playout {
        if self.next.is_none() && !self.start() {
            return Playout::Idle;
        }
        let mut next = self.next.expect("playing");
        let mut span = self.span(next);
        if span > self.cfg.max_depth {
            // Far behind (the link stalled and burst, or the receiver
            // could not keep time): catch up to the depth it keeps,
            // dropping the oldest frames.
            let first = next + (span - self.keep()) as i64;
            self.packets.retain(|&u, _| u >= first);
            self.stats.skipped += (first - next) as u64;
            next = first;
            self.next = Some(next);
            span = self.span(next);
        }
        self.depth = span;
        if self.shrink_due(span) {
            // Play a frame early: drop this one (or, in a gap, skip the
            // frame that would have been concealed).
            self.packets.remove(&next);
            self.stats.skipped += 1;
            next += 1;
            self.next = Some(next);
            self.depth = span - 1;
        }
        if std::mem::take(&mut self.waited)
            && !self.packets.contains_key(&next)
            && !self.packets.contains_key(&(next + 1))
        {
            // The frame waited for last tick is still missing, and so is
            // the one after it: count it lost (its concealment has
            // played) and go on to the next one, which FEC may rebuild,
            // rather than conceal twice in a row.
            next += 1;
            self.next = Some(next);
        }
        if let Some((p, at)) = self.packets.remove(&next) {
            self.next = Some(next + 1);
            self.conceal_run = 0;
            self.stats.played += 1;
            self.last_arrival_us = Some(at);
            return Playout::Packet(p);
        }
        if self.packets.is_empty() && self.conceal_run >= self.cfg.max_conceal {
            // The talker stopped (or the link is gone): go quiet and
            // buffer afresh when packets come again.
            self.next = None;
            return Playout::Idle;
        }
        if let Some((p, _)) = self.packets.get(&(next + 1)) {
            self.next = Some(next + 1);
            self.conceal_run = 0;
            self.stats.fec += 1;
            return Playout::Fec(p.clone());
        }
        // Missing, and no FEC at hand. While nothing later than the next
        // frame has come within the jitter's reach, the packet may still be
        // on its way: conceal without moving on (the buffer grows by a
        // frame, NetEq's "expand"). Otherwise count it lost and move on.
        if span >= self.target_depth() {
            self.next = Some(next + 1);
        } else {
            self.waited = true;
        }
        self.count_conceal();
        Playout::Conceal
    }

    /// Whether to drop a frame now: for a whole window every frame played
    /// had the one after it waiting (every packet came at least a frame
    /// before its turn), and one frame fewer still holds what the buffer
    /// keeps.
    fn shrink_due(&mut self, span: usize) -> bool {
        self.window_min = self.window_min.min(span);
        self.window_pops += 1;
        if self.window_pops < self.cfg.window {
            return false;
        }
        let fewest = self.window_min;
        self.window_min = usize::MAX;
        self.window_pops = 0;
        fewest > self.keep()
    }

    fn count_conceal(&mut self) {
        self.conceal_run += 1;
        self.stats.concealed += 1;
        self.stats.longest_conceal_run = self.stats.longest_conceal_run.max(self.conceal_run);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pkt(n: u8) -> Vec<u8> {
        vec![n]
    }

    /// Starts playing at the first packet, so the tests read simply.
    fn buf() -> JitterBuffer {
        JitterBuffer::new(JitterConfig {
            probe: 1,
            ..JitterConfig::default()
        })
    }

    #[test]
    fn a_new_stream_probes_its_jitter_then_starts_at_one_frame() {
        let mut b = JitterBuffer::new(JitterConfig::default());
        b.push(0, 0, 0, pkt(0));
        assert_eq!(b.pop(), Playout::Idle);
        b.push(1, 20_000, 20_000, pkt(1));
        assert_eq!(b.pop(), Playout::Idle);
        b.push(2, 40_000, 40_000, pkt(2));
        // No jitter: it starts at the newest packet, one frame deep.
        assert_eq!(b.pop(), Playout::Packet(pkt(2)));
        assert_eq!((b.depth(), b.stats().skipped), (1, 2));
        // Packet 3 is late, not lost: conceal once without skipping it.
        assert_eq!(b.pop(), Playout::Conceal);
        b.push(3, 60_000, 90_000, pkt(3));
        assert_eq!(b.pop(), Playout::Packet(pkt(3)));
        assert_eq!(b.stats().late, 0);
    }

    #[test]
    fn a_jittery_stream_starts_deeper() {
        let mut b = JitterBuffer::new(JitterConfig::default());
        for (i, at) in [0u64, 35_000, 40_000, 75_000].into_iter().enumerate() {
            b.push(i as Seq, i as u64 * 20_000, at, pkt(i as u8));
        }
        assert!(b.target_depth() >= 3, "{} ms", b.jitter_ms());
        // Three frames for the jitter and one of margin: all four held.
        assert_eq!(b.target_depth(), 3);
        assert_eq!(b.pop(), Playout::Packet(pkt(0)));
        assert_eq!(b.depth(), 4);
    }

    /// What one tick of the simulated host did, and the depth after it.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Did {
        Idle,
        Packet,
        Fec,
        Conceal,
    }

    /// A talker sends frame `i` at `i` × 20 ms; it arrives at
    /// `arrival(i)` (µs, `None`: lost). The host pops on its own 20 ms
    /// grid, `phase_us` after the talker's. Returns per tick what was
    /// played and the depth then.
    fn simulate(
        b: &mut JitterBuffer,
        frames: u64,
        phase_us: u64,
        arrival: impl Fn(u64) -> Option<u64>,
    ) -> Vec<(Did, usize)> {
        let mut wire: Vec<(u64, u64)> = (0..frames)
            .filter_map(|i| arrival(i).map(|a| (a, i)))
            .collect();
        wire.sort_unstable();
        let mut wire = wire.into_iter().peekable();
        let mut out = Vec::new();
        for tick in 0.. {
            if wire.peek().is_none() && b.held() == 0 {
                break;
            }
            let now = tick * 20_000 + phase_us;
            while let Some((at, i)) = wire.next_if(|w| w.0 <= now) {
                b.push(i as Seq, i * 20_000, at, pkt(i as u8));
            }
            let did = match b.pop() {
                Playout::Idle => Did::Idle,
                Playout::Packet(_) => Did::Packet,
                Playout::Fec(_) => Did::Fec,
                Playout::Conceal => Did::Conceal,
            };
            out.push((did, b.depth()));
        }
        out
    }

    #[test]
    fn a_steady_stream_plays_at_one_frame_of_depth_whatever_its_phase() {
        // The packet comes anywhere from 0.5 to 19.5 ms before the host's
        // tick, with a little scheduling noise (±0.2 ms).
        for phase in 0..20u64 {
            let mut b = JitterBuffer::new(JitterConfig::default());
            let lead = phase * 1_000 + 500;
            let played = simulate(&mut b, 500, 20_000 - lead, |i| {
                Some(i * 20_000 + (i * 7_919 % 400))
            });
            let playing: Vec<_> = played.iter().filter(|d| d.0 != Did::Idle).collect();
            assert!(
                playing[..480].iter().all(|d| **d == (Did::Packet, 1)),
                "phase {phase}: {:?}",
                playing.iter().find(|d| ***d != (Did::Packet, 1))
            );
            // It started once the probe's three packets had come.
            assert_eq!(played[2].0, Did::Packet, "phase {phase}");
            assert_eq!(b.stats().concealed, 0);
            assert_eq!(b.target_depth(), 1);
        }
    }

    #[test]
    fn the_depth_grows_under_injected_jitter_and_holds_it_without_gaps() {
        // 0–30 ms of extra delay, uniform: the buffer must grow to ride it.
        let mut b = JitterBuffer::new(JitterConfig::default());
        let played = simulate(&mut b, 1000, 5_000, |i| {
            Some(i * 20_000 + 1_000 + (i * 7_919 % 31) * 1_000)
        });
        let settled = &played[100..1000];
        let mean_depth = settled.iter().map(|d| d.1).sum::<usize>() as f64 / settled.len() as f64;
        let s = b.stats();
        let conceal_late = settled.iter().filter(|d| d.0 == Did::Conceal).count();
        println!(
            "30 ms jitter: mean depth {mean_depth:.2}, {s:?}, target {}",
            b.target_depth()
        );
        // At one frame it would conceal a third of the frames; it grew,
        // and no further than the jitter calls for, a frame of margin and
        // the newest packet's lead.
        assert!(mean_depth >= 1.5, "depth {mean_depth}");
        let deepest = settled.iter().map(|d| d.1).max().unwrap_or(0);
        assert!(deepest <= b.target_depth() + 2, "depth up to {deepest}");
        assert!(s.longest_conceal_run <= 1, "{s:?}");
        // Settled, it conceals under 1% of frames.
        assert!(
            conceal_late <= 9,
            "{conceal_late} concealed after settling; {s:?}"
        );
    }

    #[test]
    fn one_late_packet_grows_the_depth_and_it_shrinks_back() {
        let mut b = JitterBuffer::new(JitterConfig::default());
        // Frame 100 comes 25 ms late; everything else 5 ms before its tick.
        let played = simulate(&mut b, 400, 5_000, |i| {
            Some(i * 20_000 + if i == 100 { 25_000 } else { 0 })
        });
        assert_eq!(played[90], (Did::Packet, 1));
        // Waited for it (one frame concealed), then played it a frame late.
        let after: Vec<usize> = played[110..140].iter().map(|d| d.1).collect();
        assert!(after.iter().all(|&d| d == 2), "{after:?}");
        // Within two shrink windows it is back at one frame.
        assert!(played[210..400].iter().all(|d| *d == (Did::Packet, 1)));
        // Skipped: the probe's two older packets at the start, and one to
        // shrink back.
        let s = b.stats();
        assert_eq!(
            (s.concealed, s.skipped, s.longest_conceal_run),
            (1, 3, 1),
            "{s:?}"
        );
    }

    #[test]
    fn sequence_compare_wraps() {
        assert!(seq_after(1, 0));
        assert!(seq_after(0, 65535));
        assert!(!seq_after(65535, 0));
        assert!(!seq_after(5, 5));
        assert_eq!(seq_diff(2, 65534), 4);
        assert_eq!(seq_diff(65534, 2), -4);
    }

    #[test]
    fn reorders_and_drops_duplicates_and_late() {
        let mut b = buf();
        assert!(b.push(1, 20_000, 20_000, pkt(1)));
        assert!(b.push(0, 0, 21_000, pkt(0)));
        assert!(!b.push(1, 20_000, 22_000, pkt(1)));
        assert_eq!(b.stats().duplicates, 1);
        // Packets 20 ms apart that swap places: the buffer waits for the
        // depth that jitter calls for, then plays them in order.
        assert_eq!(b.pop(), Playout::Idle);
        b.push(2, 40_000, 40_000, pkt(2));
        b.push(3, 60_000, 60_000, pkt(3));
        for i in 0..4 {
            assert_eq!(b.pop(), Playout::Packet(pkt(i)));
        }
        assert!(!b.push(0, 0, 90_000, pkt(0)));
        assert_eq!(b.stats().late, 1);
    }

    #[test]
    fn a_gap_uses_fec_from_the_next_packet_else_conceals() {
        let mut b = buf();
        for s in [0u16, 2, 5] {
            b.push(
                s,
                u64::from(s) * 20_000,
                u64::from(s) * 20_000,
                pkt(s as u8),
            );
        }
        assert_eq!(b.pop(), Playout::Packet(pkt(0)));
        assert_eq!(b.pop(), Playout::Fec(pkt(2)));
        assert_eq!(b.pop(), Playout::Packet(pkt(2)));
        assert_eq!(b.pop(), Playout::Conceal);
        assert_eq!(b.pop(), Playout::Fec(pkt(5)));
        assert_eq!(b.pop(), Playout::Packet(pkt(5)));
        let s = b.stats();
        assert_eq!((s.fec, s.concealed, s.longest_conceal_run), (2, 1, 1));
    }

    #[test]
    fn plays_across_the_sequence_wrap() {
        let mut b = buf();
        let mut seq: Seq = 65533;
        let mut played = Vec::new();
        for i in 0..6u64 {
            b.push(seq, i * 20_000, i * 20_000, pkt(i as u8));
            seq = seq.wrapping_add(1);
            if let Playout::Packet(p) = b.pop() {
                played.push(p[0]);
            }
        }
        assert_eq!(played, [0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn a_stopped_talker_goes_idle_then_restarts() {
        let mut b = buf();
        b.push(10, 0, 0, pkt(0));
        assert_eq!(b.pop(), Playout::Packet(pkt(0)));
        for _ in 0..5 {
            assert_eq!(b.pop(), Playout::Conceal);
        }
        assert_eq!(b.pop(), Playout::Idle);
        assert!(!b.playing());
        b.push(40, 600_000, 600_000, pkt(9));
        assert_eq!(b.pop(), Playout::Packet(pkt(9)));
    }

    #[test]
    fn depth_follows_the_jitter() {
        let mut steady = buf();
        let mut jittery = buf();
        for i in 0..200u64 {
            let t = i * 20_000;
            steady.push(i as u16, t, t + 5_000, pkt(0));
            let wobble = (i * 7919 % 31) * 1_000; // 0–30 ms
            jittery.push(i as u16, t, t + wobble, pkt(0));
        }
        assert_eq!(steady.target_depth(), 1);
        assert!(
            (3..=5).contains(&jittery.target_depth()),
            "depth {} for {:.1} ms jitter",
            jittery.target_depth(),
            jittery.jitter_ms()
        );
    }

    #[test]
    fn a_burst_after_a_stall_is_cut_back_to_the_depth_it_keeps() {
        let mut b = JitterBuffer::new(JitterConfig::default());
        for i in 0..3u16 {
            b.push(
                i,
                u64::from(i) * 20_000,
                u64::from(i) * 20_000,
                pkt(i as u8),
            );
        }
        assert_eq!(b.pop(), Playout::Packet(pkt(2)));
        // A stall: 20 frames arrive at once.
        for i in 3..23u16 {
            b.push(i, u64::from(i) * 20_000, 460_000, pkt(i as u8));
        }
        let p = b.pop();
        assert!(
            b.depth() <= JitterConfig::default().max_depth,
            "{}",
            b.depth()
        );
        assert_eq!(p, Playout::Packet(pkt(23 - b.depth() as u8)));
    }

    #[test]
    fn a_flood_is_bounded() {
        let mut b = buf();
        for i in 0..1000u16 {
            b.push(i.wrapping_mul(97), 0, 0, vec![0; 10]);
        }
        assert!(b.depth() <= JitterConfig::default().capacity);
    }

    #[test]
    fn a_frame_waited_for_and_still_missing_counts_as_lost_so_fec_rebuilds_the_next() {
        let mut b = buf();
        for i in 0..3u16 {
            b.push(
                i,
                u64::from(i) * 20_000,
                u64::from(i) * 20_000,
                pkt(i as u8),
            );
        }
        for i in 0..3 {
            assert_eq!(b.pop(), Playout::Packet(pkt(i)));
        }
        // 3 and 4 are lost. Nothing held at 3's turn: it may be late, so
        // the buffer waits (conceals, growing a frame).
        assert_eq!(b.pop(), Playout::Conceal);
        // 5 comes: 3 is still missing and so is 4. The wait's concealment
        // stands for 3, and 5's FEC rebuilds 4: one frame concealed, not
        // two in a row.
        b.push(5, 100_000, 100_000, pkt(5));
        assert_eq!(b.pop(), Playout::Fec(pkt(5)));
        assert_eq!(b.pop(), Playout::Packet(pkt(5)));
        let s = b.stats();
        assert_eq!(
            (s.concealed, s.fec, s.longest_conceal_run),
            (1, 1, 1),
            "{s:?}"
        );
    }

    /// Longest loss burst among the first `frames` of `link`, and every
    /// frame's fate (µs of extra delay, `None`: lost).
    fn link_fates(link: crate::link::LinkConfig, frames: usize) -> (u32, Vec<Option<u64>>) {
        let mut c = crate::link::Conditioner::new(link);
        let fates: Vec<Option<u64>> = (0..frames)
            .map(|_| c.route().map(|d| d.as_micros() as u64))
            .collect();
        let (mut run, mut burst) = (0, 0);
        for f in &fates {
            run = if f.is_none() { run + 1 } else { 0 };
            burst = burst.max(run);
        }
        (burst, fates)
    }

    #[test]
    fn under_five_percent_loss_and_30_ms_jitter_single_losses_never_conceal_two_in_a_row() {
        // tests/voice.rs's link (5% loss, 0–30 ms extra delay) over many
        // seeds and every phase of the talker against the host's tick.
        let (mut streams, mut twice) = ([0u32; 4], [0u32; 4]);
        for seed in 0..100 {
            let link = crate::link::LinkConfig {
                loss: 0.05,
                jitter: std::time::Duration::from_millis(30),
                seed,
            };
            let (burst, fates) = link_fates(link, 400);
            for phase in (0..20u64).map(|p| p * 1_000) {
                let mut b = JitterBuffer::new(JitterConfig::default());
                simulate(&mut b, 400, phase, |i| {
                    fates[i as usize].map(|d| i * 20_000 + d)
                });
                let k = (burst as usize).min(3);
                streams[k] += 1;
                if b.stats().longest_conceal_run > 1 {
                    twice[k] += 1;
                }
            }
        }
        println!(
            "streams with no loss, single losses, bursts of 2, of more: {streams:?}; of them, two or more concealed in a row: {twice:?}"
        );
        assert!(streams[1] > 500 && streams[2] > 500, "{streams:?}");
        assert_eq!(twice[..2], [0, 0], "{streams:?} {twice:?}");
        // A burst of two is one frame concealed and one rebuilt from the
        // FEC of the packet after it, unless that packet too comes after
        // its predecessor's turn (1.5% of these streams here; 21% when a
        // frame waited for and still missing was concealed a second time).
        assert!(twice[2] * 50 <= streams[2], "{streams:?} {twice:?}");
    }
}
