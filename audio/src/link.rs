//! A link conditioner (lightyear's `conditioner.rs` idea): decides, packet
//! by packet, whether a packet is lost and how late it arrives, from a
//! seeded generator so a test run repeats exactly. The client applies it to
//! its outgoing voice when a test asks (`JoinOptions::uplink`).

use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// Probability that a packet is lost, 0–1.
    pub loss: f64,
    /// Extra delay, uniform in [0, jitter].
    pub jitter: Duration,
    pub seed: u64,
}

#[derive(Debug, Clone)]
pub struct Conditioner {
    cfg: LinkConfig,
    state: u64,
}

impl Conditioner {
    #[must_use]
    pub fn new(cfg: LinkConfig) -> Self {
        Self {
            cfg,
            state: 0x9e37_79b9_7f4a_7c15 ^ cfg.seed,
        }
    }

    /// xorshift64: uniform in [0, 1).
    fn next(&mut self) -> f64 {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        (self.state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The next packet's fate: `None` when lost, else its extra delay.
    pub fn route(&mut self) -> Option<Duration> {
        let lost = self.next() < self.cfg.loss;
        let delay = self.cfg.jitter.mul_f64(self.next());
        (!lost).then_some(delay)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loses_about_the_asked_share_and_repeats_by_seed() {
        let cfg = LinkConfig {
            loss: 0.05,
            jitter: Duration::from_millis(30),
            seed: 3,
        };
        let run = || {
            let mut c = Conditioner::new(cfg);
            (0..10_000).map(|_| c.route()).collect::<Vec<_>>()
        };
        let a = run();
        assert_eq!(a, run());
        let lost = a.iter().filter(|r| r.is_none()).count();
        assert!((400..600).contains(&lost), "{lost}");
        assert!(a.iter().flatten().all(|d| *d <= Duration::from_millis(30)));
    }
}
