// The mimu hub's live web view (docs/web.md): every node's orientation in 3D,
// live plots of the selected node, the hub's status and its controls. Data
// come from the hub's own Web API on the same origin: /api/stream (Server-Sent
// Events), /api/status, /api/nodes, /api/config; changes carry the token as
// "Authorization: Bearer <token>".
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { CSS2DRenderer, CSS2DObject } from 'three/examples/jsm/renderers/CSS2DRenderer.js';
import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';
import './style.css';

const $ = (id) => document.getElementById(id);
const COLORS = ['#4fb3ff', '#ff8c42', '#3ecf8e', '#f25f9c', '#c792ea', '#ffd166', '#7ee0e6', '#ff6b6b'];
const WINDOW_S = 10;
const FLAG_NAMES = [
  'bad time', 'bad gyro', 'bad acc', 'bad mag', 'acc used', 'mag used', 'initialising',
  'mag rejected', 'acc rejected', 'rest', 'mag norm', 'mag dip', 'mag innovation',
];

// State the end-to-end test reads (web/test/e2e.mjs).
const state = {
  connected: false,
  frames: 0,
  lastFrame: null,
  status: null,
  nodes: [],
  // The quaternions applied to the 3D objects, [w,x,y,z] sensor to ENU.
  nodeQuats: () => objects.map((o) => [o.quaternion.w, o.quaternion.x, o.quaternion.y, o.quaternion.z]),
  webgl: false,
  // The live body (GET /api/body): its model, and the joint angles of the
  // last frame the page drew, {tick, angles: [[3 deg] per joint]}.
  bodyModel: null,
  body: null,
  // Each plot's title and y-axis label, as given to uPlot.
  plotAxes: () => [...plots, ...anglePlots].map((p) => ({ title: p.title, y: p.ylabel })),
  snapshotDone: false,
};
window.mimu = state;

// ---- token, messages, Web API ---------------------------------------------
// The token comes after '#' (`mimu hub` prints that address): a browser never
// sends the fragment to a server, and the page removes it from the address
// bar and the history at once, keeping it for this tab only.
const fromHash = new URLSearchParams(location.hash.slice(1)).get('token');
if (fromHash) {
  sessionStorage.setItem('mimu-token', fromHash);
  history.replaceState(null, '', location.pathname + location.search);
}
$('token').value = sessionStorage.getItem('mimu-token') || '';
$('token').addEventListener('change', () => sessionStorage.setItem('mimu-token', $('token').value));

function say(text, ok = false) {
  $('msg').textContent = text;
  $('msg').style.color = ok ? 'var(--ok)' : 'var(--bad)';
}

async function api(method, path, body) {
  const headers = {};
  const token = $('token').value.trim();
  if (token) headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  const res = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  const j = await res.json().catch(() => ({ ok: false, error: `HTTP ${res.status}` }));
  if (!res.ok || j.ok === false) throw new Error(j.error || `HTTP ${res.status}`);
  return j;
}

async function act(what, fn) {
  try {
    await fn();
    say(`${what}: ok`, true);
  } catch (e) {
    say(`${what}: ${e.message}`);
  }
  pollStatus();
}

$('start').onclick = () => act('start', () => api('POST', '/api/start'));
$('stop').onclick = () => act('stop', () => api('POST', '/api/stop'));
$('record').onclick = () => {
  const active = state.status?.recording?.active;
  if (active) act('record stop', () => api('POST', '/api/record/stop'));
  else act('record', () => api('POST', '/api/record/start', { file: $('recfile').value.trim() }));
};
$('rate').onchange = () => act('rate', () => api('PUT', '/api/config', { rate: Number($('rate').value) }));
$('filter').onchange = () => act('filter', () => api('PUT', '/api/config', { filter: $('filter').value }));
$('bodycal').onclick = () => act('body calibration', () => api('POST', '/api/body/calibrate', { static_s: 3, functional_s: 6 }));
// Magnetometer calibration of the selected node: the first press starts the
// sweep, the second fits it; the hub applies it only when the gate passes.
$('magcal').onclick = () => {
  const m = state.status?.mag_calibration;
  if (m?.phase === 'sweeping') act('magnetometer fit', () => api('POST', '/api/mag/calibrate', { action: 'stop' }));
  else act('magnetometer sweep', () => api('POST', '/api/mag/calibrate', { action: 'start', node: selected }));
};
$('headreset').onclick = () => act('heading reset', () => api('POST', '/api/body/heading_reset', {}));

