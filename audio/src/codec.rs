//! Opus at 48 kHz behind a small safe wrapper: mono up (a participant's
//! microphone), stereo down (a listener's spatial mix).
//!
//! The backend is `unsafe-libopus`, reference libopus 1.3.1 translated to
//! Rust (../shared/DESIGN.md, "Dependencies"): bit-exact with C and built by
//! cargo alone. Its API is C-shaped (raw pointers, variadic ctls), so this
//! module is the one place in the crate that says `unsafe`; everything
//! outside it sees [`Encoder`] and [`Decoder`], which own their state and
//! free it on drop.
//!
//! Voice settings are fixed here, once ([`EncoderConfig::voice_up`],
//! [`EncoderConfig::mix_down`]). Up, VOIP application with in-band FEC on
//! (each packet carries a low-rate copy of the previous one, which the
//! host's jitter buffer uses when a packet is lost) for the expected loss
//! the encoder plans for; down, CELT alone without FEC (see `mix_down`);
//! packet-loss concealment on the decoder side.
#![allow(unsafe_code)] // the one FFI-shaped boundary; see the module docs

use std::num::NonZeroU32;

/// The only sample rate the voice path runs at.
pub const SAMPLE_RATE: u32 = 48_000;
/// Largest Opus packet (RFC 6716 §3.4, R1/R5).
pub const MAX_PACKET_BYTES: usize = 1275;

/// Frame duration: 20 ms by default, 10 ms for lower latency.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameMs {
    Ten,
    #[default]
    Twenty,
}

impl FrameMs {
    /// Samples per channel in one frame at 48 kHz.
    #[must_use]
    pub fn samples(self) -> usize {
        match self {
            FrameMs::Ten => 480,
            FrameMs::Twenty => 960,
        }
    }

    #[must_use]
    pub fn micros(self) -> u64 {
        match self {
            FrameMs::Ten => 10_000,
            FrameMs::Twenty => 20_000,
        }
    }
}

/// Which libopus does the work: the Rust translation (default), or C
/// libopus through the `opus` crate with feature `libopus` (then the
/// default). Each decodes the other's packets to the same samples (tests,
/// `each_backend_decodes_the_others_packets`); their encoders' output
/// differs after a few frames (float analysis compiled differently).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// unsafe-libopus 0.2: libopus 1.3.1 translated to Rust.
    #[cfg_attr(not(feature = "libopus"), default)]
    Reference,
    /// C libopus (the `opus` crate, built with cmake).
    #[cfg(feature = "libopus")]
    #[default]
    LibOpus,
}

#[cfg(feature = "libopus")]
fn c_channels(ch: Channels) -> opus::Channels {
    match ch {
        Channels::Mono => opus::Channels::Mono,
        Channels::Stereo => opus::Channels::Stereo,
    }
}

/// Mono or stereo (Opus supports nothing else in a plain stream).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channels {
    Mono,
    Stereo,
}

impl Channels {
    #[must_use]
    pub fn count(self) -> NonZeroU32 {
        match self {
            Channels::Mono => NonZeroU32::MIN,
            Channels::Stereo => NonZeroU32::MIN.saturating_add(1),
        }
    }

    fn as_usize(self) -> usize {
        self.count().get() as usize
    }
}

/// What libopus tunes its encoder for (`OPUS_APPLICATION_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Application {
    /// Speech: favours SILK and its features (FEC, DTX) — the voice path.
    Voip,
    /// Fidelity to any signal: favours CELT.
    Audio,
    /// CELT only, whatever the signal and rate, with the shortest
    /// look-ahead (2.5 ms instead of 6.5 ms); no SILK, so no in-band FEC.
    LowDelay,
}

/// What the encoder is told the signal is (`OPUS_SET_SIGNAL`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Speech: SILK or hybrid mode up to higher bit rates.
    Voice,
    /// libopus decides (its own speech/music estimate, at complexity 7 and
    /// above; below, it assumes a mix).
    Auto,
}

/// The widest audio band the encoder may code (`OPUS_SET_MAX_BANDWIDTH`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bandwidth {
    /// Up to 8 kHz (SILK alone at 16 kHz).
    Wideband,
    /// Up to 12 kHz.
    SuperWideband,
    /// Up to 20 kHz.
    Fullband,
}

