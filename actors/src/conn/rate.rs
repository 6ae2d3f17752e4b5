//! Per-connection rate limits as plain code: token buckets for messages,
//! bytes, strokes and voice frames, which the Session consults for every
//! frame a member sends.
//!
//! The defaults leave a well-behaved client far from every limit (a 60 Hz
//! pilot sends at most 60 states a second, dead reckoning far fewer; voice is
//! 50 frames a second) while a flood is cut off within a second of starting.

use std::time::{Duration, Instant};

/// A bucket of `burst` tokens refilled at `per_s` a second.
#[derive(Debug, Clone)]
pub struct TokenBucket {
    per_s: f64,
    burst: f64,
    tokens: f64,
    last: Instant,
}

impl TokenBucket {
    /// A full bucket. `per_s` must be positive and finite.
    #[must_use]
    pub fn new(per_s: f64, burst: f64, now: Instant) -> Self {
        Self {
            per_s,
            burst: burst.max(1.0),
            tokens: burst.max(1.0),
            last: now,
        }
    }

    /// Takes `n` tokens if there are that many; false (and nothing taken)
    /// if not. A request larger than the bucket can ever hold is taken from
    /// a full bucket, so that one big but legal message still passes.
    pub fn take(&mut self, n: f64, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = now;
        self.tokens = (self.tokens + dt * self.per_s).min(self.burst);
        let n = n.min(self.burst);
        if self.tokens >= n {
            self.tokens -= n;
            true
        } else {
            false
        }
    }

    /// How long until `n` tokens are there (zero if they are now).
    #[must_use]
    pub fn wait(&self, n: f64, now: Instant) -> Duration {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        let tokens = (self.tokens + dt * self.per_s).min(self.burst);
        let short = n.min(self.burst) - tokens;
        if short <= 0.0 {
            Duration::ZERO
        } else {
            Duration::from_secs_f64(short / self.per_s)
        }
    }
}

/// What a connection may send. Zero turns a limit off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateLimits {
    /// Frames of any kind a second (voice included).
    pub messages_per_s: u32,
    /// Bytes a second, all frames included.
    pub bytes_per_s: u32,
    /// Stroke intents a minute.
    pub strokes_per_min: u32,
    /// Voice frames a second (a talker sends 50).
    pub voice_per_s: u32,
}

impl Default for RateLimits {
    fn default() -> Self {
        Self {
            messages_per_s: 200,
            bytes_per_s: 256 * 1024,
            strokes_per_min: 120,
            voice_per_s: 75,
        }
    }
}

/// Which limit a frame broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Limited {
    #[error(
        "over this host's limit of {0} messages a second per connection: slow down (this one was dropped)"
    )]
    Messages(u32),
    #[error(
        "over this host's limit of {0} bytes a second per connection: slow down (this message was dropped)"
    )]
    Bytes(u32),
    #[error("over this host's limit of {0} strokes a minute: this stroke was dropped")]
    Strokes(u32),
    #[error(
        "over this host's limit of {0} voice frames a second: send one 20 ms frame every 20 ms (this one was dropped)"
    )]
    Voice(u32),
}

impl Limited {
    /// The limit's short name (`messages`, `bytes`, `strokes`, `voice`).
    #[must_use]
    pub fn name(self) -> &'static str {
        ["messages", "bytes", "strokes", "voice"][self.index()]
    }

    fn index(self) -> usize {
        match self {
            Limited::Messages(_) => 0,
            Limited::Bytes(_) => 1,
            Limited::Strokes(_) => 2,
            Limited::Voice(_) => 3,
        }
    }
}

/// How long a bucket's burst lasts at its rate: a second of messages or
/// bytes or voice may come at once (a reconnect's catch-up, a voice burst
/// after a stall), ten seconds' worth of strokes.
const BURST_S: f64 = 1.0;

