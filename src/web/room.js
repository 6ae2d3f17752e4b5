// The room as solids: the floor, tables, chairs, slideboards and free
// buttons the host's welcome describes (the world file's sizes), built as
// lit three.js meshes and kept as the room's state changes (who sits where,
// the slide shown, its strokes). The current slide is drawn ON its board: a
// canvas texture with the title, the bullets and the strokes (and the one
// being drawn), or the slide's image (fetched from slides/HASH) under the
// strokes; the board's buttons are pads beside it. Also the room's
// geometry the page shares (where a board's buttons are, where a ray meets
// a board, a chair's seat), as world::objects places them; and the acoustic
// places (world::places) drawn on the floor, with which one holds a point
// (placeAt, the host's rule: the first whose shape holds it). It touches only
// the meshes, canvases and textures it makes, in the group it hands back.
import * as THREE from 'three';
import { mergeGeometries } from 'three/addons/utils/BufferGeometryUtils.js';
import { label } from './labels.js';

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b, s = 1) => [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s];
export function rot(q, v) { // quaternion [x,y,z,w] applied to v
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
// Where a ray ({o, d}) meets a board's plane: the world point and board (u, v).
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

const FREE = 0x8fa8bb, TAKEN = 0xe0905a, PAD = 0xf2c94c;
// The board's texture: pixels across, and the type in metres on the board
// (a title 0.16 m tall is some 18 px at 6 m in the page's default view).
const TEXTURE_W = 2048, TITLE_M = 0.16, BULLET_M = 0.1, MARGIN_M = 0.08;

// The room's fixed parts (tables, chair legs, board frames and posts) are
// merged into one mesh coloured per vertex, and each chair's boxes into
// one: a software renderer pays for every draw call.
const lit = (opts) => new THREE.MeshLambertMaterial(opts);
function shaded(mesh) { mesh.castShadow = true; mesh.receiveShadow = true; return mesh; }
// Collects boxes (centre, half sizes, colour) under a placement, in the
// world, to be merged.
function pieces() {
  const list = [];
  const m4 = new THREE.Matrix4(), local = new THREE.Matrix4();
  return {
    box(centre, half, colour, position = [0, 0, 0], orientation = [0, 0, 0, 1]) {
      const g = new THREE.BoxGeometry(half[0] * 2, half[1] * 2, half[2] * 2);
      m4.compose(new THREE.Vector3(...position), new THREE.Quaternion(...orientation), new THREE.Vector3(1, 1, 1));
      g.applyMatrix4(m4.multiply(local.makeTranslation(centre[0], centre[1], centre[2])));
      const c = new THREE.Color(colour), n = g.attributes.position.count, rgb = new Float32Array(n * 3);
      for (let i = 0; i < n; i++) rgb.set([c.r, c.g, c.b], i * 3);
      g.setAttribute('color', new THREE.BufferAttribute(rgb, 3));
      list.push(g);
    },
    mesh(material) {
      if (!list.length) return null;
      const mesh = shaded(new THREE.Mesh(mergeGeometries(list), material));
      list.forEach(g => g.dispose());
      return mesh;
    },
  };
}
function tag(obj, data) { obj.traverse(o => { o.userData.pick = data; }); return obj; }

// A table: a top and four legs inside its footprint.
function table(t, out) {
  const [w, h, d] = t.size, top = 0.05, leg = 0.05;
  out.box([0, h - top / 2, 0], [w / 2, top / 2, d / 2], 0xa27a55, t.position, t.orientation);
  for (const sx of [-1, 1]) for (const sz of [-1, 1])
    out.box([sx * (w / 2 - 0.1), (h - top) / 2, sz * (d / 2 - 0.1)], [leg / 2, (h - top) / 2, leg / 2], 0x5b4636, t.position, t.orientation);
}

// A chair: its seat, back and arms (the world file's boxes, scaled) as one
// mesh whose colour says whether someone sits on it, on four legs (with
// the room's fixed parts).
function chair(id, c, fixed) {
  const own = pieces(), s = c.scale;
  for (const b of [c.seat, c.back, ...c.arms].filter(Boolean))
    own.box(b.centre.map(v => v * s), b.half_size.map(v => v * s), 0xffffff);
  const seat = c.seat, low = (seat.centre[1] - seat.half_size[1]) * s;
  for (const sx of [-1, 1]) for (const sz of [-1, 1]) {
    const x = (seat.centre[0] + sx * (seat.half_size[0] - 0.03)) * s, z = (seat.centre[2] + sz * (seat.half_size[2] - 0.03)) * s;
    fixed.box([x, low / 2, z], [0.02, low / 2, 0.02], 0x39434f, c.position, c.orientation);
  }
  const mesh = place(own.mesh(lit({ color: FREE, vertexColors: true })), c.position, c.orientation);
  return tag(mesh, { kind: 'chair', chair: id });
}
function place(obj, position, orientation) {
  obj.position.set(...position);
  obj.quaternion.set(...orientation);
  return obj;
}

// Wraps `text` to lines no wider than `width` pixels in `g`'s font.
function wrap(g, text, width) {
  const lines = []; let line = '';
  for (const word of String(text).split(/\s+/)) {
    const next = line ? `${line} ${word}` : word;
    if (g.measureText(next).width > width && line) { lines.push(line); line = word; } else line = next;
  }
  if (line) lines.push(line);
  return lines;
}

// A slideboard: a framed face showing the current slide as a canvas
// texture, on two posts (with the room's fixed parts), and its buttons as
// pads (one mesh; a hit is the pad nearest) with their names over them.
function board(id, b, anisotropy, fixed) {
  const [w, h] = b.size;
  const canvas = document.createElement('canvas');
  canvas.width = TEXTURE_W; canvas.height = Math.round(TEXTURE_W * h / w);
  const texture = new THREE.CanvasTexture(canvas);
  texture.colorSpace = THREE.SRGBColorSpace; texture.anisotropy = anisotropy;
  const face = new THREE.Mesh(new THREE.PlaneGeometry(w, h), lit({ map: texture, emissive: 0xffffff, emissiveMap: texture, emissiveIntensity: 0.45 }));
  face.receiveShadow = true;
  place(face, rot(b.orientation, [0, b.bottom + h / 2, 0.006]).map((v, i) => v + b.position[i]), b.orientation);
  tag(face, { kind: 'board', board: id });
  fixed.box([0, b.bottom + h / 2, -0.02], [w / 2 + 0.05, h / 2 + 0.05, 0.025], 0x3b4350, b.position, b.orientation);
  for (const sx of [-1, 1]) fixed.box([sx * (w / 2 - 0.2), b.bottom / 2, -0.05], [0.03, b.bottom / 2, 0.03], 0x3b4350, b.position, b.orientation);
  const at = buttons(b), pad = pieces(), labels = new THREE.Group();
  for (const [name, p] of Object.entries(at)) {
    pad.box([0, 0, -0.005], [0.08, 0.08, 0.015], PAD, p, b.orientation);
    const l = label(name, { height: 0.09, colour: '#fd6' }); l.position.set(p[0], p[1] + 0.14, p[2]); labels.add(l);
  }
  const pads = pad.mesh(lit({ vertexColors: true, emissive: PAD, emissiveIntensity: 0.25 }));
  pads.userData.pick = { kind: 'pad', board: id, normal: rot(b.orientation, [0, 0, 1]), at };
  return { face, pads, labels, canvas, texture, key: null, drawn: null };
}

// Slide images by hash, fetched from the host (slides/HASH, relative like
// every fetch of the page) once each; `loads` counts those that arrived
// (or failed), so the boards showing them are drawn again.
const images = new Map();
let loads = 0;
function slideImage(hash) {
  let e = images.get(hash);
  if (!e) {
    e = { img: new Image(), state: 'loading' };
    e.img.onload = () => { e.state = 'ok'; loads += 1; };
    e.img.onerror = () => { e.state = 'failed'; loads += 1; };
    e.img.src = `slides/${hash}`;
    images.set(hash, e);
  }
  return e;
}

// Draws image `e` as large as it fits in the canvas, centred; false until
// it has loaded.
function drawImage(g, c, e) {
  if (e.state !== 'ok') return false;
  const k = Math.min(c.width / e.img.naturalWidth, c.height / e.img.naturalHeight);
  const w = e.img.naturalWidth * k, h = e.img.naturalHeight * k;
  g.drawImage(e.img, (c.width - w) / 2, (c.height - h) / 2, w, h);
  return true;
}

// Draws board `b`'s current slide (and `drawing`, the stroke being made,
// in board (u, v)) onto its canvas; what it drew, for the tests.
function drawSlide(view, b, drawing) {
  const c = view.canvas, g = c.getContext('2d'), px = c.width / b.size[0];
  const s = b.slides[b.current] || { title: '', bullets: [] };
  g.fillStyle = '#f7f6f0'; g.fillRect(0, 0, c.width, c.height);
  const margin = MARGIN_M * px, titlePx = TITLE_M * px, bulletPx = BULLET_M * px;
  const pic = s.image ? slideImage(s.image) : null;
  const shown = !!pic && drawImage(g, c, pic);
  g.fillStyle = '#14202e'; g.textBaseline = 'top';
  g.font = `700 ${titlePx}px system-ui, sans-serif`;
  // An image slide shows its image alone; its title while it loads (or
  // if it cannot be had).
  const title = shown ? [] : wrap(g, pic ? `${s.title} (${pic.state === 'failed' ? 'image not found' : 'loading…'})` : s.title, c.width - 2 * margin);
  let y = margin;
  const titleTop = y;
  for (const line of title) { g.fillText(line, margin, y); y += titlePx * 1.15; }
  const titleBottom = y;
  if (!shown) { g.fillStyle = '#2e6da4'; g.fillRect(margin, y, c.width - 2 * margin, px * 0.012); }
  y += bulletPx * 0.6;
  g.fillStyle = '#1d2733'; g.font = `400 ${bulletPx}px system-ui, sans-serif`;
  const bullets = [];
  for (const text of shown ? [] : s.bullets || []) {
    const lines = wrap(g, text, c.width - 2 * margin - bulletPx * 1.2);
    lines.forEach((line, i) => {
      if (i === 0) { g.beginPath(); g.arc(margin + bulletPx * 0.35, y + bulletPx * 0.55, bulletPx * 0.16, 0, 7); g.fill(); }
      g.fillText(line, margin + bulletPx * 1.2, y); y += bulletPx * 1.25;
    });
    bullets.push(text);
    y += bulletPx * 0.3;
  }
  g.fillStyle = '#667'; g.font = `400 ${bulletPx * 0.6}px system-ui, sans-serif`; g.textAlign = 'right';
  g.fillText(`${b.current + 1} / ${b.slides.length}`, c.width - margin, c.height - margin * 0.9);
  g.textAlign = 'left';
  const at = (p) => [p[0] * c.width, (1 - p[1]) * c.height];
  const stroke = (points, colour, width) => {
    if (points.length < 2) return;
    g.strokeStyle = colour; g.lineWidth = Math.max(4, width * px); g.lineCap = 'round'; g.lineJoin = 'round';
    g.beginPath(); g.moveTo(...at(points[0])); for (const p of points.slice(1)) g.lineTo(...at(p)); g.stroke();
  };
  for (const st of b.strokes[b.current] || []) stroke(st.points, `rgb(${st.colour.join(',')})`, st.width);
  if (drawing) stroke(drawing, '#f77', 0.01);
  view.texture.needsUpdate = true;
  return { title: s.title, titleLines: title, bullets, slide: b.current, strokes: (b.strokes[b.current] || []).length,
    image: s.image || null, imageShown: !!shown,
    titleBand: [titleTop, titleBottom], titlePx, pxPerMetre: px, canvas: c };
}

// The acoustic place holding the floor point (x, z): the first of the
// room's places whose shape holds it, or null.
export function placeAt(room, x, z) {
  for (const p of (room && room.places) || []) {
    const b = p.shape.box, c = p.shape.circle;
    if (b && x >= b.min[0] && x <= b.max[0] && z >= b.min[1] && z <= b.max[1]) return p;
    if (c && Math.hypot(x - c.center[0], z - c.center[1]) <= c.radius) return p;
  }
  return null;
}

// A place's kind in words: its name, and what it does.
export function placeKind(p) {
  const kind = typeof p.kind === 'string' ? p.kind : Object.keys(p.kind)[0];
  const o = typeof p.kind === 'string' ? {} : p.kind[kind];
  if (kind === 'booth') return o.leak_db === null || o.leak_db === undefined ? 'booth, sealed' : `booth, ${o.leak_db} dB outside`;
  if (kind === 'table') return `table, everyone at ${o.level_db} dB`;
  if (kind === 'stage') return o.reach_m ? `stage, heard ${o.reach_m} m off` : 'stage, heard by all';
  return kind === 'quiet' ? 'quiet, no voices' : kind;
}

const PLACE_COLOURS = { booth: 0xb57cff, table: 0xffd166, stage: 0xff6b8b, quiet: 0x4fd6a8 };

// A place as a tinted patch on the floor with its edge and its name.
function placePatch(p, floor, group) {
  const kind = typeof p.kind === 'string' ? p.kind : Object.keys(p.kind)[0];
  const colour = PLACE_COLOURS[kind] || 0xffffff, b = p.shape.box, c = p.shape.circle;
  const geometry = b ? new THREE.PlaneGeometry(b.max[0] - b.min[0], b.max[1] - b.min[1]) : new THREE.CircleGeometry(c.radius, 48);
  const patch = new THREE.Mesh(geometry, new THREE.MeshBasicMaterial({ color: colour, transparent: true, opacity: 0.22, depthWrite: false }));
  patch.rotation.x = -Math.PI / 2;
  const [cx, cz] = b ? [(b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2] : c.center;
  patch.position.set(cx, floor + 0.004, cz);
  const edge = b
    ? [[b.min[0], b.min[1]], [b.max[0], b.min[1]], [b.max[0], b.max[1]], [b.min[0], b.max[1]]]
    : Array.from({ length: 48 }, (_, i) => [c.center[0] + c.radius * Math.cos(i / 48 * Math.PI * 2), c.center[1] + c.radius * Math.sin(i / 48 * Math.PI * 2)]);
  const line = new THREE.LineLoop(new THREE.BufferGeometry().setFromPoints(edge.map(([x, z]) => new THREE.Vector3(x, floor + 0.006, z))),
    new THREE.LineBasicMaterial({ color: colour }));
  const l = label(`${p.id}: ${placeKind(p)}`, { height: 0.12, colour: `#${colour.toString(16).padStart(6, '0')}` });
  l.position.set(cx, floor + 0.25, cz);
  patch.userData.place = p.id; line.userData.place = p.id;
  group.add(patch, line, l);
}

// The room's meshes in one group, rebuilt when a new room arrives and kept
// up to date by sync(st) every frame.
export function makeRoom(anisotropy) {
  const group = new THREE.Group();
  let built = null, chairs = {}, boards = {}, pickable = [];
  function build(room) {
    group.traverse(o => { if (o.geometry) o.geometry.dispose(); if (o.material) o.material.dispose(); });
    group.clear(); chairs = {}; boards = {}; pickable = [];
    const { min, max, floor } = room.bounds, w = max[0] - min[0], d = max[1] - min[1];
    const ground = new THREE.Mesh(new THREE.PlaneGeometry(w, d), lit({ color: 0x5d6670 }));
    ground.rotation.x = -Math.PI / 2; ground.position.set((min[0] + max[0]) / 2, floor, (min[1] + max[1]) / 2);
    ground.receiveShadow = true; tag(ground, { kind: 'floor' });
    group.add(ground); pickable.push(ground);
    const grid = new THREE.GridHelper(Math.max(w, d), Math.round(Math.max(w, d)), 0x77808a, 0x6a737d);
    grid.position.set(ground.position.x, floor + 0.002, ground.position.z); grid.material.transparent = true; grid.material.opacity = 0.35;
    group.add(grid);
    for (const p of room.places || []) placePatch(p, floor, group);
    const fixed = pieces();
    for (const t of Object.values(room.tables)) table(t, fixed);
    for (const [id, c] of Object.entries(room.chairs)) { chairs[id] = chair(id, c, fixed); group.add(chairs[id]); pickable.push(chairs[id]); }
    for (const [id, b] of Object.entries(room.boards)) {
      boards[id] = board(id, b, anisotropy, fixed);
      group.add(boards[id].face, boards[id].pads, boards[id].labels); pickable.push(boards[id].face, boards[id].pads);
    }
    const free = pieces();
    for (const [id, s] of Object.entries(room.buttons || {})) {
      free.box([0, 0, 0], [0.06, 0.06, 0.06], PAD, s.position);
      const l = label(s.label || id, { height: 0.09, colour: '#fd6' }); l.position.set(s.position[0], s.position[1] + 0.14, s.position[2]);
      group.add(l);
    }
    const buttonsMesh = free.mesh(lit({ vertexColors: true, emissive: PAD, emissiveIntensity: 0.25 }));
    if (buttonsMesh) { buttonsMesh.userData.pick = { kind: 'button', room }; group.add(buttonsMesh); pickable.push(buttonsMesh); }
    const rest = fixed.mesh(lit({ vertexColors: true }));
    if (rest) group.add(rest);
    built = room;
  }
  function sync(st) {
    if (!st.room) return;
    const rebuilt = st.room !== built;
    if (rebuilt) build(st.room);
    for (const [id, c] of Object.entries(chairs)) c.material.color.setHex(st.room.seated[id] !== undefined ? TAKEN : FREE);
    for (const [id, v] of Object.entries(boards)) {
      const b = st.room.boards[id], drawing = st.drag && st.drag.stroke && st.drag.stroke.board === id ? st.drag.stroke.points : null;
      const key = `${st.room.versions[id]}:${b.current}:${b.strokes[b.current].length}:${drawing ? drawing.length : -1}:${loads}`;
      if (key !== v.key) { v.key = key; v.drawn = drawSlide(v, b, drawing); }
    }
    return rebuilt;
  }
  // What board `id`'s texture shows now (the text drawn, where, and its canvas).
  const drawn = (id) => (boards[id] ? boards[id].drawn : null);
  // What a hit on one of pickable's meshes means: the pad or free button
  // nearest the point hit, a board, a chair, the floor.
  function meaning(p, point) {
    const nearest = (at) => Object.entries(at).reduce((best, [k, q]) => {
      const d = Math.hypot(...sub(point, q)); return !best || d < best[1] ? [k, d] : best;
    }, null)[0];
    if (p.kind === 'pad') return { kind: 'sensor', sensor: `${p.board}.${nearest(p.at)}`, point, normal: p.normal };
    if (p.kind === 'button') {
      const id = nearest(Object.fromEntries(Object.entries(p.room.buttons).map(([k, s]) => [k, s.position])));
      return { kind: 'sensor', sensor: id, point, normal: p.room.buttons[id].normal };
    }
    if (p.kind === 'board') return { kind: 'board', board: p.board };
    if (p.kind === 'chair') return { kind: 'chair', chair: p.chair };
    return { kind: 'floor', point };
  }
  return { group, sync, drawn, meaning, pickable: () => pickable };
}