// ?snapshot=N: the page stops its event stream and its timers after N
// frames, so that a headless `chromium --screenshot` sees a page that has
// finished loading (docs/web.md).
const SNAPSHOT = Math.max(0, Math.floor(Number(new URLSearchParams(location.search).get('snapshot')) || 0));
const timers = [];

// ---- 3D view ------------------------------------------------------------
// The hub's quaternion rotates the sensor frame into ENU (x east, y north,
// z up); three.js is y-up with z towards the viewer. All nodes live in a
// group `enu` rotated -90° about x, which maps ENU to three.js: east -> +x,
// up -> +y, north -> -z (into the screen). Inside it a node's object takes
// the hub's quaternion unchanged, its local axes being the sensor's axes.
const view = $('view3d');
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x151a22);
const camera = new THREE.PerspectiveCamera(40, 1, 0.1, 100);
camera.position.set(0, 3.2, 7.5);
let renderer = null;
try {
  renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio);
  view.appendChild(renderer.domElement);
  renderer.domElement.dataset.testid = 'canvas3d';
  state.webgl = true;
} catch (e) {
  view.textContent = `no WebGL: ${e.message}`;
}
const labels = new CSS2DRenderer();
labels.domElement.style.position = 'absolute';
labels.domElement.style.top = '0';
labels.domElement.style.pointerEvents = 'none';
view.appendChild(labels.domElement);
const controls = renderer ? new OrbitControls(camera, renderer.domElement) : null;
if (controls) controls.target.set(0, 0.4, 0);

scene.add(new THREE.HemisphereLight(0xdde8ff, 0x202830, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(3, 6, 4);
scene.add(sun);
const grid = new THREE.GridHelper(12, 24, 0x3a4656, 0x252d38);
grid.position.y = -0.6;
scene.add(grid);
const enu = new THREE.Group();
enu.rotation.x = -Math.PI / 2;
scene.add(enu);
// A compass on the floor: E (x) and N (y) of the ENU frame.
const compass = new THREE.AxesHelper(0.8);
compass.position.set(-5.2, -2.2, -0.6);
enu.add(compass);
for (const [t, p] of [['E', [-4.3, -2.2, -0.6]], ['N', [-5.2, -1.3, -0.6]], ['U', [-5.2, -2.2, 0.3]]]) {
  const d = document.createElement('div');
  d.className = 'label3d';
  d.textContent = t;
  const l = new CSS2DObject(d);
  l.position.set(...p);
  enu.add(l);
}

const objects = [];
function buildNodes(nodes) {
  for (const o of objects) enu.remove(o);
  objects.length = 0;
  const n = nodes.length;
  const spacing = Math.min(1.6, 10 / Math.max(n, 1));
  nodes.forEach((node, i) => {
    const g = new THREE.Group();
    g.position.set((i - (n - 1) / 2) * spacing, 0, 0.4);
    const holder = new THREE.Group(); // takes the quaternion
    const color = COLORS[i % COLORS.length];
    const box = new THREE.Mesh(
      new THREE.BoxGeometry(0.9, 0.6, 0.2),
      new THREE.MeshStandardMaterial({ color, roughness: 0.5, metalness: 0.1 }),
    );
    const edges = new THREE.LineSegments(
      new THREE.EdgesGeometry(box.geometry),
      new THREE.LineBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0.35 }),
    );
    const axes = new THREE.AxesHelper(0.75); // sensor x red, y green, z blue
    g.add(holder);
    holder.add(box, edges, axes);
    const d = document.createElement('div');
    d.className = 'label3d';
    d.dataset.testid = 'node-label';
    d.textContent = node.name;
    const label = new CSS2DObject(d);
    label.position.set(0, 0, 0.95);
    g.add(label);
    enu.add(g);
    objects.push(holder);
  });
}

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  renderer?.setSize(w, h);
  labels.setSize(w, h);
  const bw = bodyView.clientWidth, bh = bodyView.clientHeight;
  bodyCamera.aspect = bw / Math.max(bh, 1);
  bodyCamera.updateProjectionMatrix();
  bodyRenderer?.setSize(bw, bh);
}
window.addEventListener('resize', resize);

