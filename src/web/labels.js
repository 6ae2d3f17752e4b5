// Text in the 3D view: a sprite (it always faces the camera) showing one
// line of canvas-drawn text, a given height in metres, that can be
// rewritten. Name tags (bodies.js) and the labels of buttons (room.js) use
// it. It makes only its own sprite, canvas and texture.
import * as THREE from 'three';

const PX = 64; // canvas pixels per line of text

// A sprite `height` metres tall showing `text` in `colour` on a dark,
// rounded background (none if `background` is null).
export function label(text, { height = 0.16, colour = '#fff', background = '#000a' } = {}) {
  const canvas = document.createElement('canvas');
  const texture = new THREE.CanvasTexture(canvas);
  texture.colorSpace = THREE.SRGBColorSpace;
  const sprite = new THREE.Sprite(new THREE.SpriteMaterial({ map: texture, depthWrite: false, transparent: true }));
  sprite.renderOrder = 10;
  let shown = null;
  sprite.userData.set = (t, c = colour) => {
    if (shown && shown[0] === t && shown[1] === c) return;
    shown = [t, c];
    const g = canvas.getContext('2d'), font = `600 ${PX * 0.7}px system-ui, sans-serif`;
    g.font = font;
    const w = Math.ceil(g.measureText(t).width + PX * 0.6);
    canvas.width = w; canvas.height = PX;
    g.font = font; g.textAlign = 'center'; g.textBaseline = 'middle';
    if (background) {
      g.fillStyle = background; g.beginPath(); g.roundRect(0, 0, w, PX, PX * 0.25); g.fill();
    }
    g.fillStyle = c; g.fillText(t, w / 2, PX * 0.54);
    texture.dispose(); texture.needsUpdate = true;
    sprite.scale.set(height * w / PX, height, 1);
  };
  sprite.userData.text = () => shown && shown[0];
  sprite.userData.set(text);
  return sprite;
}
