// Drawing the zone in 3D with three.js (WebGL2): the renderer, the lights
// (sky and ground, a sun with soft shadows), the camera (orbit about a
// target, or following behind the own avatar) and what a pixel shows
// (pick, through a Raycaster: the floor, a board, a button, a chair), the
// pose frames interpolated between frames (positions lerped, rotations
// slerped), and the top-down map. room.js makes the room's solids,
// bodies.js the members'. Without WebGL2 it says so in the view's place
// (the rest of the page still lists who is there). It reads the page's
// state (app.js's `st`) and window.livingspace's hideAvatars, and writes
// only its canvases, the #noview notice, st.gestures (expired ones
// dropped) and window.livingspace's talking, webgl, gpu and antialias.
import * as THREE from 'three';
import { makeRoom } from './room.js';
import { makeBodies, unpack } from './bodies.js';

// The vertical field of view: the focal length is the view's height / 1.2,
// as the page's camera has always had it.
const FOV = 2 * Math.atan(0.6) * 180 / Math.PI;
const FRAMES_KEPT = 600;

// The rotations of a pose frame's avatar as quaternions (kept with it).
const unpacked = new WeakMap();
function rotations(a) {
  if (!a.rot) return null;
  if (!unpacked.has(a)) unpacked.set(a, a.rot.map(r => unpack(r)));
  return unpacked.get(a);
}

