// Voice: the microphone cut into 20 ms frames on the audio clock (an
// AudioWorklet), each handed straight to WebCodecs' Opus encoder (48 kHz
// mono) in a worker of its own the moment it is cut, and sent the moment
// it is encoded (to net.js's socket worker, on a port of its own), as the
// same 'V' voice frames native clients send, stamped with the audio clock:
// the page's own thread is nowhere on the way, so a frame waits for
// nothing the page does; the frames timed to the host's mixer. The host's
// stereo mix for us decoded by WebCodecs and played through an
// AudioWorklet with a small buffer.
// `voice` is the state (window.livingspace.voice); this module writes the
// #voice line and the mute button's label, and sends through net.js. Mute
// stops sending; app.js sets voice.ptt while T is held, which talks anyway.
import { open, readVoice, send, voiceFrame, voicePort } from './net.js';
import { VOICE_MARGIN_US, VOICE_REALIGN_US } from './protocol.js';

const WORKLET = `
// The microphone's 20 ms frames, cut on the audio thread: each posted
// whole to the encoder's port ({port}) with its first sample's place on the
// context's clock (currentFrame) and the wall clock's ms then, one message
// a frame; {skip: n} leaves n samples out once, to move where frames are
// cut.
class Capture extends AudioWorkletProcessor {
  constructor() { super(); this.buf = new Float32Array(960); this.fill = 0; this.skip = 0; this.out = null;
    this.port.onmessage = (e) => { if (e.data.port) this.out = e.data.port; else this.skip += e.data.skip; }; }
  process(inputs) {
    const ch = inputs[0] && inputs[0][0];
    if (!ch) return true;
    let i = 0;
    if (this.skip > 0) { i = Math.min(this.skip, ch.length); this.skip -= i; }
    while (i < ch.length) {
      const n = Math.min(960 - this.fill, ch.length - i);
      this.buf.set(ch.subarray(i, i + n), this.fill); this.fill += n; i += n;
      if (this.fill < 960) break;
      if (this.out) this.out.postMessage({ pcm: this.buf, at: currentFrame + i - 960, made: Date.now() }, [this.buf.buffer]);
      this.buf = new Float32Array(960); this.fill = 0;
    }
    return true;
  }
}
class Play extends AudioWorkletProcessor {
  constructor() { super(); this.q = []; this.off = 0; this.n = 0; this.started = false;
    this.port.onmessage = (e) => { this.q.push(e.data); this.n += e.data[0].length; }; }
  process(inputs, outputs) {
    const out = outputs[0], len = out[0].length;
    // 60 ms before playing (again); more than 200 ms queued is dropped.
    if (!this.started) { if (this.n - this.off < 2880) return true; this.started = true; }
    while (this.n - this.off > 9600) { this.n -= this.q.shift()[0].length; this.off = 0; }
    for (let i = 0; i < len; i++) {
      if (!this.q.length) { this.started = false; break; }
      const b = this.q[0];
      for (let c = 0; c < out.length; c++) out[c][i] = b[Math.min(c, b.length - 1)][this.off];
      if (++this.off >= b[0].length) { this.n -= b[0].length; this.q.shift(); this.off = 0; }
    }
    return true;
  }
}
registerProcessor('ls-capture', Capture);
registerProcessor('ls-play', Play);`;
// The encoder's worker. {port, socket} starts it: the worklet's frames
// come on \`port\`, each is encoded at once, and while talking ({talk})
// each packet goes to \`socket\` the moment it comes out, as a voice frame
// (net::voice, laid out by \`frame\`, net.js's voiceFrame) stamped with its
// frame's audio-clock time: the encoder hands back one packet a frame, in
// order. (Its own timestamps are not the frames': Chromium's come a µs
// short by rounding, and once the cut has moved they no longer name the
// frame's sample. \`restamped\` counts packets whose own timestamp strays
// by more than a sample; \`unmatched\`, packets without a frame, which
// keep the encoder's.) For each it tells the page whether it went,
// whether it was silent and when it was made, reached the encoder, came
// out and went (ms, wall clock).
const ENCODER = (frame) => `
const voiceFrame = ${frame};
const now = () => performance.timeOrigin + performance.now(), frames = [];
const fail = (e) => postMessage({ error: String(e && e.message || e) });
let talk = false, seq = 0;
onmessage = (e) => {
  if ('talk' in e.data) { talk = e.data.talk; return; }
  const socket = e.data.socket;
  const enc = new AudioEncoder({ error: fail, output: (chunk) => {
    // (The packet's µs, rounded down on the way, name a sample.)
    const encoded = now(), own = Math.round(chunk.timestamp * 48 / 1000), f = frames.shift() || { at: own, unmatched: true };
    f.restamped = Math.abs(own - f.at) > 1;
    if (talk) {
      const { frame, packet } = voiceFrame(seq++, f.at, chunk.byteLength);
      chunk.copyTo(packet);
      socket.postMessage(frame.buffer, [frame.buffer]);
    }
    postMessage({ ...f, encoded, sent: talk ? now() : null });
  } });
  try { enc.configure({ codec: 'opus', sampleRate: 48000, numberOfChannels: 1, bitrate: 32000, opus: { frameDuration: 20000 } }); }
  catch (err) { return fail(err); }
  e.data.port.onmessage = ({ data: { pcm, at, made } }) => {
    if (enc.state !== 'configured') return;
    const timestamp = Math.round(at * 1e6 / 48000);
    frames.push({ at, made, cut: now(), silent: pcm.every(x => Math.abs(x) < 1e-4) });
    // (Never more than a few wait; a second's worth would be a lost count.)
    if (frames.length > 50) frames.shift();
    const d = new AudioData({ format: 'f32-planar', sampleRate: 48000, numberOfFrames: 960, numberOfChannels: 1, timestamp, data: pcm });
    enc.encode(d); d.close();
  };
};`;
// How steady each stage of the capture path runs, for the tests and the
// curious: per stage (made: cut by the worklet; cut: at the encoder;
// encoded; sent), frames seen, RFC 3550's interarrival jitter of its 20 ms
// intervals (µs) and its longest interval (µs).
function stage(name, at) {
  if (!Number.isFinite(at)) return;
  const s = voice.timing[name] ??= { n: 0, last: null, jitter_us: 0, longest_us: 0 };
  if (s.last !== null) {
    const d = at - s.last;
    s.jitter_us += (Math.abs(d - FRAME_US) - s.jitter_us) / 16;
    s.longest_us = Math.max(s.longest_us, Math.round(d));
  }
  s.last = at; s.n += 1;
}
export const voice = { timing: {}, silent: 0, unmatched: 0, restamped: 0, on: false, muted: false, ptt: false, sent: 0, received: 0, decoded: 0, error: null, mix: [] };
export function voiceStatus() {
  const el = document.getElementById('voice');
  if (voice.error) el.textContent = `voice: ${voice.error}`;
  else if (!voice.on) el.textContent = 'voice: starting…';
  else if (!voice.enc) el.textContent = 'voice: listening (no microphone)';
  else el.textContent = voice.muted ? (voice.ptt ? 'voice: talking (T held)' : 'voice: muted; hold T to talk') : 'voice: live';
  document.getElementById('mute').textContent = voice.muted ? 'unmute' : 'mute';
  talking();
}
function voiceError(what, e) {
  voice.error = `${what}: ${e && e.message || e}`;
  console.warn('livingspace voice', voice.error);
  voiceStatus();
}
// An AudioContext started without a gesture waits for one.
for (const ev of ['pointerdown', 'keydown']) window.addEventListener(ev, () => { if (voice.ctx && voice.ctx.state === 'suspended') voice.ctx.resume(); });
// Whether we are joined (app.js's say): voice goes out only then.
let joined = () => false;
export async function startVoice(isJoined) {
  if (voice.on || voice.starting) return;
  joined = isJoined;
  voice.starting = true; voiceStatus();
  document.getElementById('mute').hidden = false;
  try {
    // WebCodecs, AudioWorklet and the microphone are missing altogether
    // on an insecure page.
    if (!window.isSecureContext) throw new Error('the browser gives voice (WebCodecs, AudioWorklet, the microphone) only to a secure page: open this one at https:// (docs/deploy.md)');
    if (!('AudioDecoder' in window) || !('AudioEncoder' in window)) throw new Error('this browser lacks WebCodecs audio (AudioEncoder, AudioDecoder)');
    const ctx = voice.ctx = new AudioContext({ sampleRate: 48000 });
    await ctx.audioWorklet.addModule(URL.createObjectURL(new Blob([WORKLET], { type: 'text/javascript' })));
    // Hearing first: it needs no microphone.
    const play = voice.play = new AudioWorkletNode(ctx, 'ls-play', { numberOfInputs: 0, outputChannelCount: [2] });
    const meter = voice.meter = ctx.createAnalyser(); meter.fftSize = 2048;
    play.connect(meter); meter.connect(ctx.destination);
    voice.dec = new AudioDecoder({ output: played, error: (e) => voiceError('decoding the mix', e) });
    voice.dec.configure({ codec: 'opus', sampleRate: 48000, numberOfChannels: 2 });
    voice.on = true; voiceStatus();
    // The mixer's phase: asked at once, and every second after.
    voicePing(); setInterval(voicePing, 1000);
    const stream = await navigator.mediaDevices.getUserMedia({ audio: { channelCount: 1, echoCancellation: true, noiseSuppression: true } });
    const enc = voice.enc = new Worker(URL.createObjectURL(new Blob([ENCODER(voiceFrame.toString())], { type: 'text/javascript' })));
    enc.onmessage = (e) => (e.data.error ? voiceError('encoding the microphone', e.data.error) : went(e.data));
    enc.onerror = (e) => voiceError('encoding the microphone', e.message);
    const cap = voice.cap = new AudioWorkletNode(ctx, 'ls-capture', { numberOfOutputs: 1, outputChannelCount: [1] });
    // The worklet's frames go to the encoder's worker straight, and its
    // packets to the socket's.
    const wire = new MessageChannel(), socket = voicePort();
    enc.postMessage({ port: wire.port2, socket }, [wire.port2, socket]);
    cap.port.postMessage({ port: wire.port1 }, [wire.port1]);
    talking();
    // The capture node is pulled by the graph only when it leads somewhere:
    // into the meter's silent branch.
    const mute = ctx.createGain(); mute.gain.value = 0;
    ctx.createMediaStreamSource(stream).connect(cap); cap.connect(mute); mute.connect(ctx.destination);
    voiceStatus();
  } catch (e) { voiceError(voice.on ? 'microphone' : 'voice', e); }
}
// Timing the frames to the mixer (audio::clock; as `livingspace join`
// does). The host mixes on its own 20 ms clock, and a frame that lands just
// after a tick waits a whole frame for the next one. The host's pongs say
// how long until its mixer next ticks: from that and the ping's round trip
// the page places a send point on its own clock (performance.now()) so that
// a frame sent there lands MARGIN_US before a tick. Frames go the moment
// they are encoded; where the microphone's stream is cut into frames moves
// (recut below) so that they are encoded at the send points. The wait for
// the tick moves neither to the host nor into the page, and no timer of the
// page's busy thread stands between a frame and the socket.
const FRAME = 960, FRAME_US = 20000, MARGIN_US = VOICE_MARGIN_US, REALIGN_US = VOICE_REALIGN_US;
const mod = (a, n) => ((a % n) + n) % n;
// How far phase `to` lies from phase `from` the short way round a frame.
const phaseOffset = (from, to) => { const d = mod(to - from, FRAME_US); return d > FRAME_US / 2 ? d - FRAME_US : d; };
Object.assign(voice, { ping: null, nonce: 0, readies: [],
  clock: { phase: null, rtt_us: null, realigned: 0, recut: 0, ready_us: null, estimates: [] } });
