// The members' bodies in the 3D view: each member's own skinned glTF body
// (`avatars/HASH/body.glb`, or `avatars/default/body.glb` for the
// default avatar; loaded once per hash with GLTFLoader, cloned per member
// with SkeletonUtils.clone), posed every frame from the host's pose frames:
// the pelvis bone at the frame's world root with its world rotation, every
// other bone at its rotation local to its parent (the JOINTS of
// protocol.js, world::body::Part's names). Until a body has loaded, or if
// it cannot, the member is solid capsules between its joints (joints_mm)
// so nobody is invisible. Over each head a name tag facing the camera, and
// rings about the head of whoever talks; a pointing beam while one points.
// It also unpacks the pose frames' "smallest three" rotations
// (world::anim::quant). It touches only the objects it makes, in the group
// it hands back, and the bodies it fetches.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import * as SkeletonUtils from 'three/addons/utils/SkeletonUtils.js';
import { mergeGeometries } from 'three/addons/utils/BufferGeometryUtils.js';
import { JOINTS, PARENT } from './protocol.js';
import { label } from './labels.js';

const HEAD = JOINTS.indexOf('head'), NECK = JOINTS.indexOf('neck');
const SCALE = 32767 * Math.SQRT2;

// One packed rotation [largest, a, b, c] as a quaternion: a, b, c are the
// other components in x, y, z, w order, times 32767·√2; the dropped one is
// the positive rest of the unit length.
export function unpack(r, out = new THREE.Quaternion()) {
  const v = [r[1] / SCALE, r[2] / SCALE, r[3] / SCALE], q = [0, 0, 0, 0];
  const big = Math.sqrt(Math.max(0, 1 - v[0] * v[0] - v[1] * v[1] - v[2] * v[2]));
  const largest = Math.min(3, r[0]);
  for (let i = 0, k = 0; i < 4; i++) q[i] = i === largest ? big : v[k++];
  return out.set(q[0], q[1], q[2], q[3]).normalize();
}

// The radius of the capsule from a part's parent to it, metres.
function radius(name) {
  if (name === 'lower_back' || name === 'upper_back') return 0.12;
  if (name.endsWith('hip')) return 0.08;
  if (name.endsWith('knee')) return 0.07;
  if (name.endsWith('ankle') || name.endsWith('shoulder')) return 0.055;
  if (name.endsWith('elbow') || name === 'neck' || name === 'head') return 0.05;
  return 0.04;
}

// A member's colour from its id (the own avatar gold).
function colourOf(id, mine) {
  if (mine) return new THREE.Color(0xf0c040);
  return new THREE.Color().setHSL(((id * 0.6180339887) % 1 + 1) % 1, 0.55, 0.55);
}

const UP = new THREE.Vector3(0, 1, 0);
const v1 = new THREE.Vector3(), v2 = new THREE.Vector3(), v3 = new THREE.Vector3();
const m4 = new THREE.Matrix4(), q1 = new THREE.Quaternion(), s1 = new THREE.Vector3();

// Every capsule-drawn member's limbs and head: one instanced shape (a
// sphere stretched between two joints), JOINTS.length instances a member
// (the root's slot is the head), so fifty of them cost one draw call.
function capsules() {
  const geometry = new THREE.SphereGeometry(1, 14, 10), material = new THREE.MeshLambertMaterial({ color: 0xffffff });
  const group = new THREE.Group();
  let mesh = null, used = 0;
  function grow(n) {
    if (mesh && mesh.instanceMatrix.count >= n) return;
    if (mesh) { group.remove(mesh); mesh.dispose(); }
    mesh = new THREE.InstancedMesh(geometry, material, Math.max(64, 2 ** Math.ceil(Math.log2(n))));
    mesh.castShadow = true; mesh.frustumCulled = false;
    mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    group.add(mesh);
  }
  grow(64);
  return {
    group,
    begin() { used = 0; },
    // One member's capsules between its world joints `j`.
    add(j, colour) {
      grow(used + j.length);
      for (let k = 1; k < j.length; k++) {
        v1.fromArray(j[PARENT[k]]); v2.fromArray(j[k]); v3.subVectors(v2, v1);
        const len = v3.length(), r = radius(JOINTS[k]);
        if (len > 1e-4) q1.setFromUnitVectors(UP, v3.divideScalar(len)); else q1.identity();
        m4.compose(v1.add(v2).multiplyScalar(0.5), q1, s1.set(r, len / 2 + r * 0.6, r));
        mesh.setMatrixAt(used, m4); mesh.setColorAt(used, colour); used++;
      }
      v1.fromArray(j[NECK]); v2.fromArray(j[HEAD]); v3.subVectors(v2, v1).normalize();
      m4.compose(v2.addScaledVector(v3, 0.1), q1.identity(), s1.set(0.1, 0.12, 0.1));
      mesh.setMatrixAt(used, m4); mesh.setColorAt(used, colour); used++;
    },
    end() {
      if (!mesh) return;
      mesh.count = used;
      mesh.instanceMatrix.needsUpdate = true;
      if (mesh.instanceColor) mesh.instanceColor.needsUpdate = true;
    },
  };
}

