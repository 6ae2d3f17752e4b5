// The meeting on the page: the chat panel (every message shown as text,
// never as markup), the raised-hand button, the people list with each
// person's volume and ignore (kept by the host for this listener) and, for
// a moderator, their controls (mute, remove, next, lock, end), and marks
// over the avatars (a raised hand, muted, microphone off, ignored). Acts go
// out as meeting messages; what the host says of the meeting comes in
// through onMeeting(). It uses the `send` app.js hands it, the page's
// elements and, for the marks, the page's avatars and projection.

const el = (id) => document.getElementById(id);
let send = () => {}, notice = () => {}, seq = 0;
const pending = new Map();
// What the host has told us: the meeting's state, our mix, the chat.
const mt = { state: { hands: [], floor: null, moderators: [], muted: [], self_muted: [], locked: false, notice: null },
  mix: { volumes: [], ignored: [] }, chat: [], outcomes: [], me: null, names: new Map() };

// `sendMsg` sends a control message; `say` shows a refusal.
export function startMeeting(sendMsg, say) {
  send = sendMsg; notice = say;
  el('chatform').onsubmit = (e) => {
    e.preventDefault();
    const text = el('chattext').value, to = el('chatto').value;
    if (!text.trim()) return;
    act(to ? { tell: { to: Number(to), text } } : { say: { text } }, 'chat');
    el('chattext').value = '';
  };
  el('hand').onclick = (e) => { act({ hand: { up: !mt.state.hands.includes(mt.me) } }, 'hand'); e.target.blur(); };
  el('next').onclick = () => act('next', 'next');
  el('lock').onclick = () => act(mt.state.locked ? 'unlock' : 'lock', 'lock');
  el('end').onclick = () => act('end', 'end');
  return mt;
}

// Sends a meeting act; a refusal is shown with its reason.
export function act(a, what) {
  seq += 1; pending.set(seq, what);
  send({ meeting: { seq, act: a } });
}

// Our own microphone, as the others are shown it.
// Whether we ignore member `id` (the view greys its avatar).
export const isIgnored = (id) => mt.mix.ignored.includes(id);
export function selfMuted(muted) {
  if (mt.me !== null && mt.state.self_muted.includes(mt.me) !== muted) act({ self_mute: { muted } }, 'mute');
}

// A new welcome: who we are and who is here (the chat comes again after it).
export function welcomed(me, names) { mt.me = me; mt.names = names; mt.chat = []; el('chatlog').replaceChildren(); people(); }

export function onMeeting(kind, m) {
  if (kind === 'chat') {
    if (mt.chat.some(c => c.seq === m.seq)) return;
    mt.chat.push(m);
    const li = document.createElement('li');
    const who = document.createElement('b');
    who.textContent = m.to === null || m.to === undefined ? `${m.name}: ` : `${m.name} → ${mt.names.get(m.to) || m.to}: `;
    const text = document.createElement('span');
    // Text, never markup: a message of HTML is shown as written.
    text.textContent = m.text;
    li.append(who, text);
    if (m.to !== null && m.to !== undefined) li.className = 'private';
    el('chatlog').append(li);
    el('chatlog').scrollTop = el('chatlog').scrollHeight;
  } else if (kind === 'meeting') {
    mt.state = m;
    if (m.notice) el('meetingnote').textContent = m.notice;
    people();
  } else if (kind === 'mix') {
    mt.mix = m; people();
  } else if (kind === 'meeting_outcome') {
    const what = pending.get(m.seq) || 'that'; pending.delete(m.seq);
    const k = Object.keys(m.result)[0], v = m.result[k];
    mt.outcomes.push({ seq: m.seq, what, kind: k, ...v });
    if (k === 'refused') notice(`${what}: ${v.message}`);
  }
}

