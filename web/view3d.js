// The 3-D view: agents, targets (with their b spheres), the true and estimated centres, the circle of radius r(k)
// and each agent's point on it, the trails, and each agent's height error (a vertical line from its point on the
// circle to the agent). three.js from the vendored package, no build step. app.js calls draw(state, trails) with
// the state the views show; drag orbits, the wheel zooms, double-click returns to the default view.
import * as THREE from '/vendor/three/three.module.js';

const canvas = document.getElementById('view3d');
// No multisampling and one pixel per CSS pixel: without a GPU, WebGL is rasterised on the CPU, and these two cost
// most of a frame there.
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(40, 2, 0.05, 500);
scene.add(new THREE.AmbientLight(0xffffff, 1.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
sun.position.set(3, -4, 8);
scene.add(sun);

const css = (name) => getComputedStyle(document.documentElement).getPropertyValue(name).trim();
const material = (color, opts = {}) => new THREE.MeshLambertMaterial({ color, ...opts });
const sphere = new THREE.SphereGeometry(1, 20, 14);

// The scene's things, made once and moved each frame.
const agents = [new THREE.Mesh(sphere, material(0x1f6feb)), new THREE.Mesh(sphere, material(0xd1242f))];
const estimate = new THREE.Mesh(sphere, material(0xe36209));
const truth = new THREE.Mesh(sphere, material(0x1a7f37));
for (const m of [...agents, estimate, truth]) scene.add(m);
const targets = [], clearances = [];
const circle = new THREE.LineLoop(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xe36209 }));
const CIRCLE_POINTS = 96;
circle.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(CIRCLE_POINTS * 3), 3));
scene.add(circle);
const points = [0, 1].map((i) => {
  const ring = new THREE.Mesh(new THREE.TorusGeometry(1, 0.18, 8, 24), material(i ? 0xd1242f : 0x1f6feb));
  scene.add(ring);
  return ring;
});
const heightErrors = [0, 1].map((i) => {
  const line = new THREE.Line(new THREE.BufferGeometry(), new THREE.LineDashedMaterial({ color: i ? 0xd1242f : 0x1f6feb, dashSize: 0.1, gapSize: 0.06 }));
  line.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6), 3));
  scene.add(line);
  return line;
});
const TRAIL_POINTS = 600;
const trailLines = ['a1', 'a2', 'c'].map((key, i) => {
  const line = new THREE.Line(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: [0x1f6feb, 0xd1242f, 0xe36209][i], transparent: true, opacity: 0.6 }));
  line.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(TRAIL_POINTS * 3), 3));
  scene.add(line);
  return { key, line };
});
const grid = new THREE.GridHelper(20, 20);
grid.rotation.x = Math.PI / 2;  // the x-y plane: z is up, as in the scenario files
scene.add(grid);

// Orbit around the estimated centre: azimuth, elevation, distance (a multiple of the radius).
const orbit = { azimuth: -Math.PI / 3, elevation: 0.55, zoom: 3.2 };
let drag = null;
canvas.addEventListener('pointerdown', (e) => { drag = { x: e.clientX, y: e.clientY }; canvas.setPointerCapture(e.pointerId); });
canvas.addEventListener('pointermove', (e) => {
  if (!drag) return;
  orbit.azimuth -= (e.clientX - drag.x) * 0.01;
  orbit.elevation = Math.max(-1.45, Math.min(1.45, orbit.elevation + (e.clientY - drag.y) * 0.01));
  drag = { x: e.clientX, y: e.clientY };
  again();
});
canvas.addEventListener('pointerup', () => { drag = null; });
canvas.addEventListener('wheel', (e) => { e.preventDefault(); orbit.zoom = Math.max(0.8, Math.min(30, orbit.zoom * Math.exp(e.deltaY * 0.001))); again(); }, { passive: false });
canvas.addEventListener('dblclick', () => { Object.assign(orbit, { azimuth: -Math.PI / 3, elevation: 0.55, zoom: 3.2 }); again(); });

let last = null;
function again() { if (last) draw(last.state, last.trails); }
// WebGL here may be rasterised on the CPU (no GPU): a view scrolled out of sight is not drawn at all.
let visible = true;
new IntersectionObserver(([entry]) => {
  visible = entry.isIntersecting;
  if (visible) again();
}).observe(canvas);

function setTargets(n) {
  while (targets.length < n) {
    const t = new THREE.Mesh(sphere, material(0x57606a));
    const disc = new THREE.Mesh(sphere, material(0x57606a, { transparent: true, opacity: 0.12, depthWrite: false }));
    scene.add(t); scene.add(disc);
    targets.push(t); clearances.push(disc);
  }
  targets.forEach((t, i) => { t.visible = i < n; clearances[i].visible = i < n; });
}