function render() {
  requestAnimationFrame(render);
  controls?.update();
  renderer?.render(scene, camera);
  labels.render(scene, camera);
  bodyControls?.update();
  bodyRenderer?.render(bodyScene, bodyCamera);
}

// ---- node list and plots --------------------------------------------------
let selected = 0;
let plots = [];
const hist = { t: [], q: [[], [], [], []], gyr: [[], [], []], acc: [[], [], []], mag: [[], [], []], flags: FLAG_NAMES.map(() => []) };

function clearHistory() {
  hist.t.length = 0;
  for (const k of ['q', 'gyr', 'acc', 'mag', 'flags']) for (const a of hist[k]) a.length = 0;
}

function makePlot(title, series, data, opts = {}, into = plots, parent = $('plots')) {
  const div = document.createElement('div');
  div.className = 'plot';
  div.dataset.testid = 'plot';
  parent.appendChild(div);
  const width = Math.max(360, div.clientWidth - 12);
  const u = new uPlot({
    title, width, height: opts.height || 170,
    scales: { x: { time: false }, ...(opts.scales || {}) },
    axes: [
      { stroke: '#8a96a6', grid: { stroke: '#262e3a' }, label: 's' },
      { stroke: '#8a96a6', grid: { stroke: '#262e3a' }, size: 56, label: opts.ylabel, labelSize: 22, ...(opts.yaxis || {}) },
    ],
    series: [{ label: 't' }, ...series],
    legend: { live: false, show: opts.legend !== false },
  }, data, div);
  into.push({ u, data, div, title, ylabel: opts.ylabel });
}

function buildPlots() {
  $('plots').innerHTML = '';
  plots = [];
  const s = (labels) => labels.map((label, i) => ({ label, stroke: ['#ff6b6b', '#3ecf8e', '#4fb3ff', '#ffd166'][i], width: 1.5 }));
  makePlot('orientation (quaternion, sensor→ENU)', s(['w', 'x', 'y', 'z']), () => [hist.t, ...hist.q], { scales: { y: { range: [-1, 1] } }, ylabel: 'q (unit)' });
  if (hasImu) {
    makePlot('gyroscope (rad/s)', s(['x', 'y', 'z']), () => [hist.t, ...hist.gyr], { ylabel: 'ω (rad/s)' });
    makePlot('accelerometer (m/s²)', s(['x', 'y', 'z']), () => [hist.t, ...hist.acc], { ylabel: 'a (m/s²)' });
    makePlot('magnetometer (µT)', s(['x', 'y', 'z']), () => [hist.t, ...hist.mag], { ylabel: 'B (µT)' });
  }
  if (hasFlags) {
    // One row per flag: a bar at row k while flag k is set, nothing while clear.
    const series = FLAG_NAMES.map((label, k) => ({ label, stroke: COLORS[k % COLORS.length], width: 7, points: { show: false } }));
    makePlot('filter flags', series, () => [hist.t, ...hist.flags], {
      height: 300,
      legend: false,
      ylabel: 'flag',
      scales: { y: { range: [-0.6, FLAG_NAMES.length - 0.4] } },
      yaxis: { splits: () => FLAG_NAMES.map((_, k) => k), values: (_, v) => v.map((k) => FLAG_NAMES[k] ?? ''), size: 115 },
    });
  }
}

