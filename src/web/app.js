// The page: the zone as the host animates it, and taking part from it. The
// page does no animation of its own: it draws the joints the host streams
// (pose frames, 20 a second), interpolated between frames. A participant
// sends its keys and head look (input messages), never positions: the host
// runs its pilot. Clicks and drawing send the shared objects' intents.
//
// app.js wires the parts: the join form, buttons, keys and mouse, intents
// and their outcomes, the room as the host's messages change it, and
// window.livingspace (the page's state for tests and the curious,
// read-only). net.js talks to the host, voice.js to the microphone and
// speakers, view.js draws in 3D (room.js the room, bodies.js the members),
// meeting.js runs the chat, hands, people and moderation; protocol.js is
// written by the host from its Rust constants (actors::page), so nothing
// here copies them by hand.
import { connect, send, setModerator } from './net.js';
import { isIgnored, onMeeting, people as meetingPeople, selfMuted, showMarks, startMeeting, welcomed } from './meeting.js';
import { makeView } from './view.js';
import { onBoard, seatOf, buttons, onBoardAt, placeAt, placeKind } from './room.js';
import { JOINTS } from './protocol.js';
import { heard, heardLevel, hostPong, startVoice, voice, voicePing, voiceStatus } from './voice.js';

const params = new URLSearchParams(location.search);
// What the host has told us, and the camera: app.js writes it, view.js
// draws it (and drops old gestures).
const st = { ignored: isIgnored, room: null, me: null, participant: false, names: new Map(), avatarOf: new Map(), frames: [], gestures: [], drag: null,
  cam: { yaw: 0.6, pitch: 0.45, dist: 11, target: [0, 0.8, -1], follow: false }, look: { yaw: 0, pitch: 0 } };
let keys = {}, seq = 0, pending = new Map();
// For tests and the curious: the page's state, read-only.
const ls = window.livingspace = { outcomes: [], hideAvatars: false, joined: false, place: null, talking: new Map(), me: () => st.me, room: () => st.room, names: () => st.names,
  frames: () => st.frames };
// The acoustic place one stands in (the host mixes by the same rule),
// told as it changes: from the host's frames as they come, so it is said
// whether or not the view is drawing.
function placeFrom(frame) {
  const mine = (frame.avatars || []).find(a => a.id === st.me);
  if (!mine || !st.room) return;
  const p = placeAt(st.room, mine.root[0], mine.root[2]);
  if (st.place !== undefined && (p && p.id) === (st.place && st.place.id)) return;
  st.place = p;
  ls.place = p ? p.id : null;
  document.getElementById('place').textContent = p ? `you are in ${p.id} (${placeKind(p)})` : 'you are in no place';
}
const drawn = makeView(st, ls);
Object.assign(ls, { avatars: drawn.avatars, project: drawn.project, buttons, cam: st.cam, seatOf, onBoardAt, pick: drawn.pick,
  // The 3D view: a joint as drawn (its bone's world position), each
  // member's body, what a board's texture shows, drawing a frame now (so
  // the canvas can be read in the same task), that frame's pixels, and
  // frame times.
  joints: JOINTS, joint: drawn.joint, bodies: drawn.bodies, board: drawn.board, render: drawn.render,
  pixels: drawn.pixels, frameTimes: () => drawn.times });

