// Drawing the room: the zone projected onto a 2D canvas as the host
// streams it (floor, tables, chairs, boards with their buttons and
// strokes, every avatar as its joints from the pose frames, interpolated
// between frames, rings about whoever talks) and the top-down map; the
// camera (orbit, or following the own avatar) and what a pixel shows
// (pick). It reads the page's state (app.js's `st`) and window.livingspace's
// hideAvatars, and writes only its two canvases, st.gestures (expired ones
// dropped) and window.livingspace.talking. The joint table comes from
// protocol.js, which the host writes from world::body::Part.
import { JOINTS, PARENT } from './protocol.js';

const HEAD = JOINTS.indexOf('head');

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b, s = 1) => [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s];
function axes(c) {
  const cy = Math.cos(c.yaw), sy = Math.sin(c.yaw), cp = Math.cos(c.pitch), sp = Math.sin(c.pitch);
  const eye = [c.target[0] + c.dist * cp * sy, c.target[1] + c.dist * sp, c.target[2] + c.dist * cp * cy];
  const f = [-cp * sy, -sp, -cp * cy], r = [cy, 0, -sy], u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
  return { eye, f, r, u };
}
function rot(q, v) { // quaternion [x,y,z,w] applied to v
  const [x, y, z, w] = q, tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
  return [v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx];
}
const conj = (q) => [-q[0], -q[1], -q[2], q[3]];
// A board's buttons, as world::objects::Slideboard::button_world places them.
export function buttons(b) {
  const x = b.size[0] / 2 + 0.15, y = Math.min(1.3, b.bottom + b.size[1] / 2);
  const at = (l) => add(b.position, rot(b.orientation, l));
  return { next: at([x, y, 0.02]), prev: at([-x, y, 0.02]), clear: at([x, y + 0.25, 0.02]) };
}
// Where a ray meets a board's plane: the world point and board (u, v).
export function onBoard(b, { o, d }) {
  const n = rot(b.orientation, [0, 0, 1]), den = dot(d, n);
  if (Math.abs(den) < 1e-6) return null;
  const t = dot(sub(b.position, o), n) / den; if (t <= 0) return null;
  const p = add(o, d, t), l = rot(conj(b.orientation), sub(p, b.position));
  return { p, n, uv: [l[0] / b.size[0] + 0.5, (l[1] - b.bottom) / b.size[1]] };
}
// The middle of a chair's seat, in the world.
export function seatOf(c) { return add(c.position, rot(c.orientation, c.seat.centre.map(v => v * c.scale))); }
// The world point at a board's (u, v), on its face.
export const onBoardAt = (b, uv) => add(b.position, rot(b.orientation, [(uv[0] - 0.5) * b.size[0], b.bottom + uv[1] * b.size[1], 0]));