// ---- the body -------------------------------------------------------------
// A stick figure in its own view: one cylinder from each segment's joint to
// each of its ends (its children's joints, or a leaf's end), and a ball at
// every joint, placed each frame at the positions the hub computed (ENU, m,
// the root at its standing height). Right side orange, left blue.
const bodyView = $('bodyview');
const bodyScene = new THREE.Scene();
bodyScene.background = new THREE.Color(0x1a2029);
const bodyCamera = new THREE.PerspectiveCamera(35, 1, 0.05, 50);
bodyCamera.position.set(2.2, 1.2, 2.6);
let bodyRenderer = null, bodyControls = null;
try {
  bodyRenderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  bodyRenderer.setPixelRatio(window.devicePixelRatio);
  bodyView.appendChild(bodyRenderer.domElement);
  bodyRenderer.domElement.dataset.testid = 'canvasbody';
  bodyControls = new OrbitControls(bodyCamera, bodyRenderer.domElement);
  bodyControls.target.set(0, 0.5, 0);
} catch (e) {
  bodyView.textContent = `no WebGL: ${e.message}`;
}
bodyScene.add(new THREE.HemisphereLight(0xdde8ff, 0x202830, 2.4));
const bodySun = new THREE.DirectionalLight(0xffffff, 1.4);
bodySun.position.set(2, 4, 3);
bodyScene.add(bodySun);
const bodyGrid = new THREE.GridHelper(3, 12, 0x3a4656, 0x252d38);
bodyScene.add(bodyGrid);
const bodyEnu = new THREE.Group();
bodyEnu.rotation.x = -Math.PI / 2; // ENU -> three.js y-up, as the node view
bodyScene.add(bodyEnu);
const bones = [], balls = [];
const UP = new THREE.Vector3(0, 1, 0);

function buildBody(model) {
  for (const o of [...bones, ...balls]) bodyEnu.remove(o);
  bones.length = 0;
  balls.length = 0;
  $('bodysec').hidden = !model;
  if (!model) return;
  document.querySelector('[data-testid=body-model]').textContent = model.model;
  const side = (name) => (/_r$/.test(name) ? 0xff8c42 : /_l$/.test(name) ? 0x4fb3ff : 0xdfe6ee);
  model.segments.forEach((seg) => {
    const mat = new THREE.MeshStandardMaterial({ color: side(seg.name), roughness: 0.6 });
    const ball = new THREE.Mesh(new THREE.SphereGeometry(0.035, 16, 12), new THREE.MeshStandardMaterial({ color: 0xffffff }));
    bodyEnu.add(ball);
    balls.push(ball);
    // Up to one bone per child; created as the first frame says how many.
    bones.push({ seg: seg.name, mat, meshes: [] });
  });
  buildAnglePlots(model);
}

function placeBody(b) {
  b.segments.forEach((s, i) => {
    balls[i]?.position.set(...s.p);
    const bone = bones[i];
    if (!bone) return;
    while (bone.meshes.length < s.ends.length) {
      const m = new THREE.Mesh(new THREE.CylinderGeometry(0.025, 0.025, 1, 12), bone.mat);
      bodyEnu.add(m);
      bone.meshes.push(m);
    }
    s.ends.forEach((e, k) => {
      const a = new THREE.Vector3(...s.p), d = new THREE.Vector3(...e).sub(a);
      const len = Math.max(d.length(), 1e-6);
      const m = bone.meshes[k];
      m.position.copy(a).addScaledVector(d, 0.5);
      m.quaternion.setFromUnitVectors(UP, d.divideScalar(len));
      m.scale.set(1, len, 1);
    });
  });
}

// Joint angles: one plot per angle of the joint coordinate system (flexion,
// ab/adduction, axial rotation), one line per joint, last 10 s.
let anglePlots = [];
const bhist = { t: [], a: [] };
function buildAnglePlots(model) {
  $('angleplots').innerHTML = '';
  anglePlots = [];
  bhist.t.length = 0;
  bhist.a = [0, 1, 2].map(() => model.joints.map(() => []));
  const what = ['flexion / extension', 'ab- / adduction', 'axial rotation'];
  for (let k = 0; k < 3; k++) {
    const series = model.joints.map((j, i) => ({ label: `${j.name} ${j.channels[k]}`, stroke: COLORS[i % COLORS.length], width: 1.5 }));
    makePlot(`joint angles: ${what[k]}`, series, () => [bhist.t, ...bhist.a[k]], { ylabel: 'angle (°)', height: 220, yaxis: { space: 24 } }, anglePlots, $('angleplots'));
  }
}