/// One connection's buckets.
#[derive(Debug, Clone)]
pub struct Limiter {
    limits: RateLimits,
    messages: Option<TokenBucket>,
    bytes: Option<TokenBucket>,
    strokes: Option<TokenBucket>,
    voice: Option<TokenBucket>,
    /// When each kind of breach was last reported, so that a flood gets an
    /// error now and then, not one per dropped frame.
    reported: [Option<Instant>; 4],
}

/// How often one kind of breach is reported to the sender.
pub const REPORT_EVERY: Duration = Duration::from_millis(250);

impl Limiter {
    #[must_use]
    pub fn new(limits: RateLimits, now: Instant) -> Self {
        let bucket = |per_s: f64, burst_s: f64| {
            (per_s > 0.0).then(|| TokenBucket::new(per_s, per_s * burst_s, now))
        };
        Self {
            limits,
            messages: bucket(f64::from(limits.messages_per_s), BURST_S),
            bytes: bucket(f64::from(limits.bytes_per_s), BURST_S),
            strokes: bucket(f64::from(limits.strokes_per_min) / 60.0, 10.0),
            voice: bucket(f64::from(limits.voice_per_s), BURST_S),
            reported: [None; 4],
        }
    }

    /// Accounts for one frame of `bytes`; `voice` for a voice frame.
    pub fn frame(&mut self, bytes: usize, voice: bool, now: Instant) -> Result<(), Limited> {
        if let Some(b) = &mut self.messages
            && !b.take(1.0, now)
        {
            return Err(Limited::Messages(self.limits.messages_per_s));
        }
        if let Some(b) = &mut self.bytes
            && !b.take(bytes as f64, now)
        {
            return Err(Limited::Bytes(self.limits.bytes_per_s));
        }
        if voice
            && let Some(b) = &mut self.voice
            && !b.take(1.0, now)
        {
            return Err(Limited::Voice(self.limits.voice_per_s));
        }
        Ok(())
    }

    /// Accounts for one stroke intent.
    pub fn stroke(&mut self, now: Instant) -> Result<(), Limited> {
        if let Some(b) = &mut self.strokes
            && !b.take(1.0, now)
        {
            return Err(Limited::Strokes(self.limits.strokes_per_min));
        }
        Ok(())
    }

    /// How long until a stroke would pass the stroke limit again.
    #[must_use]
    pub fn stroke_wait(&self, now: Instant) -> Duration {
        self.strokes
            .as_ref()
            .map_or(Duration::ZERO, |b| b.wait(1.0, now))
    }

    /// True when this breach should be told to the sender (the first, then
    /// at most every [`REPORT_EVERY`] per kind).
    pub fn should_report(&mut self, what: Limited, now: Instant) -> bool {
        let last = &mut self.reported[what.index()];
        if last.is_some_and(|t| now.saturating_duration_since(t) < REPORT_EVERY) {
            return false;
        }
        *last = Some(now);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t0: Instant, ms: u64) -> Instant {
        t0 + Duration::from_millis(ms)
    }

    #[test]
    fn a_bucket_allows_its_burst_then_its_rate() {
        let t0 = Instant::now();
        let mut b = TokenBucket::new(10.0, 5.0, t0);
        assert!((0..5).all(|_| b.take(1.0, t0)));
        assert!(!b.take(1.0, t0));
        // 100 ms at 10/s buys one more.
        assert!(b.take(1.0, ms(t0, 100)));
        assert!(!b.take(1.0, ms(t0, 100)));
        // Refill stops at the burst.
        assert!((0..5).all(|_| b.take(1.0, ms(t0, 60_000))));
        assert!(!b.take(1.0, ms(t0, 60_000)));
        // One request bigger than the bucket passes from a full bucket only.
        assert!(b.take(50.0, ms(t0, 120_000)));
        assert!(!b.take(50.0, ms(t0, 120_100)));
    }

