// End-to-end test of the hub's live web view (docs/web.md): starts a real
// `mimu hub` with 7 simulated nodes, opens the page in Debian's headless
// Chromium (driven by playwright-core, no browser download) and checks that
// the page connects, shows 7 nodes, that its orientations match the hub's own
// stream, that Stop/Start/Record from the page take effect, and that the
// screenshots are not blank.
// Usage: node web/test/e2e.mjs --mimu PATH/mimu --web-dir DIR [--out DIR] [--chromium PATH]
//        [--node-modules DIR] (where playwright-core is; default web/node_modules)
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync, existsSync, statSync, writeFileSync } from 'node:fs';
import http from 'node:http';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { createRequire } from 'node:module';

const args = Object.fromEntries(
  process.argv.slice(2).reduce((acc, a, i, all) => (a.startsWith('--') ? [...acc, [a.slice(2), all[i + 1]]] : acc), []),
);
if (!args.mimu || !args['web-dir']) {
  console.error('usage: e2e.mjs --mimu PATH --web-dir DIR [--out DIR] [--chromium PATH]');
  process.exit(2);
}
const webDir = resolve(args['web-dir']);
const outDir = resolve(args.out || join(webDir, '..', 'web-test'));
const chromePath = args.chromium || '/usr/bin/chromium';
const nm = args['node-modules'] ? resolve(args['node-modules']) : '';
const { chromium } = createRequire(nm ? join(nm, 'x.js') : import.meta.url)('playwright-core');
mkdirSync(outDir, { recursive: true });