/// How an encoder is set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncoderConfig {
    pub channels: Channels,
    pub frame: FrameMs,
    /// Target bit rate, bits per second.
    pub bitrate: u32,
    /// In-band FEC: each packet carries a low-rate copy of the previous
    /// one (SILK and hybrid modes only).
    pub fec: bool,
    /// Loss the encoder plans its FEC for, percent.
    pub expected_loss_percent: u8,
    /// 0 (fastest) to 10 (best).
    pub complexity: u8,
    pub application: Application,
    pub signal: Signal,
    pub max_bandwidth: Bandwidth,
}

/// One setting an encoder takes, as both backends apply it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Setting {
    Bitrate(i32),
    InbandFec(bool),
    ExpectedLossPercent(i32),
    Complexity(i32),
    Signal(Signal),
    MaxBandwidth(Bandwidth),
}

impl Setting {
    /// Its name in a [`CodecError::Setting`].
    fn what(self) -> &'static str {
        match self {
            Self::Bitrate(_) => "bitrate",
            Self::InbandFec(_) => "in-band FEC",
            Self::ExpectedLossPercent(_) => "expected packet loss",
            Self::Complexity(_) => "complexity",
            Self::Signal(_) => "signal",
            Self::MaxBandwidth(_) => "maximum bandwidth",
        }
    }
}

impl EncoderConfig {
    /// What an encoder for this configuration is set to, in order: one
    /// list, so that both backends encode alike.
    fn settings(&self) -> [Setting; 6] {
        [
            Setting::Bitrate(self.bitrate.min(512_000) as i32),
            Setting::InbandFec(self.fec),
            Setting::ExpectedLossPercent(i32::from(self.expected_loss_percent.min(100))),
            Setting::Complexity(i32::from(self.complexity.min(10))),
            Setting::Signal(self.signal),
            Setting::MaxBandwidth(self.max_bandwidth),
        ]
    }

    /// A participant's microphone: mono, 24 kb/s, low enough that Opus
    /// stays in SILK or hybrid mode, where in-band FEC exists.
    #[must_use]
    pub fn voice_up() -> Self {
        Self {
            channels: Channels::Mono,
            frame: FrameMs::Twenty,
            bitrate: 24_000,
            fec: true,
            expected_loss_percent: 10,
            complexity: 5,
            application: Application::Voip,
            signal: Signal::Voice,
            max_bandwidth: Bandwidth::Fullband,
        }
    }

    /// A listener's mix: stereo, 64 kb/s, CELT alone (the low-delay
    /// application), no FEC. Measured (`cargo bench -p audio --bench
    /// encode`, docs/voice.md): with FEC planned for loss libopus codes
    /// this mix in hybrid mode, SILK's two channels plus CELT, at 350 µs
    /// a frame (complexity 5; 200 µs at 1); CELT alone takes 100 µs, keeps
    /// the full band and the panner's stereo image (at 48 kb/s SILK
    /// narrowed it by 2–4 dB), and looks ahead 2.5 ms instead of 6.5. FEC
    /// buys nothing on the way down: the mix travels over the listener's
    /// WebSocket (TCP), which loses nothing; a frame the host's outbox
    /// drops for a slow reader is concealed by the listener's decoder.
    #[must_use]
    pub fn mix_down() -> Self {
        Self {
            channels: Channels::Stereo,
            frame: FrameMs::Twenty,
            bitrate: 64_000,
            fec: false,
            expected_loss_percent: 0,
            complexity: 5,
            application: Application::LowDelay,
            signal: Signal::Voice,
            max_bandwidth: Bandwidth::Fullband,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    #[error("opus could not create a {what}: {message}")]
    Create { what: &'static str, message: String },
    #[error("opus rejected the setting {what}: {message}")]
    Setting { what: &'static str, message: String },
    #[error(
        "a frame must hold {want} samples ({channels} channel(s) × {per_channel}), this one {got}"
    )]
    FrameSize {
        want: usize,
        got: usize,
        channels: u32,
        per_channel: usize,
    },
    #[error("cannot encode: {0}")]
    Encode(String),
    #[error("cannot decode the packet: {0} (a corrupt or non-Opus packet)")]
    Decode(String),
    #[error("an empty packet is not Opus; send at least the TOC byte")]
    EmptyPacket,
    #[error("a packet of {0} bytes exceeds Opus's limit of {MAX_PACKET_BYTES}")]
    PacketTooLarge(usize),
}

fn strerror(code: i32) -> String {
    // Reads like "invalid argument (-1)".
    unsafe_libopus::opus_strerror(code).to_string()
}

/// An Opus encoder for one stream.
pub struct Encoder {
    /// The reference backend's state; null when C libopus is in use.
    st: *mut unsafe_libopus::OpusEncoder,
    #[cfg(feature = "libopus")]
    c: Option<opus::Encoder>,
    cfg: EncoderConfig,
    lookahead: u32,
}

// SAFETY: the encoder state is a private heap block reached only through
// this value's `&mut self` methods; libopus keeps no global or thread-local
// state for it, so moving it to another thread is sound.
unsafe impl Send for Encoder {}

impl std::fmt::Debug for Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Encoder").field("cfg", &self.cfg).finish()
    }
}