// The people list: each person with their marks (moderator, hand, muted),
// their volume and ignore in our mix, and a moderator's controls.
export function people() {
  const s = mt.state, list = el('people'), me = mt.me, moderator = s.moderators.includes(me);
  el('hand').textContent = s.hands.includes(me) ? 'lower hand' : 'raise hand';
  el('modacts').hidden = !moderator;
  el('lock').textContent = s.locked ? 'unlock' : 'lock';
  const to = el('chatto'), chosen = to.value;
  to.replaceChildren(new Option('everyone', ''));
  list.replaceChildren();
  for (const [id, name] of mt.names) {
    if (id === me) continue;
    to.append(new Option(`only ${name}`, String(id)));
    const li = document.createElement('li');
    li.dataset.id = String(id);
    const marks = [s.moderators.includes(id) ? 'moderator' : '', s.hands.includes(id) ? `hand #${s.hands.indexOf(id) + 1}` : '',
      s.floor === id ? 'has the floor' : '', s.muted.includes(id) ? 'muted by a moderator' : '', s.self_muted.includes(id) ? 'mic off' : '']
      .filter(Boolean).join(', ');
    const label = document.createElement('span');
    label.textContent = marks ? `${name} (${marks}) ` : `${name} `;
    const ignored = mt.mix.ignored.includes(id);
    if (ignored) li.className = 'ignored';
    const vol = document.createElement('input');
    Object.assign(vol, { type: 'range', min: 0, max: 200, step: 5, className: 'volume', title: 'volume for you' });
    const set = mt.mix.volumes.find(([who]) => who === id);
    vol.value = set ? String(set[1]) : '100';
    vol.onchange = () => act({ volume: { who: id, percent: Number(vol.value) } }, `volume of ${name}`);
    const ign = button(ignored ? 'hear' : 'ignore', () => act(ignored ? { unignore: { who: id } } : { ignore: { who: id } }, `ignore ${name}`));
    ign.className = 'ignore';
    li.append(label, vol, ign);
    if (moderator) {
      const muted = s.muted.includes(id);
      const mb = button(muted ? 'unmute' : 'mute', () => act(muted ? { unmute: { who: id } } : { mute: { who: id } }, `mute ${name}`));
      mb.className = 'modmute';
      const rb = button('remove', () => {
        const reason = prompt(`Remove ${name}: the reason they are shown`, '');
        if (reason !== null) act({ remove: { who: id, reason } }, `remove ${name}`);
      });
      li.append(mb, rb);
    }
    list.append(li);
  }
  to.value = [...to.options].some(o => o.value === chosen) ? chosen : '';
}

function button(text, onclick) {
  const b = document.createElement('button');
  b.textContent = text; b.onclick = onclick;
  return b;
}

// Marks over each avatar's head, in HTML over the view (the view draws the
// bodies; this draws only what the meeting says of them): a raised hand,
// muted by a moderator, microphone off, ignored by us (its mark greyed).
// `ls` is the page's state (its avatars and its projection to the screen).
export function showMarks(ls) {
  const layer = el('marks'), shown = new Map();
  function frame() {
    const s = mt.state, seen = new Set();
    for (const a of (ls.avatars && !ls.hideAvatars ? ls.avatars() : [])) {
      const marks = [s.hands.includes(a.id) ? '✋' : '', s.floor === a.id ? 'has the floor' : '',
        s.muted.includes(a.id) ? 'muted' : '', s.self_muted.includes(a.id) ? 'mic off' : '',
        mt.mix.ignored.includes(a.id) ? 'ignored' : ''].filter(Boolean).join(' · ');
      const top = a.joints_mm.reduce((m, j) => Math.max(m, j[1]), 0) / 1000;
      const p = marks && ls.project ? ls.project([a.root[0], a.root[1] + top + 0.45, a.root[2]]) : null;
      if (!p) continue;
      let d = shown.get(a.id);
      if (!d) { d = document.createElement('div'); d.className = 'mark'; layer.append(d); shown.set(a.id, d); }
      d.textContent = marks;
      d.classList.toggle('ignored', mt.mix.ignored.includes(a.id));
      d.style.left = `${p[0]}px`; d.style.top = `${p[1]}px`;
      seen.add(a.id);
    }
    for (const [id, d] of shown) if (!seen.has(id)) { d.remove(); shown.delete(id); }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);
}