// Rings about a talker's head, 1 to 4 of them the louder (the mixer's
// level), each count one shape.
const RINGS = [1, 2, 3, 4].map(n => mergeGeometries([...Array(n)].map((_, k) =>
  new THREE.TorusGeometry(0.16 + 0.04 * k, 0.007, 6, 40).rotateX(Math.PI / 2))));
const ringMaterial = new THREE.MeshBasicMaterial({ color: 0x66ff66 });
const GREY = new THREE.Color(0x8a8a8a);

// `prepare(object)` compiles an object's shaders off the page's thread
// before it is first shown (a promise); view.js gives it.
export function makeBodies(prepare) {
  const group = new THREE.Group(), loader = new GLTFLoader();
  // Bodies by hash ('default' for the default avatar): a promise of the
  // loaded glTF, or of null when it could not be had.
  const bodies = new Map(), members = new Map(), caps = capsules();
  group.add(caps.group);
  const beamMaterial = new THREE.MeshBasicMaterial({ color: 0xff4444 });
  function body(hash) {
    const key = hash || 'default';
    if (!bodies.has(key)) {
      bodies.set(key, loader.loadAsync(`avatars/${encodeURIComponent(key)}/body.glb`).then(g => g, (e) => {
        console.warn(`the body of avatar ${key} did not load (${e.message || e}); drawn as capsules`);
        return null;
      }));
    }
    return bodies.get(key);
  }
  // A member's drawing, made the first time it is seen.
  function member(id, hash, mine) {
    let m = members.get(id);
    if (m && m.hash === hash) return m;
    if (m) { group.remove(m.group); }
    const g = new THREE.Group(), colour = colourOf(id, mine);
    m = { id, hash, group: g, colour, skinned: null, state: 'loading', tag: label('', { height: 0.2 }), rings: new THREE.Mesh(RINGS[0], ringMaterial), beam: null };
    g.add(m.tag, m.rings);
    group.add(g); members.set(id, m);
    const mm = m;
    body(hash).then((gltf) => {
      if (members.get(id) !== mm) return;
      if (!gltf) { mm.state = 'capsules'; return; }
      // A body may lack parts (its file had no such joint): their
      // children hang on the nearest present ancestor.
      const scene = SkeletonUtils.clone(gltf.scene), bones = JOINTS.map(n => scene.getObjectByName(n) || null);
      if (!bones[0]) {
        console.warn(`the body of avatar ${hash || 'default'} has no pelvis joint; drawn as capsules`);
        mm.state = 'capsules'; return;
      }
      scene.traverse(o => { if (o.isMesh) { o.castShadow = true; o.receiveShadow = true; o.frustumCulled = false; } });
      mm.state = 'compiling';
      return prepare(scene).then(() => {
        if (members.get(id) !== mm) return;
        mm.skinned = { scene, bones }; mm.state = 'glb';
        scene.visible = false; g.add(scene);
      });
    });
    return m;
  }
  // A member we ignore is drawn greyed, half see-through: its body's
  // materials swapped for grey copies (the originals kept to go back to).
  function grey(m, on) {
    m.greyed = on;
    if (!m.skinned || m.skinned.greyed === on) return;
    m.skinned.greyed = on;
    m.skinned.scene.traverse((o) => {
      if (!o.isMesh) return;
      if (on) {
        o.userData.own = o.material;
        o.material = o.material.clone();
        if (o.material.color) o.material.color.lerp(GREY, 0.8);
        o.material.transparent = true; o.material.opacity = 0.4;
      } else if (o.userData.own) { o.material = o.userData.own; delete o.userData.own; }
    });
  }
  // Draws `list` (interpolated poses: root, joints_mm, rotations `q` or
  // null, beam), `talking` (id → level), names and gestures; `greyed(id)`
  // says whom we ignore.
  function update(list, { me, names, talking, gestures, hide, avatarOf, greyed = () => false }) {
    const seen = new Set();
    caps.begin();
    for (const a of hide ? [] : list) {
      seen.add(a.id);
      const m = member(a.id, avatarOf(a.id), a.id === me);
      m.group.visible = true;
      const j = a.joints_mm.map(v => [a.root[0] + v[0] / 1000, a.root[1] + v[1] / 1000, a.root[2] + v[2] / 1000]);
      m.joints = j;
      // The skinned body once it is here and the frames carry rotations.
      const skinned = m.skinned && a.q;
      if (skinned) {
        const { scene, bones } = m.skinned;
        bones[0].position.set(a.root[0], a.root[1], a.root[2]);
        bones[0].quaternion.copy(a.q[0]);
        for (let k = 1; k < bones.length; k++) {
          if (!bones[k]) continue;
          // A missing parent's rotation is folded into its children's.
          const q = bones[k].quaternion.copy(a.q[k]);
          for (let p = PARENT[k]; p > 0 && !bones[p]; p = PARENT[p]) q.premultiply(a.q[p]);
        }
        scene.updateMatrixWorld(true);
      } else caps.add(j, greyed(a.id) ? GREY : m.colour);
      grey(m, greyed(a.id));
      if (m.skinned) m.skinned.scene.visible = !!skinned;
      m.drawnAs = skinned ? 'glb' : 'capsules';
      const head = skinned && m.skinned.bones[HEAD] ? m.skinned.bones[HEAD].getWorldPosition(new THREE.Vector3()).toArray() : j[HEAD];
      const level = talking.get(a.id), g = gestures.find(x => x.who === a.id);
      m.tag.userData.set((names.get(a.id) || `#${a.id}`) + (g ? ` — ${g.g}` : ''), level !== undefined ? '#8f8' : '#fff');
      m.tag.position.set(head[0], head[1] + 0.42, head[2]);
      m.rings.visible = level !== undefined;
      m.rings.position.set(head[0], head[1] + 0.1, head[2]);
      m.rings.geometry = RINGS[Math.min(3, Math.round((level || 0) / 85))];
      if (a.beam) {
        if (!m.beam) { m.beam = new THREE.Mesh(new THREE.CylinderGeometry(0.008, 0.008, 1, 6), beamMaterial); m.group.add(m.beam); }
        v1.fromArray(a.beam[0]); v2.fromArray(a.beam[1]); v3.subVectors(v2, v1);
        const len = v3.length();
        m.beam.visible = len > 1e-4;
        if (len > 1e-4) {
          m.beam.scale.set(1, len, 1); m.beam.position.copy(v1).add(v2).multiplyScalar(0.5);
          m.beam.quaternion.setFromUnitVectors(UP, v3.divideScalar(len));
        }
      } else if (m.beam) m.beam.visible = false;
    }
    caps.end();
    for (const [id, m] of members) {
      if (seen.has(id)) continue;
      m.group.visible = false;
      if (!hide) { group.remove(m.group); members.delete(id); }
    }
  }
  // The world position of member `id`'s joint `name` as drawn now (its
  // bone, or the joint its capsules meet at; null `at` for a part its
  // body lacks), which body drew it, and where the host's joint positions
  // put it at the same instant (`host`).
  function joint(id, name) {
    const m = members.get(id), k = JOINTS.indexOf(name);
    if (!m || k < 0 || !m.joints) return null;
    if (m.drawnAs === 'glb') {
      const bone = m.skinned.bones[k];
      return { at: bone ? bone.getWorldPosition(new THREE.Vector3()).toArray() : null, body: 'glb', host: m.joints[k] };
    }
    return { at: m.joints[k], body: 'capsules', host: m.joints[k] };
  }
  // Each member drawn: its avatar hash, and its body as drawn ('glb',
  // 'capsules'; 'loading' while its glb is on its way).
  const drawn = () => [...members.values()].map(m => ({ id: m.id, avatar: m.hash, body: m.drawnAs || m.state, loaded: m.state, greyed: !!m.greyed }));
  // One of every kind of thing drawn for a member (for compiling their
  // shaders before any is needed).
  function samples() {
    const g = new THREE.Group();
    g.add(new THREE.Mesh(RINGS[3], ringMaterial), new THREE.Mesh(new THREE.CylinderGeometry(0.01, 0.01, 1, 6), beamMaterial), label('sample'));
    return g;
  }
  return { group, update, joint, drawn, samples };
}