function fill(line, xs, ys, zs) {
  const pos = line.geometry.attributes.position;
  const n = Math.min(TRAIL_POINTS, xs.len);
  for (let i = 0; i < n; i++) pos.setXYZ(i, xs.at(xs.len - n + i), ys.at(ys.len - n + i), zs.at(zs.len - n + i));
  pos.needsUpdate = true;
  line.geometry.setDrawRange(0, n);
  line.geometry.computeBoundingSphere();
}

/// Draws `m` (a state: agents, targets_true, center_estimate, radius, upsilon, gains.b) with `trails` (rings of
/// x, y, z per agent and for C_hat).
const MIN_INTERVAL_MS = 200;  // at most 5 frames a second from the states; orbiting and zooming draw at once
let drawnAt = -Infinity, pendingFrame = null;
export function draw(m, trails) {
  last = { state: m, trails };
  if (!visible) return;
  const now = performance.now();
  if (now - drawnAt < MIN_INTERVAL_MS && !drag) {
    // Too soon: draw the newest state when the interval is over, once.
    if (!pendingFrame) pendingFrame = setTimeout(() => { pendingFrame = null; again(); }, MIN_INTERVAL_MS - (now - drawnAt));
    return;
  }
  drawnAt = now;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (!w || !h) return;
  if (canvas.width !== Math.round(w * renderer.getPixelRatio()) || canvas.height !== Math.round(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }
  scene.background = new THREE.Color(css('--canvas') || '#fcfcfd');
  grid.material.color = new THREE.Color(css('--grid') || '#e6e6ea');
  if (!m || m.k === null) { renderer.render(scene, camera); return; }
  const c = m.center_estimate, r = Math.max(m.radius, 0.05), size = Math.max(0.05, r * 0.045);
  const a = m.agents_true || m.agents;
  a.forEach((p, i) => { agents[i].position.set(p[0], p[1], p[2]); agents[i].scale.setScalar(size * 1.6); });
  estimate.position.set(c[0], c[1], c[2]); estimate.scale.setScalar(size);
  truth.visible = !!m.center_true;
  if (m.center_true) { truth.position.set(...m.center_true); truth.scale.setScalar(size); }
  const ts = m.targets_true || [];
  setTargets(ts.length);
  ts.forEach((p, i) => {
    targets[i].position.set(p[0], p[1], p[2]); targets[i].scale.setScalar(size * 1.2);
    clearances[i].position.set(p[0], p[1], p[2]); clearances[i].scale.setScalar(m.gains.b);
  });
  // The circle of radius r(k) around C_hat in the agents' plane, and each agent's point on it (C_hat -/+ Upsilon).
  const pos = circle.geometry.attributes.position;
  for (let i = 0; i < CIRCLE_POINTS; i++) {
    const phi = (2 * Math.PI * i) / CIRCLE_POINTS;
    pos.setXYZ(i, c[0] + r * Math.cos(phi), c[1] + r * Math.sin(phi), c[2]);
  }
  pos.needsUpdate = true;
  circle.geometry.computeBoundingSphere();
  const u = m.upsilon;
  [[c[0] - u[0], c[1] - u[1], c[2] - u[2]], [c[0] + u[0], c[1] + u[1], c[2] + u[2]]].forEach((p, i) => {
    points[i].position.set(...p); points[i].scale.setScalar(size * 1.4);
    const hp = heightErrors[i].geometry.attributes.position;  // the z error: from the point up or down to the agent
    hp.setXYZ(0, a[i][0], a[i][1], p[2]); hp.setXYZ(1, a[i][0], a[i][1], a[i][2]); hp.needsUpdate = true;
    heightErrors[i].geometry.computeBoundingSphere();
    heightErrors[i].computeLineDistances();
  });
  if (trails) {
    fill(trailLines[0].line, trails.a1x, trails.a1y, trails.a1z);
    fill(trailLines[1].line, trails.a2x, trails.a2y, trails.a2z);
    fill(trailLines[2].line, trails.cx, trails.cy, trails.cz);
  }
  grid.position.set(Math.round(c[0]), Math.round(c[1]), 0);
  const d = r * orbit.zoom;
  camera.position.set(c[0] + d * Math.cos(orbit.elevation) * Math.cos(orbit.azimuth),
                      c[1] + d * Math.cos(orbit.elevation) * Math.sin(orbit.azimuth), c[2] + d * Math.sin(orbit.elevation));
  camera.up.set(0, 0, 1);
  camera.lookAt(c[0], c[1], c[2]);
  renderer.render(scene, camera);
}

window.encircleView3d = { draw };