function onBody(b, t) {
  state.body = { tick: b.tick, angles: b.angles };
  placeBody(b);
  bhist.t.push(t);
  for (let k = 0; k < 3; k++) b.angles.forEach((a, j) => bhist.a[k][j]?.push(a[k]));
  while (bhist.t.length && bhist.t[0] < t - WINDOW_S) {
    bhist.t.shift();
    for (const ch of bhist.a) for (const a of ch) if (a.length > bhist.t.length) a.shift();
  }
}

function bodyStep(b) {
  if (!b) return '–';
  const steps = {
    still: 'stand still in the N-pose…',
    moving: 'now walk, bend the knees and ankles…',
    solving: 'solving the calibration…',
  };
  const pct = ` (${Math.round(100 * (b.progress || 0))} %)`;
  if (steps[b.phase]) return steps[b.phase] + pct;
  return b.error ? `calibration failed: ${b.error}` : `${b.source}${b.source === 'calibrated' ? ` (${b.method})` : ''}`;
}

function renderNodeList() {
  const st = state.status?.nodes || [];
  $('nodelist').innerHTML = '';
  state.nodes.forEach((n, i) => {
    const li = document.createElement('li');
    li.dataset.testid = 'node-item';
    if (i === selected) li.className = 'sel';
    const s = st[i];
    const health = s ? (s.present ? `${s.missing + s.late + s.corrupt} lost` : 'absent') : '';
    // Built from elements, not HTML text: a node's name is data, never markup.
    const sw = document.createElement('span');
    sw.className = 'sw';
    sw.style.background = COLORS[i % COLORS.length];
    const st2 = document.createElement('span');
    st2.className = 'st';
    st2.textContent = health;
    li.append(sw, document.createTextNode(n.name), st2);
    li.onclick = () => selectNode(i);
    $('nodelist').appendChild(li);
  });
}

function selectNode(i) {
  selected = i;
  $('node').value = String(i);
  clearHistory();
  renderNodeList();
}
$('node').onchange = () => selectNode(Number($('node').value));

// ---- the stream -----------------------------------------------------------
let hasImu = false, hasFlags = false, t0 = null, plotsDirty = false;

function onFrame(f) {
  state.lastFrame = f;
  state.frames++;
  f.nodes.forEach((q, i) => objects[i]?.quaternion.set(q[1], q[2], q[3], q[0]));
  const imu = !!f.imu, flags = !!f.flags;
  if (imu !== hasImu || flags !== hasFlags) {
    hasImu = imu;
    hasFlags = flags;
    buildPlots();
  }
  if (t0 === null) t0 = f.time_ns;
  const t = (f.time_ns - t0) / 1e9;
  if (f.body && state.bodyModel) onBody(f.body, t);
  hist.t.push(t);
  const q = f.nodes[selected] || [1, 0, 0, 0];
  q.forEach((v, k) => hist.q[k].push(v));
  if (imu) {
    const m = f.imu[selected] || [];
    for (let k = 0; k < 3; k++) {
      hist.gyr[k].push(m[k]);
      hist.acc[k].push(m[3 + k]);
      hist.mag[k].push(m[6 + k]);
    }
  }
  if (flags) {
    const b = f.flags[selected] || 0;
    FLAG_NAMES.forEach((_, k) => hist.flags[k].push((b >> k) & 1 ? k : null));
  }
  while (hist.t.length && hist.t[0] < t - WINDOW_S) {
    hist.t.shift();
    for (const key of ['q', 'gyr', 'acc', 'mag', 'flags']) for (const a of hist[key]) if (a.length > hist.t.length) a.shift();
  }
  plotsDirty = true;
}

function redraw() {
  if (!plotsDirty) return;
  plotsDirty = false;
  for (const p of [...plots, ...anglePlots]) p.u.setData(p.data(), true);
}
timers.push(setInterval(redraw, 100));