impl Encoder {
    /// An encoder with the voice settings of the module docs, on the
    /// default [`Backend`].
    pub fn new(cfg: EncoderConfig) -> Result<Self, CodecError> {
        Self::with_backend(cfg, Backend::default())
    }

    /// An encoder on a chosen backend.
    pub fn with_backend(cfg: EncoderConfig, backend: Backend) -> Result<Self, CodecError> {
        match backend {
            Backend::Reference => Self::new_reference(cfg),
            #[cfg(feature = "libopus")]
            Backend::LibOpus => Self::new_c(cfg),
        }
    }

    #[cfg(feature = "libopus")]
    fn new_c(cfg: EncoderConfig) -> Result<Self, CodecError> {
        let create = |e: opus::Error| CodecError::Create {
            what: "encoder",
            message: e.to_string(),
        };
        let setting = |what: &'static str| {
            move |e: opus::Error| CodecError::Setting {
                what,
                message: e.to_string(),
            }
        };
        let application = match cfg.application {
            Application::Voip => opus::Application::Voip,
            Application::Audio => opus::Application::Audio,
            Application::LowDelay => opus::Application::LowDelay,
        };
        let mut c = opus::Encoder::new(SAMPLE_RATE, c_channels(cfg.channels), application)
            .map_err(create)?;
        for s in cfg.settings() {
            match s {
                Setting::Bitrate(b) => c.set_bitrate(opus::Bitrate::Bits(b)),
                Setting::InbandFec(on) => c.set_inband_fec(on),
                Setting::ExpectedLossPercent(p) => c.set_packet_loss_perc(p),
                Setting::Complexity(x) => c.set_complexity(x),
                Setting::Signal(Signal::Voice) => c.set_signal(opus::Signal::Voice),
                Setting::Signal(Signal::Auto) => c.set_signal(opus::Signal::Auto),
                Setting::MaxBandwidth(b) => c.set_max_bandwidth(match b {
                    Bandwidth::Wideband => opus::Bandwidth::Wideband,
                    Bandwidth::SuperWideband => opus::Bandwidth::Superwideband,
                    Bandwidth::Fullband => opus::Bandwidth::Fullband,
                }),
            }
            .map_err(setting(s.what()))?;
        }
        let lookahead = c.get_lookahead().map_err(setting("lookahead"))?;
        Ok(Self {
            st: std::ptr::null_mut(),
            c: Some(c),
            cfg,
            lookahead: u32::try_from(lookahead).unwrap_or(0),
        })
    }

    fn new_reference(cfg: EncoderConfig) -> Result<Self, CodecError> {
        let mut err = 0i32;
        // SAFETY: plain constructor; `err` outlives the call.
        let st = unsafe {
            unsafe_libopus::opus_encoder_create(
                SAMPLE_RATE as i32,
                cfg.channels.count().get() as i32,
                match cfg.application {
                    Application::Voip => unsafe_libopus::OPUS_APPLICATION_VOIP,
                    Application::Audio => unsafe_libopus::OPUS_APPLICATION_AUDIO,
                    Application::LowDelay => unsafe_libopus::OPUS_APPLICATION_RESTRICTED_LOWDELAY,
                },
                &raw mut err,
            )
        };
        if st.is_null() || err != unsafe_libopus::OPUS_OK {
            return Err(CodecError::Create {
                what: "encoder",
                message: strerror(err),
            });
        }
        let mut enc = Self {
            st,
            #[cfg(feature = "libopus")]
            c: None,
            cfg,
            lookahead: 0,
        };
        for s in cfg.settings() {
            let (request, value) = match s {
                Setting::Bitrate(b) => (unsafe_libopus::OPUS_SET_BITRATE_REQUEST, b),
                Setting::InbandFec(on) => {
                    (unsafe_libopus::OPUS_SET_INBAND_FEC_REQUEST, i32::from(on))
                }
                Setting::ExpectedLossPercent(p) => {
                    (unsafe_libopus::OPUS_SET_PACKET_LOSS_PERC_REQUEST, p)
                }
                Setting::Complexity(x) => (unsafe_libopus::OPUS_SET_COMPLEXITY_REQUEST, x),
                Setting::Signal(signal) => (
                    unsafe_libopus::OPUS_SET_SIGNAL_REQUEST,
                    match signal {
                        Signal::Voice => unsafe_libopus::OPUS_SIGNAL_VOICE,
                        Signal::Auto => unsafe_libopus::OPUS_AUTO,
                    },
                ),
                Setting::MaxBandwidth(b) => (
                    unsafe_libopus::OPUS_SET_MAX_BANDWIDTH_REQUEST,
                    match b {
                        Bandwidth::Wideband => unsafe_libopus::OPUS_BANDWIDTH_WIDEBAND,
                        Bandwidth::SuperWideband => unsafe_libopus::OPUS_BANDWIDTH_SUPERWIDEBAND,
                        Bandwidth::Fullband => unsafe_libopus::OPUS_BANDWIDTH_FULLBAND,
                    },
                ),
            };
            enc.set(s.what(), request, value)?;
        }
        let mut lookahead = 0i32;
        // SAFETY: `st` is live; the request takes one `&mut i32`.
        let r = unsafe {
            unsafe_libopus::opus_encoder_ctl_impl(
                enc.st,
                unsafe_libopus::OPUS_GET_LOOKAHEAD_REQUEST,
                unsafe_libopus::varargs!(&mut lookahead),
            )
        };
        if r != unsafe_libopus::OPUS_OK {
            return Err(CodecError::Setting {
                what: "lookahead",
                message: strerror(r),
            });
        }
        enc.lookahead = u32::try_from(lookahead).unwrap_or(0);
        Ok(enc)
    }

    fn set(&mut self, what: &'static str, request: i32, value: i32) -> Result<(), CodecError> {
        // SAFETY: `st` is live; every SET request used here takes one i32.
        let r = unsafe {
            unsafe_libopus::opus_encoder_ctl_impl(self.st, request, unsafe_libopus::varargs!(value))
        };
        if r == unsafe_libopus::OPUS_OK {
            Ok(())
        } else {
            Err(CodecError::Setting {
                what,
                message: strerror(r),
            })
        }
    }

    #[must_use]
    pub fn config(&self) -> EncoderConfig {
        self.cfg
    }

    /// Changes the encoder's complexity (0–10) from the next frame on.
    pub fn set_complexity(&mut self, complexity: u8) -> Result<(), CodecError> {
        let c = i32::from(complexity.min(10));
        #[cfg(feature = "libopus")]
        if let Some(e) = self.c.as_mut() {
            e.set_complexity(c).map_err(|e| CodecError::Setting {
                what: "complexity",
                message: e.to_string(),
            })?;
            self.cfg.complexity = complexity.min(10);
            return Ok(());
        }
        self.set("complexity", unsafe_libopus::OPUS_SET_COMPLEXITY_REQUEST, c)?;
        self.cfg.complexity = complexity.min(10);
        Ok(())
    }

    /// Samples (per channel) the decoder's output lags the input: the
    /// pre-skip of an Ogg Opus file.
    #[must_use]
    pub fn lookahead(&self) -> u32 {
        self.lookahead
    }

    /// Samples per frame, all channels together (interleaved).
    #[must_use]
    pub fn frame_len(&self) -> usize {
        self.cfg.frame.samples() * self.cfg.channels.as_usize()
    }

    /// Encodes one frame of interleaved samples in [-1, 1] into `out`
    /// (cleared first); returns the packet's length.
    pub fn encode_into(&mut self, pcm: &[f32], out: &mut Vec<u8>) -> Result<usize, CodecError> {
        if pcm.len() != self.frame_len() {
            return Err(CodecError::FrameSize {
                want: self.frame_len(),
                got: pcm.len(),
                channels: self.cfg.channels.count().get(),
                per_channel: self.cfg.frame.samples(),
            });
        }
        out.clear();
        out.resize(MAX_PACKET_BYTES, 0);
        #[cfg(feature = "libopus")]
        if let Some(c) = self.c.as_mut() {
            let n = c
                .encode_float(pcm, out)
                .map_err(|e| CodecError::Encode(e.to_string()));
            out.truncate(*n.as_ref().unwrap_or(&0));
            return n;
        }
        // SAFETY: `pcm` holds exactly one frame for this encoder's channel
        // count (checked above) and `out` has MAX_PACKET_BYTES of room.
        let n = unsafe {
            unsafe_libopus::opus_encode_float(
                self.st,
                pcm.as_ptr(),
                self.cfg.frame.samples() as i32,
                out.as_mut_ptr(),
                MAX_PACKET_BYTES as i32,
            )
        };
        if n < 0 {
            out.clear();
            return Err(CodecError::Encode(strerror(n)));
        }
        out.truncate(n as usize);
        Ok(n as usize)
    }

    /// Encodes one frame into a new packet.
    pub fn encode(&mut self, pcm: &[f32]) -> Result<Vec<u8>, CodecError> {
        let mut out = Vec::with_capacity(MAX_PACKET_BYTES);
        self.encode_into(pcm, &mut out)?;
        Ok(out)
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        if !self.st.is_null() {
            // SAFETY: created by opus_encoder_create and freed only here.
            unsafe { unsafe_libopus::opus_encoder_destroy(self.st) }
        }
    }
}

