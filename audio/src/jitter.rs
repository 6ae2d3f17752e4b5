//! A jitter buffer for one incoming voice stream.
//!
//! Packets arrive out of order, twice, late or never; the decoder wants one
//! frame every tick. The buffer holds packets by their (wrapping) sequence
//! number and hands out, per tick, what the decoder should do: decode the
//! packet, rebuild it from the FEC in the next packet, conceal, or stay
//! quiet. Its depth (how many frames it holds back before playing) follows
//! the arrival jitter it measures, RFC 3550 §6.4.1 style, so a steady link
//! costs little latency and a jittery one does not stutter.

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
    /// Fewest frames held back while playing.
    pub min_depth: usize,
    /// Frames held back before playing starts, when the jitter is not yet
    /// known.
    pub start_depth: usize,
    /// Most frames held back (latency cap).
    pub max_depth: usize,
    /// Most packets held at all; further ones are refused.
    pub capacity: usize,
    /// Concealed frames in a row after which the talker counts as stopped.
    pub max_conceal: u32,
}

impl Default for JitterConfig {
    fn default() -> Self {
        Self {
            frame_us: 20_000,
            min_depth: 1,
            start_depth: 3,
            max_depth: 8,
            capacity: 64,
            max_conceal: 5,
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
    /// Dropped to shrink the buffer back towards its target depth.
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
    conceal_run: u32,
    /// Ticks in a row the buffer held more than it needs.
    over_target: u32,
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
            conceal_run: 0,
            over_target: 0,
            stats: JitterStats::default(),
        }
    }

    #[must_use]
    pub fn stats(&self) -> JitterStats {
        self.stats
    }

    /// Frames held right now.
    #[must_use]
    pub fn depth(&self) -> usize {
        self.packets.len()
    }

    /// Measured interarrival jitter, milliseconds.
    #[must_use]
    pub fn jitter_ms(&self) -> f64 {
        self.jitter_us / 1000.0
    }

    /// The depth the buffer aims for, from the jitter it has seen: enough
    /// frames to ride out about three times the mean deviation.
    #[must_use]
    pub fn target_depth(&self) -> usize {
        let frames = (3.0 * self.jitter_us / self.cfg.frame_us as f64).ceil() as usize + 1;
        frames.clamp(self.cfg.min_depth, self.cfg.max_depth)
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
            let d = (transit - prev).unsigned_abs() as f64;
            self.jitter_us += (d - self.jitter_us) / 16.0;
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

    /// What to play for the next frame.
    pub fn pop(&mut self) -> Playout {
        let Some(next) = self.next else {
            // Start once enough is buffered to ride out the jitter.
            if self.packets.len() < self.target_depth().max(self.cfg.start_depth) {
                return Playout::Idle;
            }
            let (&first, _) = self.packets.iter().next().expect("non-empty");
            self.next = Some(first);
            self.conceal_run = 0;
            return self.pop();
        };
        // Shrink a buffer that has held more than it needs for a second.
        if self.packets.len() > self.target_depth() + 2 {
            self.over_target += 1;
            if self.over_target * (self.cfg.frame_us as u32) > 1_000_000
                && let Some(p) = self.packets.remove(&next)
            {
                drop(p);
                self.stats.skipped += 1;
                self.over_target = 0;
                self.next = Some(next + 1);
                return self.pop();
            }
        } else {
            self.over_target = 0;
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
        let ahead = self
            .packets
            .keys()
            .next_back()
            .map(|&last| (last - next).max(0) as usize);
        if ahead.is_some_and(|a| a + 1 >= self.target_depth()) {
            self.next = Some(next + 1);
        }
        self.count_conceal();
        Playout::Conceal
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
            start_depth: 1,
            ..JitterConfig::default()
        })
    }

    #[test]
    fn waits_for_the_start_depth_and_waits_out_a_late_packet() {
        let mut b = JitterBuffer::new(JitterConfig::default());
        b.push(0, 0, 0, pkt(0));
        assert_eq!(b.pop(), Playout::Idle);
        b.push(1, 20_000, 20_000, pkt(1));
        assert_eq!(b.pop(), Playout::Idle);
        b.push(2, 40_000, 40_000, pkt(2));
        assert_eq!(b.pop(), Playout::Packet(pkt(0)));
        assert_eq!(b.pop(), Playout::Packet(pkt(1)));
        assert_eq!(b.pop(), Playout::Packet(pkt(2)));
        // Packet 3 is late, not lost: conceal once without skipping it.
        assert_eq!(b.pop(), Playout::Conceal);
        b.push(3, 60_000, 90_000, pkt(3));
        assert_eq!(b.pop(), Playout::Packet(pkt(3)));
        assert_eq!(b.stats().late, 0);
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
        assert_eq!(b.pop(), Playout::Packet(pkt(0)));
        assert_eq!(b.pop(), Playout::Packet(pkt(1)));
        assert!(!b.push(0, 0, 60_000, pkt(0)));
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
            (3..=6).contains(&jittery.target_depth()),
            "depth {} for {:.1} ms jitter",
            jittery.target_depth(),
            jittery.jitter_ms()
        );
    }

    #[test]
    fn a_flood_is_bounded() {
        let mut b = buf();
        for i in 0..1000u16 {
            b.push(i.wrapping_mul(97), 0, 0, vec![0; 10]);
        }
        assert!(b.depth() <= JitterConfig::default().capacity);
    }
}