// The view of `st` on the page's canvases, drawn every animation frame.
export function makeView(st, ls) {
  const view = document.getElementById('view'), ctx = view.getContext('2d');
  const map = document.getElementById('map'), mctx = map.getContext('2d');
  // Camera: orbit about a target, or follow behind the own avatar (looking
  // where its head looks).
  function own() { return avatars().find(a => a.id === st.me); }
  function cameraNow() {
    if (!st.cam.follow) return st.cam;
    const a = own(); if (!a) return st.cam;
    const yaw = a.heading + Math.PI + st.look.yaw * Math.PI / 180;
    return { yaw, pitch: Math.min(1.2, Math.max(-0.3, 0.3 - st.look.pitch * Math.PI / 180)), dist: 3.2,
      target: [a.root[0], a.root[1] + 0.7, a.root[2]] };
  }
  let shot = st.cam;
  function project(p) {
    const { eye, f, r, u } = axes(shot), d = sub(p, eye), z = dot(d, f);
    if (z < 0.1) return null;
    const s = view.height / 1.2 / z;
    return [view.width / 2 + dot(d, r) * s, view.height / 2 - dot(d, u) * s];
  }
  // The ray from the eye through a pixel.
  function ray(x, y) {
    const { eye, f, r, u } = axes(shot), k = 1.2 / view.height;
    const d = add(add(f, r, (x - view.width / 2) * k), u, -(y - view.height / 2) * k), n = Math.hypot(...d);
    return { o: eye, d: d.map(v => v / n) };
  }
  function pick(x, y) {
    if (!st.room) return null;
    const r = ray(x, y);
    let best = null;
    const consider = (hit) => { if (hit && (!best || hit.t < best.t)) best = hit; };
    for (const [id, b] of Object.entries(st.room.boards)) {
      const h = onBoard(b, r); if (!h) continue;
      const t = dot(sub(h.p, r.o), r.d);
      for (const [name, pos] of Object.entries(buttons(b)))
        if (Math.hypot(...sub(h.p, pos)) < 0.15) consider({ t: t - 0.01, kind: 'sensor', sensor: `${id}.${name}`, point: h.p, normal: h.n });
      if (h.uv[0] >= 0 && h.uv[0] <= 1 && h.uv[1] >= 0 && h.uv[1] <= 1) consider({ t, kind: 'board', board: id, uv: h.uv });
    }
    for (const [id, s] of Object.entries(st.room.buttons || {})) {
      const toC = sub(s.position, r.o), t = dot(toC, r.d), miss = Math.hypot(...sub(toC, r.d.map(v => v * t)));
      if (t > 0 && miss < 0.15) consider({ t, kind: 'sensor', sensor: id, point: add(r.o, r.d, t), normal: s.normal });
    }
    for (const [id, c] of Object.entries(st.room.chairs)) {
      const centre = seatOf(c);
      const toC = sub(centre, r.o), t = dot(toC, r.d), miss = Math.hypot(...sub(toC, r.d.map(v => v * t)));
      if (t > 0 && miss < 0.4 * c.scale) consider({ t, kind: 'chair', chair: id });
    }
    return best;
  }

  function line(a, b, colour, width = 1) {
    const p = project(a), q = project(b); if (!p || !q) return;
    ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
  }
  function box(pos, q, centre, half, colour) {
    const c = []; for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) {
      c.push(add(pos, rot(q, [centre[0] + sx * half[0], centre[1] + sy * half[1], centre[2] + sz * half[2]])));
    }
    for (const [i, j] of [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]]) line(c[i], c[j], colour);
  }
  function avatars() {
    if (st.frames.length === 0) return [];
    const last = st.frames[st.frames.length - 1];
    if (st.frames.length < 2) return last.f.avatars;
    // Interpolate between the last two frames, one frame behind.
    const prev = st.frames[st.frames.length - 2], span = last.at - prev.at || 50;
    const u = Math.min(1, (performance.now() - last.at) / span);
    const before = new Map(prev.f.avatars.map(a => [a.id, a]));
    return last.f.avatars.map(a => {
      const b = before.get(a.id); if (!b) return a;
      const mix = (x, y) => x + (y - x) * u;
      const dh = Math.atan2(Math.sin(a.heading - b.heading), Math.cos(a.heading - b.heading));
      return { ...a, heading: b.heading + dh * u, root: a.root.map((v, i) => mix(b.root[i], v)), joints_mm: a.joints_mm.map((j, k) => j.map((v, i) => mix(b.joints_mm[k][i], v))) };
    });
  }
  function draw() {
    view.width = innerWidth; view.height = innerHeight;
    shot = cameraNow();
    ctx.fillStyle = '#11151c'; ctx.fillRect(0, 0, view.width, view.height);
    if (st.room) {
      const { min, max } = st.room.bounds;
      for (let x = Math.ceil(min[0]); x <= max[0]; x++) line([x, 0, min[1]], [x, 0, max[1]], '#2a3342');
      for (let z = Math.ceil(min[1]); z <= max[1]; z++) line([min[0], 0, z], [max[0], 0, z], '#2a3342');
      for (const t of Object.values(st.room.tables)) box(t.position, t.orientation, [0, t.size[1] / 2, 0], t.size.map(v => v / 2), '#b98');
      for (const [id, c] of Object.entries(st.room.chairs)) {
        const colour = st.room.seated[id] !== undefined ? '#e96' : '#8ab';
        for (const b of [c.seat, c.back, ...c.arms].filter(Boolean)) box(c.position, c.orientation, b.centre.map(v => v * c.scale), b.half_size.map(v => v * c.scale), colour);
      }
      for (const b of Object.values(st.room.boards)) {
        box(b.position, b.orientation, [0, b.bottom + b.size[1] / 2, 0], [b.size[0] / 2, b.size[1] / 2, 0.01], '#eee');
        const at = (p) => add(b.position, rot(b.orientation, [(p[0] - 0.5) * b.size[0], b.bottom + p[1] * b.size[1], 0.02]));
        for (const s of b.strokes[b.current]) for (let i = 1; i < s.points.length; i++)
          line(at(s.points[i - 1]), at(s.points[i]), `rgb(${s.colour.join(',')})`, 2);
        if (st.drag && st.drag.stroke) for (let i = 1; i < st.drag.stroke.points.length; i++)
          line(at(st.drag.stroke.points[i - 1]), at(st.drag.stroke.points[i]), '#f99', 2);
        for (const [name, p] of Object.entries(buttons(b))) {
          box(p, b.orientation, [0, 0, 0], [0.08, 0.08, 0.01], '#fd6');
          const q = project(add(p, [0, 0.12, 0]));
          if (q) { ctx.fillStyle = '#fd6'; ctx.font = '11px system-ui'; ctx.textAlign = 'center'; ctx.fillText(name, q[0], q[1]); }
        }
      }
      for (const s of Object.values(st.room.buttons || {})) box(s.position, [0, 0, 0, 1], [0, 0, 0], [0.06, 0.06, 0.06], '#fd6');
    }
    const now = performance.now();
    st.gestures = st.gestures.filter(g => now - g.at < 2500);
    const talking = new Map(st.frames.length ? (st.frames[st.frames.length - 1].f.speaking || []).map(s => [s.id, s.level]) : []);
    ls.talking = talking;
    for (const a of ls.hideAvatars ? [] : avatars()) {
      const j = a.joints_mm.map(v => [a.root[0] + v[0] / 1000, a.root[1] + v[1] / 1000, a.root[2] + v[2] / 1000]);
      for (let k = 1; k < j.length; k++) line(j[PARENT[k]], j[k], a.id === st.me ? '#fd6' : '#7cf', 3);
      if (a.beam) line(a.beam[0], a.beam[1], '#f44', 2);
      const head = project([j[HEAD][0], j[HEAD][1] + 0.3, j[HEAD][2]]);
      // Speaking: rings about the head, wider the louder (the mixer's level).
      const level = talking.get(a.id), face = project(j[HEAD]);
      if (level !== undefined && face && head) {
        const r = Math.max(4, Math.abs(head[1] - face[1]) * 0.6);
        ctx.strokeStyle = '#6f6'; ctx.lineWidth = 2;
        for (let k = 1; k <= 1 + Math.round(level / 85); k++) { ctx.beginPath(); ctx.arc(face[0], face[1], r * (0.7 + 0.35 * k), -0.6, 0.6); ctx.stroke(); }
      }
      if (head) {
        ctx.fillStyle = level !== undefined ? '#8f8' : '#fff'; ctx.font = '13px system-ui'; ctx.textAlign = 'center';
        const g = st.gestures.find(g => g.who === a.id);
        ctx.fillText((st.names.get(a.id) || `#${a.id}`) + (g ? ` — ${g.g}` : ''), head[0], head[1]);
      }
    }
    // Top-down map.
    mctx.clearRect(0, 0, 180, 180);
    if (st.room) {
      const { min, max } = st.room.bounds, sx = 170 / (max[0] - min[0]), sz = 170 / (max[1] - min[1]);
      const m = (p) => [5 + (p[0] - min[0]) * sx, 5 + (p[2] - min[1]) * sz];
      mctx.fillStyle = '#8ab'; for (const c of Object.values(st.room.chairs)) { const [x, y] = m(c.position); mctx.fillRect(x - 2, y - 2, 4, 4); }
      for (const a of avatars()) { const [x, y] = m(a.root); mctx.fillStyle = a.id === st.me ? '#fd6' : '#7cf'; mctx.beginPath(); mctx.arc(x, y, 4, 0, 7); mctx.fill(); }
    }
    requestAnimationFrame(draw);
  }
  requestAnimationFrame(draw);
  return { avatars, project, ray, pick };
}