    #[test]
    fn a_bucket_says_how_long_until_it_would_pass() {
        let t0 = Instant::now();
        let mut b = TokenBucket::new(2.0, 1.0, t0);
        assert_eq!(b.wait(1.0, t0), Duration::ZERO);
        assert!(b.take(1.0, t0));
        let about = |d: Duration, ms: f64| (d.as_secs_f64() * 1e3 - ms).abs() < 0.01;
        assert!(about(b.wait(1.0, t0), 500.0));
        assert!(about(b.wait(1.0, ms(t0, 200)), 300.0));
        assert!(!b.take(1.0, ms(t0, 200)));
        assert_eq!(b.wait(1.0, ms(t0, 500)), Duration::ZERO);
        assert!(b.take(1.0, ms(t0, 500)));
    }

    #[test]
    fn a_60_hz_pilot_with_voice_and_pings_never_hits_the_defaults() {
        let t0 = Instant::now();
        let mut l = Limiter::new(RateLimits::default(), t0);
        // Ten minutes of: a state every 1/60 s (120 bytes), a voice frame
        // every 20 ms (140 bytes), a ping a second, a stroke every 2 s.
        for tick in 0..600_000u64 {
            let now = ms(t0, tick);
            if tick * 60 % 1000 < 60 {
                l.frame(120, false, now).unwrap();
            }
            if tick % 20 == 0 {
                l.frame(140, true, now).unwrap();
            }
            if tick % 1000 == 0 {
                l.frame(12, false, now).unwrap();
            }
            if tick % 2000 == 0 {
                l.frame(400, false, now).unwrap();
                l.stroke(now).unwrap();
            }
        }
    }

    #[test]
    fn each_limit_is_enforced_and_named() {
        let t0 = Instant::now();
        let limits = RateLimits {
            messages_per_s: 100,
            bytes_per_s: 10_000,
            strokes_per_min: 6,
            voice_per_s: 50,
        };
        let mut l = Limiter::new(limits, t0);
        let sent = (0..1000)
            .take_while(|_| l.frame(10, false, t0).is_ok())
            .count();
        assert_eq!(sent, 100);
        assert_eq!(l.frame(10, false, t0), Err(Limited::Messages(100)));

        let mut l = Limiter::new(limits, t0);
        assert!(l.frame(9_000, false, t0).is_ok());
        let e = l.frame(2_000, false, t0).unwrap_err();
        assert_eq!(e, Limited::Bytes(10_000));
        assert!(e.to_string().contains("10000 bytes a second"), "{e}");

        let mut l = Limiter::new(limits, t0);
        let voiced = (0..1000)
            .take_while(|_| l.frame(100, true, t0).is_ok())
            .count();
        assert_eq!(voiced, 50);
        assert_eq!(l.frame(100, true, t0), Err(Limited::Voice(50)));

        let mut l = Limiter::new(limits, t0);
        // Ten seconds' worth at once, then one every ten seconds.
        assert!((0..1).all(|_| l.stroke(t0).is_ok()));
        assert_eq!(l.stroke(t0), Err(Limited::Strokes(6)));
        assert!(l.stroke(ms(t0, 10_000)).is_ok());

        let off = RateLimits {
            messages_per_s: 0,
            bytes_per_s: 0,
            strokes_per_min: 0,
            voice_per_s: 0,
        };
        let mut l = Limiter::new(off, t0);
        assert!((0..100_000).all(|_| l.frame(1 << 20, true, t0).is_ok() && l.stroke(t0).is_ok()));
    }

    #[test]
    fn breaches_are_reported_now_and_then() {
        let t0 = Instant::now();
        let mut l = Limiter::new(RateLimits::default(), t0);
        assert!(l.should_report(Limited::Messages(1), t0));
        assert!(!l.should_report(Limited::Messages(1), ms(t0, 100)));
        assert!(l.should_report(Limited::Bytes(1), ms(t0, 100)));
        assert!(l.should_report(Limited::Messages(1), ms(t0, 300)));
    }
}