document.getElementById('name').value = params.get('name') || '';
document.getElementById('token').value = params.get('token') || '';
document.getElementById('moderator').value = params.get('moderator') || '';
setModerator(params.get('moderator'));
document.getElementById('join').onsubmit = (e) => {
  e.preventDefault();
  const name = document.getElementById('name').value.trim();
  setModerator(document.getElementById('moderator').value || null);
  if (name) connect(name, document.getElementById('token').value || null, on);
};
ls.meeting = startMeeting(send, notice);
showMarks(ls);
ls.reconnects = 0; ls.resumed = false;
ls.voice = voice; ls.heardLevel = heardLevel;
// What net.js hands on: a new connection forgets the last one's state.
const on = {
  connecting(participant) { st.participant = participant; st.me = null; st.place = undefined; ls.joined = false; st.frames = []; },
  message: control, voice: heard, status,
};
connect(params.get('name'), params.get('token'), on);
function control(msg, again) {
  const kind = Object.keys(msg)[0], m = msg[kind];
  if (kind === 'welcome') {
    if (again) ls.reconnects += 1;
    ls.resumed = !!m.resumed;
    st.me = m.you; st.room = m.room; st.resumeToken = m.resume_token; st.names = new Map(m.members.map(x => [x.id, x.name])); st.names.set(st.me, m.name);
    // The page wears the default avatar.
    st.avatarOf = new Map(m.members.map(x => [x.id, x.avatar || null])); st.avatarOf.set(st.me, null);
    welcomed(st.me, st.names);
    document.getElementById('meeting').hidden = !st.participant;
    status(st.participant ? `${m.resumed ? 'back' : 'joined'} as ${m.name}` : `watching as ${m.name}`); people(); slide();
    document.getElementById('acts').hidden = !st.participant;
    document.getElementById('join').hidden = st.participant;
    document.getElementById('help').textContent = st.participant
      ? 'W/S or ↑/↓ walk, A/D or ←/→ turn, Q/E step aside, Shift runs; drag looks (orbit camera: drag orbits); click a board button or a chair; draw on the board'
      : 'drag to orbit, wheel to zoom';
    // A new connection may reach another host's mixer (a cluster's).
    voice.clock.estimates = []; voicePing();
    if (st.participant) { st.cam.follow = true; camButton(); sendInput(); startVoice(() => st.me); }
    ls.joined = true;
  }
  else if (kind === 'member_joined') { st.names.set(m.id, m.name); st.avatarOf.set(m.id, m.avatar || null); people(); }
  else if (kind === 'member_left') { st.names.delete(m.id); st.avatarOf.delete(m.id); people(); }
  else if (kind === 'pong') hostPong(m);
  else if (kind === 'poses') { st.frames.push({ at: performance.now(), f: m }); if (st.frames.length > 3) st.frames.shift(); placeFrom(m); }
  else if (kind === 'changed') apply(m);
  else if (kind === 'outcome') outcome(m);
  else if (kind === 'error') notice(`the host says: ${m.message}`);
  else if (['chat', 'meeting', 'mix', 'meeting_outcome'].includes(kind)) onMeeting(kind, m);
}
function status(t) { document.getElementById('status').textContent = t; }
function esc(t) { return String(t).replace(/[<&>]/g, c => ({ '<': '&lt;', '&': '&amp;', '>': '&gt;' }[c])); }
function people() { meetingPeople(); }
let noticeTimer = null;
function notice(t) {
  const el = document.getElementById('notice');
  el.textContent = t; el.style.display = 'block';
  clearTimeout(noticeTimer); noticeTimer = setTimeout(() => el.style.display = 'none', 5000);
}
function apply(a) {
  const c = a.change, kind = Object.keys(c)[0], v = c[kind];
  const b = st.room && v.board && st.room.boards[v.board];
  if (kind === 'slide' && b) b.current = v.index;
  if (kind === 'stroke' && b) b.strokes[v.slide].push(v.stroke);
  if (kind === 'cleared' && b) b.strokes[v.slide] = [];
  if (kind === 'deck' && b) { b.slides = v.slides; b.current = 0; b.strokes = v.slides.map(() => []); }
  if (kind === 'cleared_own' && b) b.strokes[v.slide] = b.strokes[v.slide].filter(s => s.author !== v.author);
  if (kind === 'sat') st.room.seated[v.chair] = v.who;
  if (kind === 'stood') delete st.room.seated[v.chair];
  if (st.room) st.room.versions[a.object] = a.version;
  if (a.gesture) st.gestures.push({ at: performance.now(), who: a.actor, g: Object.keys(a.gesture)[0], obj: a.object });
  slide();
}
function slide() {
  const el = document.getElementById('slide');
  if (!st.room) return;
  const b = Object.values(st.room.boards)[0];
  if (!b) { el.style.display = 'none'; return; }
  // The slide itself is drawn on the board; here its title, and its
  // bullets (or its image) too when there is no 3D view to show them.
  const s = b.slides[b.current];
  const flat = s.image ? `<img src="slides/${esc(s.image)}" alt="${esc(s.title)}" style="max-width:100%">` : `<ul>${(s.bullets || []).map(x => `<li>${esc(x)}</li>`).join('')}</ul>`;
  el.innerHTML = `<h2>${esc(s.title)}</h2>` + (ls.webgl ? '' : flat) +
    `<small>slide ${b.current + 1} of ${b.slides.length}, ${b.strokes[b.current].length} stroke(s)</small>`;
}