let passed = 0, failed = 0;
function check(name, ok, detail = '') {
  if (ok) passed++;
  else failed++;
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${name}${detail ? ` — ${detail}` : ''}`);
  return ok;
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function until(what, fn, ms = 10000) {
  const t = Date.now();
  for (;;) {
    const v = await fn().catch(() => undefined);
    if (v) return v;
    if (Date.now() - t > ms) throw new Error(`timed out waiting for ${what}`);
    await sleep(100);
  }
}

// ---- the hub --------------------------------------------------------------
const work = mkdtempSync(join(tmpdir(), 'mimu-web-e2e-'));
const hub = spawn(args.mimu, ['hub', '--port', '0', '--web-dir', webDir, '--record-dir', work], {
  stdio: ['ignore', 'pipe', 'pipe'],
});
let hubOut = '';
hub.stdout.on('data', (d) => { hubOut += d; });
hub.stderr.on('data', (d) => { hubOut += d; });
let browser = null;
const cleanup = async () => {
  await browser?.close().catch(() => {});
  hub.kill('SIGTERM');
  rmSync(work, { recursive: true, force: true });
};
const watchdog = setTimeout(async () => {
  console.error('FAIL: the test took longer than 400 s');
  await cleanup();
  process.exit(1);
}, 400000);

function getJson(port, path, method = 'GET', token) {
  return new Promise((res, rej) => {
    const req = http.request({ host: '127.0.0.1', port, path, method,
      headers: token ? { Authorization: `Bearer ${token}` } : {} }, (r) => {
      let b = '';
      r.on('data', (d) => { b += d; });
      r.on('end', () => { try { res(JSON.parse(b)); } catch (e) { rej(e); } });
    });
    req.on('error', rej);
    req.end();
  });
}

// The hub's own SSE stream, kept as tick -> quaternions.
function hubStream(port) {
  const frames = new Map();
  const req = http.get({ host: '127.0.0.1', port, path: '/api/stream?hz=100' }, (r) => {
    let buf = '';
    r.setEncoding('utf8');
    r.on('data', (d) => {
      buf += d;
      let i;
      while ((i = buf.indexOf('\n\n')) >= 0) {
        const ev = buf.slice(0, i);
        buf = buf.slice(i + 2);
        if (!ev.startsWith('data: ')) continue;
        const f = JSON.parse(ev.slice(6));
        frames.set(f.tick, f);
        if (frames.size > 3000) frames.delete(frames.keys().next().value);
      }
    });
  });
  req.on('error', () => {});
  return { frames, close: () => req.destroy() };
}

// Angle between two unit quaternions [w,x,y,z], degrees (q and -q alike).
function angleDeg(a, b) {
  const na = Math.hypot(...a), nb = Math.hypot(...b);
  const d = Math.abs(a.reduce((s, v, k) => s + v * b[k], 0)) / (na * nb);
  return (2 * Math.acos(Math.min(1, d)) * 180) / Math.PI;
}

// Width, height of a PNG from its IHDR.
const pngSize = (buf) => [buf.readUInt32BE(16), buf.readUInt32BE(20)];

async function screenshot(page, name) {
  const file = join(outDir, name);
  const buf = await page.screenshot({ path: file, fullPage: true });
  const [w, h] = pngSize(buf);
  check(`screenshot ${name}`, buf.subarray(1, 4).toString() === 'PNG' && buf.length > 30000 && w >= 1200 && h >= 700,
    `${(buf.length / 1024).toFixed(0)} KiB, ${w}x${h}, ${file}`);
  return buf;
}

// Distinct colours of the 3D canvas (read back; preserveDrawingBuffer is on).
const canvasColours = (page) => page.evaluate(() => {
  const src = document.querySelector('[data-testid=canvas3d]');
  if (!src) return 0;
  const c = document.createElement('canvas');
  c.width = 240; c.height = 120;
  const g = c.getContext('2d');
  g.drawImage(src, 0, 0, c.width, c.height);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  const seen = new Set();
  for (let i = 0; i < d.length; i += 4) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
  return seen.size;
});

try {
  const port = await until('the hub to listen', async () => Number(/listening on [\d.]+:(\d+)/.exec(hubOut)?.[1]), 120000);
  const token = await until('the token', async () => /token: (\S+)/.exec(hubOut)?.[1], 5000);
  console.log(`hub on port ${port}`);
  const stream = hubStream(port);
  // The test's own stream is one client of the hub; the page will be another.
  const clientsBefore = await until('the test\'s stream to count', async () => {
    const c = (await getJson(port, '/api/status')).server.clients;
    return c >= 1 && c;
  }, 5000).catch(() => 0);
  check('the test\'s stream counts as a client', clientsBefore === 1, `${clientsBefore}`);

  // A fresh profile per run (launchPersistentContext passes it as --user-data-dir).
  browser = await chromium.launchPersistentContext(join(work, 'chromium-profile'), {
    executablePath: chromePath,
    viewport: { width: 1400, height: 900 },
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
  const page = browser.pages()[0] || await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  // The wrong-token check below makes the browser log its 401; anything else counts.
  page.on('console', (m) => { if (m.type() === 'error' && !/status of 401/.test(m.text())) errors.push(m.text()); });
  await page.goto(`http://127.0.0.1:${port}/#token=${token}`);

  // Connects and shows 7 nodes.
  await until('the page to connect', () => page.evaluate(() => window.mimu?.connected && window.mimu.frames > 5), 15000);
  check('page connects to the stream', true);
  check('WebGL available', await page.evaluate(() => window.mimu.webgl));
  const labels = await page.locator('[data-testid=node-label]').allTextContents();
  check('7 node labels in the 3D view', labels.length === 7, labels.join(', '));
  check('labels are the hub\'s node names', labels[0] === 'pelvis' && labels.includes('foot_l'));
  await until('the status', () => page.evaluate(() => document.querySelector('[data-testid=status-nodes]').textContent === '7 / 7'), 5000)
    .then(() => check('status shows 7 / 7 nodes', true), (e) => check('status shows 7 / 7 nodes', false, e.message));
  check('7 nodes in the list', (await page.locator('[data-testid=node-item]').count()) === 7);
  // The page's own stream is counted: the hub says 2 clients and the page shows it.
  await until('the page to count itself', () => page.evaluate(() => document.querySelector('[data-testid=status-clients]').textContent === '2'), 5000)
    .then(() => check('status counts the page as a client (2)', true), (e) => check('status counts the page as a client (2)', false, e.message));
  check('the hub counts 2 clients', (await getJson(port, '/api/status')).server.clients === 2);
  // Labels: the rate and filter menus, and every plot's y axis with its unit.
  const menuLabels = await page.evaluate(() => ['rate', 'filter'].map((id) => document.querySelector(`label[for=${id}]`)?.textContent));
  check('the rate and filter menus are labelled', menuLabels[0] === 'node rate' && menuLabels[1] === 'filter', menuLabels.join(', '));
  const axes = await page.evaluate(() => window.mimu.plotAxes());
  const yOf = (re) => axes.find((a) => re.test(a.title))?.y || '';
  check('gyroscope plot: y axis in rad/s', /\(rad\/s\)$/.test(yOf(/^gyroscope/)), yOf(/^gyroscope/));
  check('accelerometer plot: y axis in m/s²', /\(m\/s²\)$/.test(yOf(/^accelerometer/)), yOf(/^accelerometer/));
  check('every plot has a y-axis label', axes.length >= 7 && axes.every((a) => a.y), axes.map((a) => a.y).join(' | '));

  // The page's quaternions match the hub's stream at the same tick.
  let worst = 0, compared = 0;
  for (let k = 0; k < 10; k++) {
    const { tick, quats } = await page.evaluate(() => ({ tick: window.mimu.lastFrame.tick, quats: window.mimu.nodeQuats() }));
    const ref = await until(`tick ${tick} in the hub's stream`, async () => stream.frames.get(tick), 3000).catch(() => null);
    if (ref && quats.length === 7) {
      compared++;
      for (let i = 0; i < 7; i++) worst = Math.max(worst, angleDeg(quats[i], ref.nodes[i]));
    }
    await sleep(150);
  }
  check('orientations match the hub\'s stream (10 samples, 7 nodes)', compared >= 8 && worst < 0.5,
    `${compared} compared, worst ${worst.toFixed(4)}°`);
  // And the page is current: its frame is within a second of the hub's newest (1000 ticks at 1 kHz; slack for a loaded machine).
  {
    const tick = await page.evaluate(() => window.mimu.lastFrame.tick);
    const newest = Math.max(...stream.frames.keys());
    check('the page keeps up with the hub', newest - tick <= 1000, `page tick ${tick}, hub's newest ${newest}`);
  }

  await sleep(1200); // the plots fill, the status refreshes
  const colours = await canvasColours(page);
  check('3D canvas is not blank', colours > 50, `${colours} distinct colours`);
  check('plots drawn', (await page.locator('[data-testid=plot] canvas').count()) >= 1);
  await screenshot(page, 'web-running.png');

  // The body: the page draws the figure and calibrates it against the running
  // (simulated) suit: stand still, then walk; then its joint angles are the
  // hub's for the same tick.
  const model = await page.evaluate(() => window.mimu.bodyModel);
  check('the page has the hub\'s body model', model?.model === 'lower_body' && model.joints.length === 6,
    model ? `${model.model}, ${model.joints.map((j) => j.name).join(' ')}` : 'none');
  await until('body frames', () => page.evaluate(() => window.mimu.body?.angles?.length === 6), 5000)
    .then(() => check('the page receives joint angles', true), (e) => check('the page receives joint angles', false, e.message));
  const bodyColours = await page.evaluate(() => {
    const src = document.querySelector('[data-testid=canvasbody]');
    if (!src) return 0;
    const c = document.createElement('canvas');
    c.width = 120; c.height = 140;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0, c.width, c.height);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 4) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    return seen.size;
  });
  check('the body view is drawn', bodyColours > 20, `${bodyColours} distinct colours`);
  // The simulated subject can stop at once only from full pace, which it
  // reaches 5 s into the hub's time (3 s of rest, a 2 s ramp; 1 kHz ticks);
  // a loaded sanitizer run can play slower than the wall clock.
  await until('5.5 s of the hub\'s walk', async () => Math.max(...[...stream.frames.keys()]) >= 5500, 60000).catch(() => {});
  const calsBefore = (await getJson(port, '/api/body')).calibration.calibrations;
  await page.click('[data-testid=btn-body-calibrate]');
  await until('the still phase', () => page.evaluate(() => /stand still/.test(document.querySelector('[data-testid=body-step]').textContent)), 5000)
    .then(() => check('the page asks to stand still', true), (e) => check('the page asks to stand still', false, e.message));
  await until('the moving phase', () => page.evaluate(() => /walk/.test(document.querySelector('[data-testid=body-step]').textContent)), 10000)
    .then(() => check('then to walk', true), (e) => check('then to walk', false, e.message));
  const cal = await until('the calibration', async () => {
    const b = (await getJson(port, '/api/body')).calibration;
    return b.phase === 'idle' && (b.calibrations > calsBefore || b.error) && b;
  }, 60000).catch((e) => ({ error: e.message }));
  check('calibrated from the page', cal.source === 'calibrated' && cal.calibrations === calsBefore + 1 && !cal.error,
    `${cal.source} ${cal.method ?? ''} ${cal.error ?? ''}`);
  await until('the page to show it', () => page.evaluate(() => /^calibrated/.test(document.querySelector('[data-testid=status-body]').textContent)), 5000)
    .then(() => check('the page shows the calibration', true), (e) => check('the page shows the calibration', false, e.message));
  {
    let worstDeg = 0, same = 0;
    for (let k = 0; k < 10; k++) {
      const b = await page.evaluate(() => window.mimu.body);
      const ref = await until(`tick ${b.tick} in the hub's stream`, async () => stream.frames.get(b.tick), 3000).catch(() => null);
      if (ref?.body) {
        same++;
        b.angles.forEach((a, j) => a.forEach((v, c) => { worstDeg = Math.max(worstDeg, Math.abs(v - ref.body.angles[j][c])); }));
      }
      await sleep(150);
    }
    check('the page\'s joint angles are the hub\'s of the same tick (10 samples, 6 joints × 3)', same >= 8 && worstDeg < 1e-6,
      `${same} compared, largest difference ${worstDeg.toExponential(2)}°`);
    const knee = await page.evaluate(() => {
      const i = window.mimu.bodyModel.joints.findIndex((j) => j.name === 'knee_r');
      return i;
    });
    // The simulated subject walks on after the calibration, back to full
    // pace over 2 s: the knee is judged over the 1.5 s (more than a
    // stride) that follow that ramp.
    const latestTick = () => Math.max(...[...stream.frames.keys()]);
    const calibratedTick = latestTick();
    await until('2.5 s of walking after the calibration', async () => latestTick() >= calibratedTick + 2500, 20000).catch(() => {});
    const flex = [...stream.frames.values()].filter((f) => f.body).slice(-150).map((f) => f.body.angles[knee][0]);
    check('walking bends the right knee (flexion range > 20°)', Math.max(...flex) - Math.min(...flex) > 20,
      `${Math.min(...flex).toFixed(1)}° to ${Math.max(...flex).toFixed(1)}°`);
  }
  // Heading reset over HTTP: refused without the token; with it every
  // segment takes the pelvis' heading at that tick.
  {
    const refused = await getJson(port, '/api/body/heading_reset', 'POST');
    check('heading reset without the token is refused', refused.ok === false && /token/.test(refused.error), JSON.stringify(refused));
    const r = await getJson(port, '/api/body/heading_reset', 'POST', token);
    check('heading reset with the token', r.ok === true && Number.isFinite(r.heading_deg), JSON.stringify(r));
    await page.click('[data-testid=btn-heading-reset]');
    await until('the page\'s reset', () => page.evaluate(() => /heading reset: ok/.test(document.querySelector('[data-testid=msg]').textContent)), 5000)
      .then(() => check('Heading reset from the page', true), (e) => check('Heading reset from the page', false, e.message));
  }
  await sleep(1500);
  await screenshot(page, 'web-body.png');

  // Magnetometer calibration of node 2 from the page: the sweep's coverage
  // fills in the status, the second press fits it, and the hub applies it
  // (the gate passed) or names why not.
  await page.selectOption('[data-testid=node-select]', '2');
  await page.click('[data-testid=btn-magcal]');
  const swept = await until('the sweep to cover the sphere', async () => {
    const m = (await getJson(port, '/api/status')).mag_calibration;
    return m.phase === 'sweeping' && m.coverage > 0.7 && m;
  }, 90000).catch(() => null);
  check('the sweep fills the sphere (status coverage)', !!swept, swept ? `${(100 * swept.coverage).toFixed(0)} % in ${swept.seconds.toFixed(0)} s` : 'no');
  check('the page shows the coverage', await page.evaluate(() => /sweeping, \d+ % of the sphere/.test(document.querySelector('[data-testid=status-magcal]').textContent)));
  await page.click('[data-testid=btn-magcal]');
  const fitted = await until('the fit', async () => {
    const m = (await getJson(port, '/api/status')).mag_calibration;
    return m.phase === 'idle' && m.last && m;
  }, 60000).catch(() => null);
  check('the sweep is fitted, gated and applied to node 2', fitted?.last?.node === 2 && fitted.last.passed && fitted.last.applied,
    fitted ? JSON.stringify(fitted.last).slice(0, 300) : 'no');
  await until('the page to say applied', () => page.evaluate(() => /applied/.test(document.querySelector('[data-testid=status-magcal]').textContent)), 5000)
    .then(() => check('the page shows it applied', true), (e) => check('the page shows it applied', false, e.message));
  await page.selectOption('[data-testid=node-select]', '0');

  // Stop from the page.
  await page.click('[data-testid=btn-stop]');
  const stopped = await until('the hub to stop', async () => {
    const s = await getJson(port, '/api/status');
    return !s.running && s;
  }, 5000).catch(() => null);
  check('Stop from the page stops the hub', !!stopped);
  if (stopped) {
    await sleep(700);
    const s2 = await getJson(port, '/api/status');
    check('ticks stop advancing', s2.ticks === stopped.ticks, `${stopped.ticks} -> ${s2.ticks}`);
    await until('the page to show stopped', () => page.evaluate(() => document.querySelector('[data-testid=status-running]').textContent === 'stopped'), 3000)
      .then(() => check('page shows stopped', true), (e) => check('page shows stopped', false, e.message));
    await screenshot(page, 'web-stopped.png');
  }

  // Start from the page.
  const tickBefore = await page.evaluate(() => window.mimu.lastFrame.tick);
  await page.click('[data-testid=btn-start]');
  const running = await until('the hub to run', async () => (await getJson(port, '/api/status')).running, 5000).catch(() => false);
  check('Start from the page starts the hub', running);
  const t1 = (await getJson(port, '/api/status')).ticks;
  await sleep(500);
  const t2 = (await getJson(port, '/api/status')).ticks;
  check('ticks advance again', t2 > t1, `${t1} -> ${t2}`);
  await until('new frames on the page', () => page.evaluate((t) => window.mimu.lastFrame.tick > t, tickBefore), 5000)
    .then(() => check('the page receives frames again', true), (e) => check('the page receives frames again', false, e.message));

  // Record from the page.
  await page.fill('[data-testid=rec-file]', 'e2e.csv');
  await page.click('[data-testid=btn-record]');
  const rec = await until('recording', async () => (await getJson(port, '/api/status')).recording?.active, 5000).catch(() => false);
  check('Record from the page starts a recording', rec);
  await sleep(500);
  await page.click('[data-testid=btn-record]');
  const recOff = await until('recording to stop', async () => !(await getJson(port, '/api/status')).recording?.active, 5000).catch(() => false);
  check('a second click stops it', recOff);
  const f = join(work, 'e2e.csv');
  check('the recording is on disk', existsSync(f) && statSync(f).size > 1000, existsSync(f) ? `${statSync(f).size} bytes` : 'missing');

  // Without the token: refused, and the page says so.
  await page.fill('[data-testid=token]', 'wrong');
  await page.click('[data-testid=btn-stop]');
  await until('an error', () => page.evaluate(() => /stop: /.test(document.querySelector('[data-testid=msg]').textContent) && !/ok$/.test(document.querySelector('[data-testid=msg]').textContent)), 3000)
    .then(() => check('a wrong token is refused and shown', true), (e) => check('a wrong token is refused and shown', false, e.message));
  check('the hub still runs', (await getJson(port, '/api/status')).running);

  check('no errors in the page', errors.length === 0, errors.slice(0, 3).join(' | '));
  stream.close();
} catch (e) {
  check('e2e', false, e.stack || e.message);
  console.log(hubOut.slice(-2000));
}
clearTimeout(watchdog);
await cleanup();
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