/// How a decoded frame came about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded {
    /// From its own packet.
    Packet,
    /// Rebuilt from the FEC data in the next packet.
    Fec,
    /// Made up by packet-loss concealment.
    Concealed,
}

/// An Opus decoder for one stream.
pub struct Decoder {
    /// The reference backend's state; null when C libopus is in use.
    st: *mut unsafe_libopus::OpusDecoder,
    #[cfg(feature = "libopus")]
    c: Option<opus::Decoder>,
    channels: Channels,
    frame: FrameMs,
    plc: crate::plc::Concealer,
}

// SAFETY: as for `Encoder`: private state, no globals.
unsafe impl Send for Decoder {}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decoder")
            .field("channels", &self.channels)
            .field("frame", &self.frame)
            .finish()
    }
}

impl Decoder {
    /// A decoder on the default [`Backend`].
    pub fn new(channels: Channels, frame: FrameMs) -> Result<Self, CodecError> {
        Self::with_backend(channels, frame, Backend::default())
    }

    /// A decoder on a chosen backend.
    pub fn with_backend(
        channels: Channels,
        frame: FrameMs,
        backend: Backend,
    ) -> Result<Self, CodecError> {
        match backend {
            Backend::Reference => Self::new_reference(channels, frame),
            #[cfg(feature = "libopus")]
            Backend::LibOpus => Ok(Self {
                st: std::ptr::null_mut(),
                c: Some(
                    opus::Decoder::new(SAMPLE_RATE, c_channels(channels)).map_err(|e| {
                        CodecError::Create {
                            what: "decoder",
                            message: e.to_string(),
                        }
                    })?,
                ),
                channels,
                frame,
                plc: crate::plc::Concealer::new(channels.as_usize(), frame.samples()),
            }),
        }
    }