export function makeView(st, ls) {
  const canvas = document.getElementById('view');
  const map = document.getElementById('map'), mctx = map.getContext('2d');
  let renderer = null, why = null;
  const probe = document.createElement('canvas').getContext('webgl2');
  if (!probe) why = 'this browser offers no WebGL2';
  else {
    // Multisampling costs a software renderer (SwiftShader, llvmpipe) four
    // times the frame: there the edges stay hard.
    const info = probe.getExtension('WEBGL_debug_renderer_info');
    const gpu = info ? String(probe.getParameter(info.UNMASKED_RENDERER_WEBGL)) : '';
    ls.gpu = gpu; ls.antialias = !/swiftshader|llvmpipe|software/i.test(gpu);
    probe.getExtension('WEBGL_lose_context')?.loseContext();
    try { renderer = new THREE.WebGLRenderer({ canvas, antialias: ls.antialias, powerPreference: 'high-performance' }); }
    catch (e) { why = `WebGL2 would not start (${e.message || e})`; }
  }
  ls.webgl = !!renderer;
  if (!renderer) {
    const el = document.getElementById('noview');
    el.textContent = `No 3D view: ${why}. The people here are listed on the left, and the slide at the top right.`;
    el.hidden = false;
  }
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1b222c);
  scene.fog = new THREE.Fog(0x1b222c, 18, 40);
  const camera = new THREE.PerspectiveCamera(FOV, 1, 0.05, 100);
  scene.add(new THREE.HemisphereLight(0xdfe8ff, 0x40362c, 1.3));
  const sun = new THREE.DirectionalLight(0xfff2e0, 2.2);
  sun.position.set(4, 9, 5);
  sun.castShadow = true;
  sun.shadow.mapSize.set(1024, 1024);
  // Soft shadows: this three.js release's PCF filter, widened (it replaced
  // PCFSoftShadowMap with PCFShadowMap and a radius).
  sun.shadow.radius = 2; sun.shadow.bias = -0.0005; sun.shadow.normalBias = 0.02;
  const sc = sun.shadow.camera; sc.left = -8; sc.right = 8; sc.top = 8; sc.bottom = -8; sc.near = 1; sc.far = 30;
  scene.add(sun, sun.target);
  if (renderer) {
    renderer.shadowMap.enabled = true;
    renderer.shadowMap.type = THREE.PCFShadowMap;
    renderer.setPixelRatio(window.devicePixelRatio || 1);
  }
  const room = makeRoom(renderer ? renderer.capabilities.getMaxAnisotropy() : 1);
  // Shaders are compiled off the page's thread (KHR_parallel_shader_compile)
  // before what needs them is shown: a software renderer takes seconds to
  // link a program, and a page that blocks that long misses its pings.
  const prepare = (object) => (renderer ? renderer.compileAsync(object, camera, scene) : Promise.resolve());
  const bodies = makeBodies(prepare);
  scene.add(room.group, bodies.group);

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
  function aim(c) {
    const cy = Math.cos(c.yaw), sy = Math.sin(c.yaw), cp = Math.cos(c.pitch), sp = Math.sin(c.pitch);
    camera.position.set(c.target[0] + c.dist * cp * sy, c.target[1] + c.dist * sp, c.target[2] + c.dist * cp * cy);
    camera.lookAt(c.target[0], c.target[1], c.target[2]);
    camera.aspect = (canvas.clientWidth || innerWidth) / (canvas.clientHeight || innerHeight);
    camera.updateProjectionMatrix(); camera.updateMatrixWorld();
  }
  const size = () => [canvas.clientWidth || innerWidth, canvas.clientHeight || innerHeight];
  // A world point on the page, CSS pixels; null behind the camera. Like
  // ray and pick, it aims the camera as the page's state has it now, so a
  // click lands where the next frame draws things (a slow renderer may not
  // have drawn the last change of camera yet).
  function project(p) {
    aim(cameraNow());
    const v = new THREE.Vector3(p[0], p[1], p[2]);
    if (v.clone().applyMatrix4(camera.matrixWorldInverse).z > -0.1) return null;
    v.project(camera);
    const [w, h] = size();
    return [(v.x + 1) / 2 * w, (1 - v.y) / 2 * h];
  }
  const raycaster = new THREE.Raycaster();
  function cast(x, y) {
    aim(cameraNow());
    const [w, h] = size();
    raycaster.setFromCamera(new THREE.Vector2(x / w * 2 - 1, 1 - y / h * 2), camera);
  }
  // The ray from the eye through a pixel.
  function ray(x, y) {
    cast(x, y);
    return { o: raycaster.ray.origin.toArray(), d: raycaster.ray.direction.toArray() };
  }
  // What the pixel shows nearest: a board button or free button (sensor),
  // a board's face (its u, v), a chair, or the floor (a point).
  function pick(x, y) {
    if (!st.room) return null;
    cast(x, y);
    for (const hit of raycaster.intersectObjects(room.pickable(), false)) {
      const p = hit.object.userData.pick; if (!p) continue;
      const m = room.meaning(p, hit.point.toArray());
      if (m.kind === 'board') m.uv = onBoardUv(st.room.boards[m.board], hit.point.toArray());
      return m;
    }
    return null;
  }
  function onBoardUv(b, p) {
    const q = new THREE.Quaternion(...b.orientation).invert();
    const l = new THREE.Vector3(p[0] - b.position[0], p[1] - b.position[1], p[2] - b.position[2]).applyQuaternion(q);
    return [l.x / b.size[0] + 0.5, (l.y - b.bottom) / b.size[1]];
  }

  // The poses now: the last two frames interpolated, one frame behind.
  function avatars() {
    if (st.frames.length === 0) return [];
    const last = st.frames[st.frames.length - 1];
    if (st.frames.length < 2) return last.f.avatars.map(a => ({ ...a, q: rotations(a) }));
    const prev = st.frames[st.frames.length - 2], span = last.at - prev.at || 50;
    const u = Math.min(1, (performance.now() - last.at) / span);
    const before = new Map(prev.f.avatars.map(a => [a.id, a]));
    return last.f.avatars.map(a => {
      const b = before.get(a.id), qa = rotations(a);
      if (!b) return { ...a, q: qa };
      const mix = (x, y) => x + (y - x) * u, qb = rotations(b);
      const dh = Math.atan2(Math.sin(a.heading - b.heading), Math.cos(a.heading - b.heading));
      return { ...a, heading: b.heading + dh * u, root: a.root.map((v, i) => mix(b.root[i], v)),
        joints_mm: a.joints_mm.map((j, k) => j.map((v, i) => mix(b.joints_mm[k][i], v))),
        q: qa && qb && qa.length === qb.length ? qa.map((q, k) => qb[k].clone().slerp(q, u)) : qa };
    });
  }

  // How long each frame took: from one animation frame to the next, and
  // the drawing's own time in it (milliseconds, the latest FRAMES_KEPT),
  // and the last frame's draw calls.
  const times = { interval: [], work: [], calls: 0 };
  let lastFrame = null, compiling = null;
  function render() {
    const [w, h] = size();
    if (renderer) {
      const pr = renderer.getPixelRatio();
      if (canvas.width !== Math.round(w * pr) || canvas.height !== Math.round(h * pr)) renderer.setSize(w, h, false);
    }
    aim(cameraNow());
    if (room.sync(st) && renderer) {
      // The sun's shadows cover the room, whatever its size.
      const { min, max } = st.room.bounds, half = Math.max(max[0] - min[0], max[1] - min[1]) / 2 + 1;
      const mid = [(min[0] + max[0]) / 2, 0, (min[1] + max[1]) / 2];
      sun.target.position.set(...mid); sun.position.set(mid[0] + 4, 9, mid[2] + 5);
      Object.assign(sc, { left: -half, right: half, top: half, bottom: -half, far: 30 + half });
      sc.updateProjectionMatrix();
      const warm = bodies.samples();
      scene.add(warm);
      compiling = renderer.compileAsync(scene, camera).finally(() => { scene.remove(warm); compiling = null; });
    }
    const now = performance.now();
    st.gestures = st.gestures.filter(g => now - g.at < 2500);
    const talking = new Map(st.frames.length ? (st.frames[st.frames.length - 1].f.speaking || []).map(s => [s.id, s.level]) : []);
    ls.talking = talking;
    const list = avatars();
    bodies.update(list, { me: st.me, names: st.names, talking, gestures: st.gestures, hide: ls.hideAvatars,
      avatarOf: (id) => st.avatarOf.get(id) || null, greyed: (id) => st.ignored(id) });
    if (renderer && !compiling) { renderer.render(scene, camera); times.calls = renderer.info.render.calls; }
    drawMap(list);
  }
  function frame(now) {
    if (lastFrame !== null) keep(times.interval, now - lastFrame);
    lastFrame = now;
    const t0 = performance.now();
    // One bad frame is said (and kept for the curious), never the view's end.
    try { render(); } catch (e) { ls.viewError = String(e && e.stack || e); console.error('view', e); }
    keep(times.work, performance.now() - t0);
    requestAnimationFrame(frame);
  }
  const keep = (xs, v) => { xs.push(v); if (xs.length > FRAMES_KEPT) xs.shift(); };
  function drawMap(list) {
    mctx.clearRect(0, 0, 180, 180);
    if (!st.room) return;
    const { min, max } = st.room.bounds, sx = 170 / (max[0] - min[0]), sz = 170 / (max[1] - min[1]);
    const m = (p) => [5 + (p[0] - min[0]) * sx, 5 + (p[2] - min[1]) * sz];
    mctx.strokeStyle = '#fd6';
    for (const p of st.room.places || []) {
      const b = p.shape.box, c = p.shape.circle;
      if (b) { const [x0, y0] = m([b.min[0], 0, b.min[1]]), [x1, y1] = m([b.max[0], 0, b.max[1]]); mctx.strokeRect(x0, y0, x1 - x0, y1 - y0); }
      if (c) { const [x, y] = m([c.center[0], 0, c.center[1]]); mctx.beginPath(); mctx.ellipse(x, y, c.radius * sx, c.radius * sz, 0, 0, 7); mctx.stroke(); }
    }
    mctx.fillStyle = '#8ab'; for (const c of Object.values(st.room.chairs)) { const [x, y] = m(c.position); mctx.fillRect(x - 2, y - 2, 4, 4); }
    for (const a of list) { const [x, y] = m(a.root); mctx.fillStyle = a.id === st.me ? '#fd6' : '#7cf'; mctx.beginPath(); mctx.arc(x, y, 4, 0, 7); mctx.fill(); }
  }
  requestAnimationFrame(frame);
  // A frame drawn now, read back: its RGBA bytes (for tests of what the
  // view shows), at the canvas's size.
  function pixels() {
    render();
    const k = document.createElement('canvas'); k.width = canvas.width; k.height = canvas.height;
    const g = k.getContext('2d'); g.drawImage(canvas, 0, 0);
    return g.getImageData(0, 0, k.width, k.height).data;
  }
  return { avatars, project, ray, pick, render, pixels, times, joint: bodies.joint, bodies: bodies.drawn, board: room.drawn };
}