// Intents: each numbered, its outcome shown when refused.
function intent(i, what) {
  if (!st.participant || !st.me) return;
  seq += 1; pending.set(seq, what);
  send({ intent: { seq, intent: i } });
}
function outcome(o) {
  const what = pending.get(o.seq) || 'that'; pending.delete(o.seq);
  const kind = Object.keys(o.outcome)[0], v = o.outcome[kind];
  ls.outcomes.push({ seq: o.seq, what, kind, ...v });
  if (kind === 'refused') notice(`${what}: ${v.message}`);
}
document.getElementById('wave').onclick = () => intent({ express: { gesture: 'wave' } }, 'wave');
document.getElementById('nod').onclick = () => intent({ express: { gesture: 'nod' } }, 'nod');
document.getElementById('sit').onclick = () => {
  const mine = st.room && Object.entries(st.room.seated).find(([, who]) => who === st.me);
  intent(mine ? 'stand' : { sit: { chair: null } }, mine ? 'stand' : 'sit');
};
function camButton() { document.getElementById('camera').textContent = st.cam.follow ? 'orbit camera' : 'follow camera'; }
document.getElementById('camera').onclick = (e) => { st.cam.follow = !st.cam.follow; camButton(); e.target.blur(); };

// Keys and look: sent as they change (the host runs the pilot from them).
const KEYMAP = { KeyW: 'forward', ArrowUp: 'forward', KeyS: 'back', ArrowDown: 'back', KeyA: 'turn_left', ArrowLeft: 'turn_left',
  KeyD: 'turn_right', ArrowRight: 'turn_right', KeyQ: 'step_left', KeyE: 'step_right', ShiftLeft: 'run', ShiftRight: 'run' };
function sendInput() {
  if (!st.participant || !st.me) return;
  const k = {}; for (const v of Object.values(KEYMAP)) k[v] = false;
  for (const [code, down] of Object.entries(keys)) if (down && KEYMAP[code]) k[KEYMAP[code]] = true;
  send({ input: { keys: k, look_yaw_deg: st.look.yaw, look_pitch_deg: st.look.pitch } });
}
// Muted (and not holding T) is shown to the others.
function micShown() { selfMuted(voice.muted && !voice.ptt); }
document.getElementById('mute').onclick = (e) => { voice.muted = !voice.muted; voiceStatus(); micShown(); e.target.blur(); };
// Holding T talks while muted.
const PTT_KEY = 'KeyT';
function typing(e) { return e.target instanceof HTMLInputElement; }
window.addEventListener('keydown', (e) => {
  if (!typing(e) && e.code === PTT_KEY && !e.repeat) { voice.ptt = true; voiceStatus(); micShown(); }
  if (typing(e) || !KEYMAP[e.code]) return;
  e.preventDefault();
  if (!keys[e.code]) { keys[e.code] = true; sendInput(); }
});
window.addEventListener('keyup', (e) => {
  if (e.code === PTT_KEY && voice.ptt) { voice.ptt = false; voiceStatus(); micShown(); }
  if (!KEYMAP[e.code]) return;
  if (keys[e.code]) { keys[e.code] = false; sendInput(); }
});
window.addEventListener('blur', () => { keys = {}; voice.ptt = false; sendInput(); voiceStatus(); });
let lookSent = 0, lookTimer = null;
function lookChanged() {
  // At most ten looks a second; the last one always goes.
  const wait = 100 - (performance.now() - lookSent);
  clearTimeout(lookTimer);
  if (wait <= 0) { lookSent = performance.now(); sendInput(); }
  else lookTimer = setTimeout(lookChanged, wait);
}

function click(hit) {
  if (!hit) return;
  if (hit.kind === 'sensor') intent({ touch: { sensor: hit.sensor, point: hit.point, normal: hit.normal } }, hit.sensor);
  if (hit.kind === 'chair') {
    if (st.room.seated[hit.chair] === st.me) intent('stand', 'stand');
    else intent({ sit: { chair: hit.chair } }, `sit on ${hit.chair}`);
  }
}