    fn new_reference(channels: Channels, frame: FrameMs) -> Result<Self, CodecError> {
        let mut err = 0i32;
        // SAFETY: plain constructor; `err` outlives the call.
        let st = unsafe {
            unsafe_libopus::opus_decoder_create(
                SAMPLE_RATE as i32,
                channels.count().get() as i32,
                &raw mut err,
            )
        };
        if st.is_null() || err != unsafe_libopus::OPUS_OK {
            return Err(CodecError::Create {
                what: "decoder",
                message: strerror(err),
            });
        }
        Ok(Self {
            st,
            #[cfg(feature = "libopus")]
            c: None,
            channels,
            frame,
            plc: crate::plc::Concealer::new(channels.as_usize(), frame.samples()),
        })
    }

    /// Samples per frame, all channels together.
    #[must_use]
    pub fn frame_len(&self) -> usize {
        self.frame.samples() * self.channels.as_usize()
    }

    #[must_use]
    pub fn channels(&self) -> Channels {
        self.channels
    }

    fn run(&mut self, packet: Option<&[u8]>, fec: bool, out: &mut [f32]) -> Result<(), CodecError> {
        if out.len() != self.frame_len() {
            return Err(CodecError::FrameSize {
                want: self.frame_len(),
                got: out.len(),
                channels: self.channels.count().get(),
                per_channel: self.frame.samples(),
            });
        }
        let (ptr, len) = match packet {
            Some([]) => return Err(CodecError::EmptyPacket),
            Some(p) if p.len() > MAX_PACKET_BYTES => {
                return Err(CodecError::PacketTooLarge(p.len()));
            }
            Some(p) => (p.as_ptr(), p.len() as i32),
            None => (std::ptr::null(), 0),
        };
        #[cfg(feature = "libopus")]
        if let Some(c) = self.c.as_mut() {
            let input = packet.unwrap_or(&[]);
            let n = c
                .decode_float(input, out, fec)
                .map_err(|e| CodecError::Decode(e.to_string()))?;
            let got = n * self.channels.as_usize();
            let from = got.min(out.len());
            out[from..].fill(0.0);
            return Ok(());
        }
        // SAFETY: `ptr`/`len` describe a live slice (or null for PLC), and
        // `out` holds exactly one frame for this decoder.
        let n = unsafe {
            unsafe_libopus::opus_decode_float(
                self.st,
                ptr,
                len,
                out.as_mut_ptr(),
                self.frame.samples() as i32,
                i32::from(fec),
            )
        };
        if n < 0 {
            return Err(CodecError::Decode(strerror(n)));
        }
        let got = n as usize * self.channels.as_usize();
        if got != out.len() {
            // A packet longer or shorter than our frame: a sender that
            // disagrees about the frame size. libopus decoded `got`
            // samples; pad rather than leave stale data.
            let from = got.min(out.len());
            out[from..].fill(0.0);
        }
        Ok(())
    }

