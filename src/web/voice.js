// Voice: the microphone through WebCodecs' Opus encoder (48 kHz mono, 20 ms
// frames) sent as the same 'V' voice frames native clients send; the
// host's stereo mix for us decoded by WebCodecs and played through an
// AudioWorklet with a small buffer, the frames timed to the host's mixer.
// `voice` is the state (window.livingspace.voice); this module writes the
// #voice line and the mute button's label, and sends through net.js. Mute
// stops sending; app.js sets voice.ptt while T is held, which talks anyway.
import { open, readVoice, send, sendBinary, voiceFrame } from './net.js';
import { VOICE_MARGIN_US, VOICE_REALIGN_US } from './protocol.js';

const WORKLET = `
class Capture extends AudioWorkletProcessor {
  process(inputs) { const ch = inputs[0] && inputs[0][0]; if (ch) this.port.postMessage(ch.slice(0)); return true; }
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
export const voice = { on: false, muted: false, ptt: false, seq: 0, sent: 0, received: 0, decoded: 0, error: null, mix: [] };
export function voiceStatus() {
  const el = document.getElementById('voice');
  if (voice.error) el.textContent = `voice: ${voice.error}`;
  else if (!voice.on) el.textContent = 'voice: starting…';
  else if (!voice.enc) el.textContent = 'voice: listening (no microphone)';
  else el.textContent = voice.muted ? (voice.ptt ? 'voice: talking (T held)' : 'voice: muted; hold T to talk') : 'voice: live';
  document.getElementById('mute').textContent = voice.muted ? 'unmute' : 'mute';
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
    const enc = new AudioEncoder({ output: sendVoice, error: (e) => voiceError('encoding the microphone', e) });
    enc.configure({ codec: 'opus', sampleRate: 48000, numberOfChannels: 1, bitrate: 32000, opus: { frameDuration: 20000 } });
    voice.enc = enc; voice.pcm = new Float32Array(FRAME);
    const cap = new AudioWorkletNode(ctx, 'ls-capture', { numberOfOutputs: 1, outputChannelCount: [1] });
    cap.port.onmessage = (e) => capture(e.data);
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
// a frame sent there lands MARGIN_US before a tick. Encoded frames go at
// the send points, and the microphone's 20 ms frames are cut so that they
// are ready a little before them: the wait for the tick moves neither to
// the host nor into the page.
const FRAME = 960, FRAME_US = 20000, MARGIN_US = VOICE_MARGIN_US, REALIGN_US = VOICE_REALIGN_US;
// A frame ready this long after a send point still goes at once: it lands
// before the tick is due.
const LATE_US = MARGIN_US - 2000;
// How long before its send point a frame should be ready (the median): the
// encoder's output reaches the page's thread with a few milliseconds'
// jitter, more beside a busy page.
const READY_US = 4000;
const mod = (a, n) => ((a % n) + n) % n;
// How far phase `to` lies from phase `from` the short way round a frame.
const phaseOffset = (from, to) => { const d = mod(to - from, FRAME_US); return d > FRAME_US / 2 ? d - FRAME_US : d; };
Object.assign(voice, { out: [], slot: -Infinity, ping: null, nonce: 0, samples: 0, fill: 0, skip: 0, readies: [],
  clock: { phase: null, rtt_us: null, realigned: 0, recut: 0, ready_us: null, estimates: [] } });
export function voicePing() {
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
    c.phase = best.phase; voice.slot = -Infinity; voice.readies = [];
  }
}
// 128 samples from the microphone, cut into 20 ms frames: encoded unless
// muted (T talks anyway).
function capture(pcm) {
  voice.samples += pcm.length;
  let i = 0;
  // Samples left out once, to move where frames are cut (recut below).
  if (voice.skip > 0) { i = Math.min(voice.skip, pcm.length); voice.skip -= i; }
  while (i < pcm.length) {
    const n = Math.min(FRAME - voice.fill, pcm.length - i);
    voice.pcm.set(pcm.subarray(i, i + n), voice.fill);
    voice.fill += n; i += n;
    if (voice.fill < FRAME) break;
    voice.fill = 0;
    // The frame's first sample on the microphone's clock.
    const t = voice.samples - (pcm.length - i) - FRAME;
    if (!voice.enc || voice.enc.state !== 'configured' || (voice.muted && !voice.ptt)) continue;
    const d = new AudioData({ format: 'f32-planar', sampleRate: 48000, numberOfFrames: FRAME, numberOfChannels: 1, timestamp: Math.round(t * 1e6 / 48000), data: voice.pcm });
    voice.enc.encode(d); d.close();
  }
  pace();
}
function sendVoice(chunk) {
  if (!open() || !joined()) return;
  const { frame, packet } = voiceFrame(voice.seq, Math.round(chunk.timestamp * 48 / 1000), chunk.byteLength);
  chunk.copyTo(packet);
  voice.seq += 1;
  voice.out.push(frame);
  const c = voice.clock;
  if (c.phase !== null) voice.readies.push(phaseOffset(c.phase, performance.now() * 1000));
  if (voice.readies.length >= 100) recut();
  pace();
}
// Sends what is due: at each send point, every frame waiting (one, unless
// the last missed its point); a frame ready just after a point at which
// none went, at once; everything at once while the phase is not known.
// Runs on a timer, on every frame encoded and on every capture (timers are
// throttled in a hidden tab; the microphone's messages are not).
function pace() {
  clearTimeout(voice.paceTimer);
  const q = voice.out, c = voice.clock;
  if (!q.length) return;
  if (!open()) { q.length = 0; return; }
  const now = performance.now() * 1000;
  const k = c.phase === null ? Infinity : Math.floor((now - c.phase) / FRAME_US);
  if (c.phase === null || (k > voice.slot && now - c.phase - k * FRAME_US <= LATE_US)) {
    voice.slot = k;
    for (const b of q) { sendBinary(b.buffer); voice.sent += 1; }
    q.length = 0;
    return;
  }
  voice.paceTimer = setTimeout(pace, (c.phase + (k + 1) * FRAME_US - now) / 1000);
}
// Every 100 frames: where the frames were ready against their send points
// (the median). More than RECUT_US from READY_US before them, and the
// frames are cut later in the microphone's stream by the difference
// (modulo a frame; the samples between are left out, once), so that they
// come ready just before their points. The microphone's samples reach the
// page in bursts (every 10 ms in Chromium), so a frame's readiness moves
// in steps: within RECUT_US of the aim is as near as it gets.
const RECUT_US = 5000;
function recut() {
  const r = voice.readies.sort((a, b) => a - b), median = r[r.length >> 1];
  voice.readies = []; voice.clock.ready_us = Math.round(median);
  const off = -READY_US - median;
  if (Math.abs(off) > RECUT_US) { voice.skip += mod(Math.round(off * 48 / 1000), FRAME); voice.clock.recut += 1; }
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