export function voicePing() {
  talking();
  if (!open()) return;
  voice.nonce += 1; voice.ping = { nonce: voice.nonce, at: performance.now() };
  send({ ping: { nonce: voice.nonce } });
}
// A pong to our last ping: the send phase it implies (audio::clock::
// send_phase_us). Of the last few, the one with the shortest round trip
// counts (the least room for a lopsided one); the clock moves only when it
// is more than REALIGN_US off.
export function hostPong(p) {
  const s = voice.ping;
  if (!s || s.nonce !== p.nonce || !p.mixer_tick_in_us) return;
  voice.ping = null;
  const now = performance.now(), rtt = (now - s.at) * 1000, c = voice.clock;
  c.estimates.push({ rtt, phase: mod(now * 1000 + p.mixer_tick_in_us - rtt - MARGIN_US, FRAME_US) });
  if (c.estimates.length > 8) c.estimates.shift();
  const best = c.estimates.reduce((a, b) => (b.rtt < a.rtt ? b : a));
  c.rtt_us = Math.round(best.rtt);
  if (c.phase === null || Math.abs(phaseOffset(c.phase, best.phase)) > REALIGN_US) {
    if (c.phase !== null) c.realigned += 1;
    c.phase = best.phase; voice.readies = [];
  }
}
// Whether the encoder's packets go out: while joined, unless muted (T
// talks anyway). Told to the worker whenever it may change (the status
// line is written then) and with every ping.
function talking() {
  if (voice.enc) voice.enc.postMessage({ talk: open() && !!joined() && (!voice.muted || voice.ptt) });
}
// What the encoder's worker did with a frame: its stages' times, and the
// send point it went at.
function went(f) {
  stage('made', f.made * 1000); stage('cut', f.cut * 1000); stage('encoded', f.encoded * 1000);
  if (f.unmatched) voice.unmatched += 1;
  if (f.restamped) voice.restamped += 1;
  if (f.sent === null) return;
  stage('sent', f.sent * 1000);
  voice.sent += 1;
  if (f.silent) voice.silent += 1;
  const c = voice.clock;
  if (c.phase !== null) voice.readies.push(phaseOffset(c.phase, (f.sent - performance.timeOrigin) * 1000));
  if (voice.readies.length >= 100) recut();
}
// Every 100 frames: where the frames went against their send points (the
// median). More than RECUT_US off, and the frames are cut later in the
// microphone's stream by the difference (modulo a frame; the samples
// between are left out, once), so that they go at their points. The
// microphone's samples reach the audio thread in bursts (every 10 ms in
// Chromium), so when a frame is ready moves in steps: within RECUT_US of
// the aim is as near as it gets.
const RECUT_US = 5000;
function recut() {
  const r = voice.readies.sort((a, b) => a - b), median = r[r.length >> 1];
  voice.readies = []; voice.clock.ready_us = Math.round(median);
  if (Math.abs(median) > RECUT_US) {
    voice.cap.port.postMessage({ skip: mod(Math.round(-median * 48 / 1000), FRAME) });
    voice.clock.recut += 1;
  }
}
// A binary frame from the host: our mix (with who is in it, now and then).
export function heard(buf) {
  const f = readVoice(buf);
  if (!f) return;
  if (f.mix) voice.mix = f.mix;
  voice.received += 1;
  if (!voice.dec || voice.dec.state !== 'configured' || !f.packet.length) return;
  voice.dec.decode(new EncodedAudioChunk({ type: 'key', timestamp: Math.round(f.ticks * 1000 / 48), data: f.packet }));
}
function played(d) {
  const planes = [0, 1].map(c => {
    const a = new Float32Array(d.numberOfFrames);
    d.copyTo(a, { planeIndex: Math.min(c, d.numberOfChannels - 1), format: 'f32-planar' });
    return a;
  });
  d.close();
  voice.decoded += 1;
  voice.play.port.postMessage(planes, planes.map(p => p.buffer));
}
// What the speakers play now, RMS (for the curious, and the tests).
export function heardLevel() {
  if (!voice.meter) return 0;
  const a = new Float32Array(voice.meter.fftSize); voice.meter.getFloatTimeDomainData(a);
  return Math.sqrt(a.reduce((s, x) => s + x * x, 0) / a.length);
}