    /// Decodes a packet into one frame of interleaved samples.
    pub fn decode(&mut self, packet: &[u8], out: &mut [f32]) -> Result<Decoded, CodecError> {
        self.run(Some(packet), false, out)?;
        self.plc.decoded(out);
        Ok(Decoded::Packet)
    }

    /// Rebuilds the frame before `next` from `next`'s in-band FEC (LBRR)
    /// data. A packet without FEC data for its predecessor (CELT-only, or
    /// the first of a talk spurt) is concealed instead.
    pub fn decode_fec(&mut self, next: &[u8], out: &mut [f32]) -> Result<Decoded, CodecError> {
        if !has_fec(next) {
            return self.conceal(out);
        }
        self.run(Some(next), true, out)?;
        self.plc.decoded(out);
        Ok(Decoded::Fec)
    }

    /// Makes up one frame for a lost packet, by our own pitch-repeating
    /// concealment (`crate::plc`): libopus's own PLC, as translated in
    /// unsafe-libopus 0.2.0, drives the output to full scale (see the test
    /// `unsafe_libopus_plc_saturates`).
    pub fn conceal(&mut self, out: &mut [f32]) -> Result<Decoded, CodecError> {
        if out.len() != self.frame_len() {
            return Err(CodecError::FrameSize {
                want: self.frame_len(),
                got: out.len(),
                channels: self.channels.count().get(),
                per_channel: self.frame.samples(),
            });
        }
        self.plc.conceal(out);
        Ok(Decoded::Concealed)
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        if !self.st.is_null() {
            // SAFETY: created by opus_decoder_create and freed only here.
            unsafe { unsafe_libopus::opus_decoder_destroy(self.st) }
        }
    }
}

/// True when `packet` may carry SILK LBRR (FEC) data: SILK-only or hybrid
/// mode (RFC 6716 §3.1: TOC configurations 0–15), and libopus's FEC
/// decoder will find something.
#[must_use]
pub fn has_fec(packet: &[u8]) -> bool {
    packet.first().is_some_and(|toc| (toc >> 3) < 16)
}

