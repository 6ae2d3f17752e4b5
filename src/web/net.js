// The page's connection to the host: the hello, JSON control messages both
// ways (pings answered here), binary voice frames as net::voice lays them
// out, and coming back as the same member when the connection drops. It
// knows nothing of the page: what arrives goes to the handlers app.js
// gives connect(). It uses protocol.js (written by the host) and nothing
// else.
//
// The socket itself lives in a worker of its own (SOCKET): what the page's
// thread sends and receives goes through it as messages, and voice frames
// can reach it on a port of their own (voicePort) without waiting for the
// page's thread, which a busy page (drawing, or starved of a core) holds
// up for tens of milliseconds at a time.
import { CLOSE, PROTOCOL, RECONNECT } from './protocol.js';

// The worker: {open: url, id} opens a socket (closing the last without a
// word), {send: text or ArrayBuffer} sends, {voice: port} takes frames
// from that port as they come; it posts {id, opened}, {id, data} and {id,
// closed: [code, reason]}, `id` naming the socket.
const SOCKET = `
let ws = null;
const live = () => ws && ws.readyState === 1;
onmessage = ({ data: m }) => {
  if (m.open) {
    if (ws) { ws.onclose = null; ws.close(${CLOSE.NORMAL}, 'rejoining'); }
    const me = m.id, s = ws = new WebSocket(m.open);
    s.binaryType = 'arraybuffer';
    s.onopen = () => postMessage({ id: me, opened: true });
    s.onclose = (e) => postMessage({ id: me, closed: [e.code, e.reason] });
    s.onmessage = (e) => postMessage({ id: me, data: e.data }, typeof e.data === 'string' ? [] : [e.data]);
  } else if (m.voice) m.voice.onmessage = (e) => { if (live()) ws.send(e.data); };
  else if (live()) ws.send(m.send);
};`;
const worker = new Worker(URL.createObjectURL(new Blob([SOCKET], { type: 'text/javascript' })));
// The socket now: its id, whether it is open, and its handlers.
let ws = null, sockets = 0;
worker.onmessage = ({ data: m }) => {
  if (!ws || m.id !== ws.id) return;
  if (m.opened) { ws.open = true; ws.onopen(); }
  else if (m.closed) { ws.open = false; ws.onclose({ code: m.closed[0], reason: m.closed[1] }); }
  else ws.onmessage({ data: m.data });
};
// A participant whose connection drops comes back as the same member: the
// host holds it for its resume window, and a hello with the welcome's
// resume token takes it back (seat, place and avatar id kept).
let resume = null, attempt = 0, retry = null;
// The session's moderator token, if this page moderates (`?moderator=`).
let moderator = null;
export function setModerator(token) { moderator = token || null; }

// Without a name the page watches (as viewer-N); with one it takes part.
// `on` has connecting(participant) (state to forget), message(msg, again)
// (every control message but pings and rejects; `again` on a reconnect),
// voice(ArrayBuffer) and status(text).
export function connect(name, token, on, again) {
  clearTimeout(retry);
  if (!again) { attempt = 0; resume = null; }
  const participant = !!name;
  on.connecting(participant);
  const back = again && resume ? resume.token : null;
  ws = { id: ++sockets, open: false };
  worker.postMessage({ open: socketUrl(location.href), id: ws.id });
  ws.onopen = () => send({ hello: {
    protocol: PROTOCOL, name: name || 'viewer-' + Math.floor(Math.random() * 1e6), token: token || null,
    encoding: 'json', watch: true, resume: back || null, moderator_token: participant ? moderator : null } });
  // A refusal's reason stays up when the host then closes.
  let refused = null;
  ws.onclose = (e) => {
    if (refused) return;
    // The network's fault (no close from the host, or dropped for silence
    // or for falling behind: net::close::reconnect): worth coming back
    // while the host holds us.
    const lost = RECONNECT.includes(e.code);
    if (lost && resume && participant && Date.now() - (resume.since ??= Date.now()) < resume.window) {
      const wait = 100 * 2 ** Math.min(attempt++, 4);
      on.status(`connection lost: reconnecting (attempt ${attempt})…`);
      retry = setTimeout(() => connect(name, token, on, true), wait);
      return;
    }
    on.status(`disconnected: ${e.reason || 'the host went away'}`);
  };
  ws.onmessage = (ev) => {
    if (typeof ev.data !== 'string') return on.voice(ev.data);
    const msg = JSON.parse(ev.data), kind = Object.keys(msg)[0], m = msg[kind];
    if (kind === 'reject') { refused = m.message; on.status(`refused: ${m.message}`); return; }
    if (kind === 'ping') return send({ pong: { nonce: m.nonce } });
    if (kind === 'welcome') {
      attempt = 0;
      resume = participant && m.resume_token ? { token: m.resume_token, window: m.resume_window_ms || 0 } : null;
    }
    on.message(msg, !!again);
  };
}

// The host's socket beside the page, whatever its address: `ws` resolved
// against the page's own URL (a page at https://h/prefix/ connects to
// wss://h/prefix/ws, one at http://h:8080/ to ws://h:8080/ws), secure when
// the page is (a browser refuses ws:// from an https page).
export function socketUrl(page) {
  const u = new URL('ws', page);
  u.protocol = u.protocol === 'https:' ? 'wss:' : 'ws:';
  u.search = ''; u.hash = '';
  return u.href;
}

// Whether the socket is open now.
export function open() { return !!ws && ws.open; }
export function send(msg) { if (open()) worker.postMessage({ send: JSON.stringify(msg) }); }
// A port whose messages (ArrayBuffers: binary frames) go to the socket as
// they come, whichever socket is open then (none: dropped), never through
// the page's thread.
export function voicePort() {
  const ch = new MessageChannel();
  worker.postMessage({ voice: ch.port2 }, [ch.port2]);
  return ch.port1;
}

// A voice frame (net::voice: kind 0x56, flags, stream, seq, 48 kHz
// timestamp, then the packet) with room for a packet of `bytes`, which
// the caller copies into `packet`.
export function voiceFrame(seq, ticks, bytes) {
  const frame = new Uint8Array(12 + bytes), v = new DataView(frame.buffer);
  frame[0] = 0x56; frame[1] = 0; v.setUint32(2, 0, true); v.setUint16(6, seq & 0xffff, true);
  v.setUint32(8, ticks >>> 0, true);
  return { frame, packet: frame.subarray(12) };
}

// A binary frame from the host: our mix, with who is in it now and then
// (`mix`: id and share of the energy, or null), its 48 kHz timestamp and
// the Opus packet (maybe empty); null if it is no voice frame.
export function readVoice(buf) {
  const b = new Uint8Array(buf);
  if (b.length < 13 || b[0] !== 0x56) return null;
  const v = new DataView(buf);
  let at = 12, mix = null;
  if (b[1] & 1) {
    const n = b[12]; mix = [];
    for (let i = 0; i < n; i++) mix.push({ id: Number(v.getBigUint64(13 + 9 * i, true)), share: b[13 + 9 * i + 8] / 255 });
    at = 13 + 9 * n;
  }
  return { mix, ticks: v.getUint32(8, true), packet: b.subarray(at) };
}