// The mouse: a press that does not move is a click; a drag that starts on
// the board draws a stroke; any other drag looks (follow) or orbits.
const view = document.getElementById('view');
view.addEventListener('mousedown', (e) => {
  const hit = st.participant ? drawn.pick(e.clientX, e.clientY) : null;
  st.drag = { x: e.clientX, y: e.clientY, moved: false, hit, stroke: hit && hit.kind === 'board' ? { board: hit.board, points: [hit.uv] } : null };
});
window.addEventListener('mouseup', (e) => {
  if (!st.drag) return;
  const d = st.drag; st.drag = null;
  if (!d.moved) return click(d.hit);
  if (d.stroke && d.stroke.points.length >= 2) {
    intent({ stroke: { board: d.stroke.board, points: d.stroke.points.slice(0, 2048), colour: [220, 40, 40], width: 0.01 } }, 'drawing');
    ls.strokeSent = d.stroke.points.length;
  }
});
window.addEventListener('mousemove', (e) => {
  if (!st.drag) return;
  const dx = e.clientX - st.drag.x, dy = e.clientY - st.drag.y;
  if (!st.drag.moved && Math.hypot(dx, dy) < 4) return;
  st.drag.moved = true;
  if (st.drag.stroke) {
    const b = st.room.boards[st.drag.stroke.board], h = onBoard(b, drawn.ray(e.clientX, e.clientY));
    if (h) {
      const last = st.drag.stroke.points[st.drag.stroke.points.length - 1], uv = h.uv.map(v => Math.min(1, Math.max(0, v)));
      if (Math.hypot(uv[0] - last[0], uv[1] - last[1]) > 0.004) st.drag.stroke.points.push(uv);
    }
  } else if (st.cam.follow && st.participant) {
    st.look.yaw = Math.min(80, Math.max(-80, st.look.yaw - dx * 0.3));
    st.look.pitch = Math.min(60, Math.max(-60, st.look.pitch - dy * 0.3));
    lookChanged();
  } else {
    st.cam.yaw -= dx * 0.005; st.cam.pitch = Math.min(1.4, Math.max(0.05, st.cam.pitch + dy * 0.005));
  }
  st.drag.x = e.clientX; st.drag.y = e.clientY;
});
view.addEventListener('wheel', (e) => { st.cam.dist = Math.min(40, Math.max(2, st.cam.dist * Math.exp(e.deltaY * 0.001))); e.preventDefault(); }, { passive: false });

// Slides from files: images (or a folder of them) dropped on the board are
// uploaded one by one (POST slides, the welcome's resume token showing
// whose they are; the host checks each and answers with its hash), in the
// order of their names, then become the board's deck (one intent, applied
// in the board's order). A refusal names the file and the host's reason.
const IMAGE = /\.(png|jpe?g)$/i;
async function dropped(items) {
  const files = [];
  const walk = async (entry) => {
    if (entry.isFile) files.push(await new Promise((ok, no) => entry.file(ok, no)));
    else if (entry.isDirectory) {
      const reader = entry.createReader();
      for (;;) {
        const batch = await new Promise((ok, no) => reader.readEntries(ok, no));
        if (!batch.length) break;
        for (const e of batch) await walk(e);
      }
    }
  };
  // Taken from the items at once (they empty once the drop event is
  // over): a folder's entry to walk, else the file itself.
  const picked = items.filter(i => i.kind === 'file').map(i => ({ entry: i.webkitGetAsEntry ? i.webkitGetAsEntry() : null, file: i.getAsFile() }));
  for (const p of picked) { if (p.entry) await walk(p.entry); else if (p.file) files.push(p.file); }
  return files.filter(f => IMAGE.test(f.name)).sort((a, b) => a.name.localeCompare(b.name, undefined, { numeric: true }));
}
export async function uploadDeck(board, files) {
  if (!st.participant || !st.resumeToken) { notice('join first to bring slides'); return null; }
  if (!files.length) { notice('no PNG or JPEG files among those dropped'); return null; }
  const slides = [];
  for (const f of files) {
    notice(`uploading ${f.name} (${slides.length + 1} of ${files.length})`);
    const r = await fetch('slides', { method: 'POST', headers: { authorization: `Bearer ${st.resumeToken}` }, body: f });
    const text = await r.text();
    if (!r.ok) { notice(`${f.name}: ${text.trim()}`); ls.uploads.push({ file: f.name, status: r.status, text }); return null; }
    const a = JSON.parse(text);
    ls.uploads.push({ file: f.name, status: r.status, hash: a.hash });
    slides.push({ title: f.name.replace(/\.[^.]*$/, ''), bullets: [], image: a.hash });
  }
  intent({ deck: { board, slides } }, `the deck of ${slides.length} slide(s)`);
  return slides;
}
ls.uploads = []; ls.uploadDeck = uploadDeck;
view.addEventListener('dragover', (e) => { e.preventDefault(); e.dataTransfer.dropEffect = 'copy'; });
view.addEventListener('drop', async (e) => {
  e.preventDefault();
  const hit = drawn.pick(e.clientX, e.clientY), boards = st.room ? Object.keys(st.room.boards) : [];
  const board = hit && hit.kind === 'board' ? hit.board : boards[0];
  if (!board) return notice('this room has no board to show slides on');
  uploadDeck(board, await dropped([...e.dataTransfer.items]));
});