/// The number of frames and the samples per channel an Opus packet holds,
/// read from its TOC without decoding (RFC 6716 §3.1), or `None` when the
/// packet is malformed.
#[must_use]
pub fn packet_samples(packet: &[u8]) -> Option<usize> {
    if packet.is_empty() || packet.len() > MAX_PACKET_BYTES {
        return None;
    }
    // SAFETY: a live slice of the stated length.
    let n = unsafe {
        unsafe_libopus::opus_packet_get_nb_samples(
            packet.as_ptr(),
            packet.len() as i32,
            SAMPLE_RATE as i32,
        )
    };
    usize::try_from(n).ok()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn sine(hz: f32, n: usize, start: usize) -> Vec<f32> {
        (start..start + n)
            .map(|i| 0.5 * (std::f32::consts::TAU * hz * i as f32 / SAMPLE_RATE as f32).sin())
            .collect()
    }

    fn rms(x: &[f32]) -> f32 {
        (x.iter().map(|v| v * v).sum::<f32>() / x.len() as f32).sqrt()
    }

    #[test]
    fn mono_voice_round_trips_and_keeps_its_level() {
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let mut dec = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
        let mut out = vec![0.0; 960];
        let mut decoded = Vec::new();
        for f in 0..50 {
            let pcm = sine(440.0, 960, f * 960);
            let pkt = enc.encode(&pcm).unwrap();
            assert!(!pkt.is_empty() && pkt.len() < 200, "{} bytes", pkt.len());
            assert_eq!(packet_samples(&pkt), Some(960));
            dec.decode(&pkt, &mut out).unwrap();
            decoded.extend_from_slice(&out);
        }
        let tail = &decoded[960 * 10..];
        let level = rms(tail);
        assert!(
            (level - 0.5 / 2f32.sqrt()).abs() < 0.05,
            "decoded rms {level}"
        );
        assert!(enc.lookahead() > 0);
    }

    #[test]
    fn the_complexity_changes_between_frames() {
        let mut enc = Encoder::new(EncoderConfig::mix_down()).unwrap();
        let pcm = vec![0.1; 1920];
        assert!(!enc.encode(&pcm).unwrap().is_empty());
        enc.set_complexity(0).unwrap();
        assert_eq!(enc.config().complexity, 0);
        assert!(!enc.encode(&pcm).unwrap().is_empty());
        enc.set_complexity(42).unwrap();
        assert_eq!(enc.config().complexity, 10);
    }

    #[test]
    fn stereo_mix_keeps_channels_apart() {
        let mut enc = Encoder::new(EncoderConfig::mix_down()).unwrap();
        let mut dec = Decoder::new(Channels::Stereo, FrameMs::Twenty).unwrap();
        let mut out = vec![0.0; 1920];
        let (mut l, mut r) = (0.0f32, 0.0f32);
        for f in 0..40 {
            let s = sine(440.0, 960, f * 960);
            let pcm: Vec<f32> = s.iter().flat_map(|&x| [x, 0.1 * x]).collect();
            let pkt = enc.encode(&pcm).unwrap();
            dec.decode(&pkt, &mut out).unwrap();
            if f >= 10 {
                l += out.iter().step_by(2).map(|v| v * v).sum::<f32>();
                r += out.iter().skip(1).step_by(2).map(|v| v * v).sum::<f32>();
            }
        }
        let db = 10.0 * (l / r).log10();
        assert!((db - 20.0).abs() < 3.0, "left/right {db} dB, sent 20 dB");
    }

    /// The downlink's cost rests on its mode (`EncoderConfig::mix_down`):
    /// CELT for every mix, even one voice straight ahead (a mono-like mix
    /// at 64 kb/s, which VOIP without FEC would code in hybrid mode).
    #[test]
    fn the_downlink_is_celt_whatever_the_mix() {
        let mut enc = Encoder::new(EncoderConfig::mix_down()).unwrap();
        assert!(enc.lookahead() <= 120, "low delay: {}", enc.lookahead());
        for f in 0..20 {
            let ahead: Vec<f32> = sine(180.0, 960, f * 960)
                .iter()
                .flat_map(|&x| [x, x])
                .collect();
            let p = enc.encode(&ahead).unwrap();
            assert!(p[0] >> 3 >= 16, "frame {f}: TOC config {}", p[0] >> 3);
            assert!(!has_fec(&p));
        }
    }

    #[test]
    fn ten_ms_frames_work_too() {
        let mut cfg = EncoderConfig::voice_up();
        cfg.frame = FrameMs::Ten;
        let mut enc = Encoder::new(cfg).unwrap();
        let mut dec = Decoder::new(Channels::Mono, FrameMs::Ten).unwrap();
        let pkt = enc.encode(&sine(300.0, 480, 0)).unwrap();
        assert_eq!(packet_samples(&pkt), Some(480));
        let mut out = vec![0.0; 480];
        assert_eq!(dec.decode(&pkt, &mut out).unwrap(), Decoded::Packet);
    }

    #[test]
    fn fec_rebuilds_a_lost_frame_better_than_concealment() {
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let pkts: Vec<Vec<u8>> = (0..30)
            .map(|f| enc.encode(&sine(440.0, 960, f * 960)).unwrap())
            .collect();
        let lost = 20;
        let truth = sine(440.0, 960, lost * 960 - enc.lookahead() as usize);
        let err = |use_fec: bool| {
            let mut dec = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
            let mut out = vec![0.0; 960];
            for p in &pkts[..lost] {
                dec.decode(p, &mut out).unwrap();
            }
            if use_fec {
                assert_eq!(dec.decode_fec(&pkts[lost + 1], &mut out), Ok(Decoded::Fec));
            } else {
                dec.conceal(&mut out).unwrap();
            }
            let e: f32 = out.iter().zip(&truth).map(|(a, b)| (a - b).powi(2)).sum();
            e / truth.iter().map(|b| b * b).sum::<f32>()
        };
        let (fec, plc) = (err(true), err(false));
        assert!(fec < 0.5, "FEC frame error {fec}");
        assert!(fec <= plc, "FEC {fec} vs PLC {plc}");
    }

    /// When this fails, unsafe-libopus's packet-loss concealment works:
    /// `Decoder::conceal` may go back to it.
    #[test]
    fn unsafe_libopus_plc_saturates() {
        let mut enc = Encoder::with_backend(EncoderConfig::voice_up(), Backend::Reference).unwrap();
        let mut dec =
            Decoder::with_backend(Channels::Mono, FrameMs::Twenty, Backend::Reference).unwrap();
        let mut out = vec![0.0; 960];
        for f in 0..20 {
            let p = enc.encode(&sine(440.0, 960, f * 960)).unwrap();
            dec.decode(&p, &mut out).unwrap();
        }
        dec.run(None, false, &mut out).unwrap();
        let level = rms(&out[480..]);
        assert!(
            level > 0.9,
            "libopus PLC gave rms {level} for a 0.35 rms tone"
        );
        // Ours continues the tone at its level.
        let mut dec = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
        for f in 0..20 {
            let p = enc.encode(&sine(440.0, 960, (20 + f) * 960)).unwrap();
            dec.decode(&p, &mut out).unwrap();
        }
        dec.conceal(&mut out).unwrap();
        let level = rms(&out);
        assert!((level - 0.354).abs() < 0.05, "our PLC gave rms {level}");
    }

    /// Each backend decodes the other's packets, to the samples the
    /// encoder's own backend decodes (within float rounding).
    #[cfg(feature = "libopus")]
    #[test]
    fn each_backend_decodes_the_others_packets() {
        for (enc_b, dec_b) in [
            (Backend::Reference, Backend::LibOpus),
            (Backend::LibOpus, Backend::Reference),
        ] {
            let mut enc = Encoder::with_backend(EncoderConfig::voice_up(), enc_b).unwrap();
            let mut other = Decoder::with_backend(Channels::Mono, FrameMs::Twenty, dec_b).unwrap();
            let mut same = Decoder::with_backend(Channels::Mono, FrameMs::Twenty, enc_b).unwrap();
            let (mut a, mut b) = (vec![0.0; 960], vec![0.0; 960]);
            let mut worst = 0.0f32;
            for f in 0..30 {
                let p = enc.encode(&sine(440.0, 960, f * 960)).unwrap();
                other.decode(&p, &mut a).unwrap();
                same.decode(&p, &mut b).unwrap();
                worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(worst, f32::max);
            }
            assert!(worst < 1e-4, "{enc_b:?} → {dec_b:?}: differs by {worst}");
            assert!(rms(&a) > 0.3, "decoded the tone");
        }
        // The encoders are not bit-exact with each other: their float
        // analysis is compiled differently (C with SIMD, Rust without), and
        // the packets part after a few frames. Decoding is what must agree.
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let mut enc = Encoder::new(EncoderConfig::voice_up()).unwrap();
        let e = enc.encode(&[0.0; 100]).unwrap_err();
        assert!(e.to_string().contains("960"), "{e}");
        let mut dec = Decoder::new(Channels::Mono, FrameMs::Twenty).unwrap();
        let mut out = vec![0.0; 960];
        assert_eq!(dec.decode(&[], &mut out), Err(CodecError::EmptyPacket));
        assert!(matches!(
            dec.decode(&[0u8; 2000], &mut out),
            Err(CodecError::PacketTooLarge(2000))
        ));
        // A TOC announcing code 3 with a frame count of zero is invalid.
        assert!(dec.decode(&[0x03, 0x00], &mut out).is_err());
        for junk in [[0xffu8; 7].as_slice(), &[0x7b, 1, 2, 3, 4, 5]] {
            let _ = dec.decode(junk, &mut out);
        }
        assert!(dec.conceal(&mut out).is_ok());
        assert!(out.iter().all(|x| x.is_finite()));
    }
}
