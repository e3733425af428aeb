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
}
window.addEventListener('resize', resize);

function render() {
  requestAnimationFrame(render);
  controls?.update();
  renderer?.render(scene, camera);
  labels.render(scene, camera);
}

// ---- node list and plots --------------------------------------------------
let selected = 0;
let plots = [];
const hist = { t: [], q: [[], [], [], []], gyr: [[], [], []], acc: [[], [], []], mag: [[], [], []], flags: FLAG_NAMES.map(() => []) };

function clearHistory() {
  hist.t.length = 0;
  for (const k of ['q', 'gyr', 'acc', 'mag', 'flags']) for (const a of hist[k]) a.length = 0;
}

function makePlot(title, series, data, opts = {}) {
  const div = document.createElement('div');
  div.className = 'plot';
  div.dataset.testid = 'plot';
  $('plots').appendChild(div);
  const width = Math.max(360, div.clientWidth - 12);
  const u = new uPlot({
    title, width, height: opts.height || 170,
    scales: { x: { time: false }, ...(opts.scales || {}) },
    axes: [
      { stroke: '#8a96a6', grid: { stroke: '#262e3a' }, label: 's' },
      { stroke: '#8a96a6', grid: { stroke: '#262e3a' }, size: 50, ...(opts.yaxis || {}) },
    ],
    series: [{ label: 't' }, ...series],
    legend: { live: false, show: opts.legend !== false },
  }, data, div);
  plots.push({ u, data, div });
}

function buildPlots() {
  $('plots').innerHTML = '';
  plots = [];
  const s = (labels) => labels.map((label, i) => ({ label, stroke: ['#ff6b6b', '#3ecf8e', '#4fb3ff', '#ffd166'][i], width: 1.5 }));
  makePlot('orientation (quaternion, sensor→ENU)', s(['w', 'x', 'y', 'z']), () => [hist.t, ...hist.q], { scales: { y: { range: [-1, 1] } } });
  if (hasImu) {
    makePlot('gyroscope (rad/s)', s(['x', 'y', 'z']), () => [hist.t, ...hist.gyr]);
    makePlot('accelerometer (m/s²)', s(['x', 'y', 'z']), () => [hist.t, ...hist.acc]);
    makePlot('magnetometer (µT)', s(['x', 'y', 'z']), () => [hist.t, ...hist.mag]);
  }
  if (hasFlags) {
    // One row per flag: a bar at row k while flag k is set, nothing while clear.
    const series = FLAG_NAMES.map((label, k) => ({ label, stroke: COLORS[k % COLORS.length], width: 7, points: { show: false } }));
    makePlot('filter flags', series, () => [hist.t, ...hist.flags], {
      height: 300,
      legend: false,
      scales: { y: { range: [-0.6, FLAG_NAMES.length - 0.4] } },
      yaxis: { splits: () => FLAG_NAMES.map((_, k) => k), values: (_, v) => v.map((k) => FLAG_NAMES[k] ?? ''), size: 115 },
    });
  }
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

setInterval(() => {
  if (!plotsDirty) return;
  plotsDirty = false;
  for (const p of plots) p.u.setData(p.data(), true);
}, 100);

function connect() {
  const es = new EventSource('/api/stream?hz=25');
  es.onopen = () => setConn(true);
  es.onmessage = (ev) => onFrame(JSON.parse(ev.data));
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
  await pollStatus();
  setInterval(pollStatus, 1000);
  connect();
}
init().catch((e) => say(`init: ${e.message}`));