function connect() {
  const es = new EventSource('/api/stream?hz=25');
  es.onopen = () => setConn(true);
  es.onmessage = (ev) => {
    if (state.snapshotDone) return;
    onFrame(JSON.parse(ev.data));
    if (SNAPSHOT && state.frames >= SNAPSHOT) {
      // Snapshot: the last frame drawn, then nothing more to load or run.
      es.close();
      for (const id of timers) clearInterval(id);
      redraw();
      pollStatus().finally(() => { state.snapshotDone = true; });
    }
  };
  es.onerror = () => setConn(false); // EventSource reconnects by itself
}

function setConn(on) {
  state.connected = on;
  $('conn').textContent = on ? 'connected' : 'disconnected';
  $('conn').className = `pill ${on ? 'on' : 'off'}`;
}

// ---- status ---------------------------------------------------------------
function fillSelect(sel, values, current, fmt = String) {
  if (sel.options.length !== values.length)
    sel.innerHTML = values.map((v) => `<option value="${v}">${fmt(v)}</option>`).join('');
  if (document.activeElement !== sel) sel.value = String(current);
}

async function pollStatus() {
  try {
    const s = await api('GET', '/api/status');
    state.status = s;
    const present = s.nodes.filter((n) => n.present).length;
    const lost = s.nodes.reduce((a, n) => a + n.missing + n.late + n.corrupt, 0);
    const set = (k, v) => { document.querySelector(`[data-testid=status-${k}]`).textContent = v; };
    set('running', s.running ? 'running' : s.ended ? 'ended' : 'stopped');
    document.querySelector('[data-testid=status-running]').style.color = s.running ? 'var(--ok)' : 'var(--bad)';
    set('rate', `${s.rate_hz} Hz`);
    set('filter', s.filter);
    set('nodes', `${present} / ${s.nodes.length}`);
    set('ticks', s.ticks.toLocaleString('en'));
    set('drops', `${s.server.frames_dropped} frames, ${lost} samples`);
    set('clients', String(s.server.clients));
    set('body', bodyStep(s.body));
    const m = s.mag_calibration;
    const name = (i) => state.nodes[i]?.name ?? `node ${i}`;
    let mtext = '–';
    if (m?.phase === 'sweeping') mtext = `${name(m.node)}: sweeping, ${Math.round(100 * m.coverage)} % of the sphere, ${m.seconds.toFixed(0)} s`;
    else if (m?.phase === 'fitting') mtext = `${name(m.node)}: fitting…`;
    else if (m?.last) mtext = `${name(m.last.node)}: ${m.last.applied ? 'applied' : `refused (${m.last.error || (m.last.checks_failed || []).join('; ')})`}`;
    set('magcal', mtext);
    $('magstate').textContent = m?.phase === 'sweeping' ? mtext : '';
    $('magcal').textContent = m?.phase === 'sweeping' ? 'Stop sweep and fit' : 'Calibrate magnetometer';
    $('bodystep').textContent = s.body ? bodyStep(s.body) : '';
    const r = s.recording || {};
    set('recording', r.active ? `${r.file ?? 'on'}${r.frames !== undefined ? ` (${r.frames})` : ''}` : 'off');
    $('record').textContent = r.active ? 'Stop recording' : 'Record';
    $('record').className = r.active ? 'rec-on' : '';
    fillSelect($('rate'), s.rates, s.rate_hz, (v) => `${v} Hz`);
    fillSelect($('filter'), s.filters, s.filter);
    renderNodeList();
  } catch (e) {
    say(`status: ${e.message}`);
  }
}

async function init() {
  resize();
  render();
  const j = await api('GET', '/api/nodes');
  state.nodes = j.nodes;
  buildNodes(j.nodes);
  $('node').innerHTML = j.nodes.map((n, i) => `<option value="${i}">${n.name}</option>`).join('');
  buildPlots();
  const b = await api('GET', '/api/body').catch(() => null); // a hub without a body model says so
  state.bodyModel = b;
  buildBody(b);
  resize();
  await pollStatus();
  timers.push(setInterval(pollStatus, 1000));
  connect();
}
init().catch((e) => say(`init: ${e.message}`));
