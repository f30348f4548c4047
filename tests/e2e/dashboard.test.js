// Browser end to end: Debian's chromium driven by playwright-core against a server this test starts on port 0.
'use strict';
const { test, before, after } = require('node:test');
const assert = require('node:assert');
const { spawn } = require('node:child_process');
const path = require('node:path');
const fs = require('node:fs');
const dgram = require('node:dgram');
const { chromium } = require('playwright-core');

const binary = process.env.ENCIRCLE_BINARY;
const screenshotDir = process.env.ENCIRCLE_SCREENSHOT_DIR || path.dirname(binary);
let server, port, browser, page;
const pageErrors = [];

const os = require('node:os');
const { execFileSync } = require('node:child_process');
const logsDir = fs.mkdtempSync(path.join(os.tmpdir(), 'encircle-e2e-logs-'));
const scenario = path.join(__dirname, '..', '..', 'scenarios', 'paper.json');
// Rigs for the picker: the shipped recorded-poses rig with its files made absolute, and a live one on a free port.
const rigsDir = fs.mkdtempSync(path.join(os.tmpdir(), 'encircle-e2e-rigs-'));
// Two UDP ports nobody sends to: below the kernel's ephemeral range, from the pid (a port in use would only keep
// the rig from starting, which the test would report).
const silentPorts = [20000 + 2 * (process.pid % 6000), 20001 + 2 * (process.pid % 6000)];
{
  const shipped = path.join(__dirname, '..', '..', 'rigs');
  const recorded = JSON.parse(fs.readFileSync(path.join(shipped, 'recorded-poses.json'), 'utf8'));
  for (const f of Object.values(recorded.files)) f.path = path.resolve(shipped, f.path);
  fs.writeFileSync(path.join(rigsDir, 'recorded-poses.json'), JSON.stringify(recorded));
  fs.writeFileSync(path.join(rigsDir, 'live.json'), JSON.stringify({
    type: 'pose_stream', targets: ['target1'], listen: '127.0.0.1:0', silence_timeout: 0.2 }));
  // A camera rig whose streams nobody sends: it waits for them, and says so.
  const yaml = path.join(shipped, 'standin-camera.yaml');
  fs.writeFileSync(path.join(rigsDir, 'silent-camera.json'), JSON.stringify({
    type: 'camera', targets: ['t1'], camera: { agents: [
      { stream: `udp://127.0.0.1:${silentPorts[0]}`, intrinsics: yaml }, { stream: `udp://127.0.0.1:${silentPorts[1]}`, intrinsics: yaml }],
    marker_ids: [3], marker_size: 0.2 } }));
  // A rig that would listen on every address: listed, but only the operator may start it.
  fs.writeFileSync(path.join(rigsDir, 'lan.json'), JSON.stringify({
    type: 'pose_stream', targets: ['target1'], listen: '0.0.0.0:0' }));
}

function startServer() {
  // A recorded flight for the replay tests, written by the headless run.
  execFileSync(binary, ['run', '--scenario', scenario, '--steps', '400', '--out', path.join(logsDir, 'flight.jsonl')]);
  // The paper's start with a target near agent 1's straight way through the group: the loop steers it round.
  const crossing = path.join(rigsDir, '..', path.basename(rigsDir) + '-crossing.json');
  fs.writeFileSync(crossing, JSON.stringify({ steps: 60, agents: [[0, 3, 0.5], [0, 6, 0.5]], center_estimate: [0, 0, 0.5],
    targets: [{ start: [0, 0.8, 0.5] }, { start: [0.3, 1.4, 0.5] }, { start: [-0.4, -0.3, 0.5] }],
    gains: { target_max_step: 0.05 } }));
  execFileSync(binary, ['run', '--scenario', crossing, '--out', path.join(logsDir, 'crossing.jsonl')]);
  return new Promise((resolve, reject) => {
    server = spawn(binary, ['serve', '--port', '0', '--speed', '3', '--repeat', '--logs', logsDir, '--rigs', rigsDir],
                   { stdio: ['ignore', 'pipe', 'inherit'] });
    let out = '';
    const timer = setTimeout(() => reject(new Error('server did not start: ' + out)), 15000);
    server.stdout.on('data', (d) => {
      out += d;
      const m = /serving http:\/\/127\.0\.0\.1:(\d+)\//.exec(out);
      if (m) { clearTimeout(timer); resolve(Number(m[1])); }
    });
    server.on('exit', (code) => reject(new Error('server exited with ' + code)));
  });
}

// Coloured pixels per canvas of the page (grey axes, grid and text do not count): a plot that draws no line fails.
// Keyed by the plot's container id (or the canvas id for the views).
function colouredPixels(p) {
  return p.evaluate(() => {
    const out = {};
    for (const c of document.querySelectorAll('canvas')) {
      const owner = c.closest('[id]');
      const key = c.id || (owner ? owner.id : '?');
      // A WebGL canvas (the 3-D view, drawn with preserveDrawingBuffer) is read through a 2-D copy.
      let ctx = c.getContext('2d');
      if (!ctx) {
        const copy = document.createElement('canvas');
        copy.width = c.width; copy.height = c.height;
        ctx = copy.getContext('2d');
        ctx.drawImage(c, 0, 0);
      }
      const d = ctx.getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4)
        if (d[i + 3] > 0 && Math.max(d[i], d[i + 1], d[i + 2]) - Math.min(d[i], d[i + 1], d[i + 2]) > 60) n++;
      out[key] = (out[key] || 0) + n;
    }
    return out;
  });
}

// Waits (the plots are drawn at most 10 times a second, slower on a loaded machine) until every canvas of `ids`
// has more than 200 coloured pixels; fails naming the counts.
async function expectDrawn(p, ids, what) {
  let pixels = {};
  // The 3-D view is not drawn while scrolled out of sight: bring it in first.
  if (ids.includes('view3d')) await p.locator('#view3d').scrollIntoViewIfNeeded();
  await until(what, async () => {
    pixels = await colouredPixels(p);
    return ids.every((id) => (pixels[id] || 0) > 200);
  }).catch(() => assert.fail(`${what}: coloured pixels per canvas ${JSON.stringify(pixels)}`));
  await p.evaluate(() => window.scrollTo(0, 0));
}

async function until(what, fn, ms = 15000) {
  const t0 = Date.now();
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() - t0 > ms) throw new Error('timed out waiting for ' + what);
    await new Promise((r) => setTimeout(r, 100));
  }
}

before(async () => {
  port = await startServer();
  browser = await chromium.launch({
    executablePath: '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
           '--disable-component-update', '--disable-sync', '--no-first-run'],
  });
  page = await browser.newPage({ viewport: { width: 1280, height: 720 } });
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });
  await page.goto(`http://127.0.0.1:${port}/`);
});

after(async () => {
  if (browser) await browser.close();
  if (server) server.kill('SIGTERM');
  fs.rmSync(logsDir, { recursive: true, force: true });
  fs.rmSync(rigsDir, { recursive: true, force: true });
});

test('the page loads, connects and draws without errors', async () => {
  await until('connected', () => page.evaluate(() => document.getElementById('connection').textContent === 'connected'));
  assert.strictEqual(await page.evaluate(() => document.querySelectorAll('.uplot').length), 3);
  assert.match(await page.title(), /encircle/);
});

test('the plots\' values change over time', async () => {
  const first = await until('plotted points', () => page.evaluate(() => window.encircle.plotted() >= 3 && window.encircle.latest().k));
  const later = await until('newer steps', () => page.evaluate((k) => (window.encircle.latest().k > k + 5 ? window.encircle.latest().k : 0), first));
  assert.ok(later > first);
  const xs = await page.evaluate(() => window.encircle.plotData('plot-as')[0]);
  assert.ok(xs.length >= 5 && xs[xs.length - 1] > xs[0], 'the AS error plot has advancing steps');
  await until('readout', async () => /k \d+/.test(await page.textContent('#readout')));
  // The picture in the README: the paper's scenario once the agents circle.
  await until('k >= 80', () => page.evaluate(() => window.encircle.latest().k >= 80));
  // Every plot and view draws data in a simulated run, the centre estimation error included (it was blank: a
  // NaN series broke uPlot's y range).
  await expectDrawn(page, ['plot-as', 'plot-radius', 'plot-center', 'top', 'side', 'view3d'], 'every plot and view draws data');
  // Every step is plotted, not one per state: the AS error plot's steps are consecutive from 0.
  const ks = await page.evaluate(() => window.encircle.plotData('plot-as')[0]);
  assert.strictEqual(ks[0], 0);
  assert.ok(ks.every((k, i) => i === 0 || k === ks[i - 1] + 1), 'no step missing between two states');
  fs.mkdirSync(screenshotDir, { recursive: true });
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard.png') });
});

test('moving a gain slider changes the gain the server reports', async () => {
  await page.locator('[aria-label="beta slider"]').evaluate((el) => {
    el.value = '-0.7';
    el.dispatchEvent(new Event('input', { bubbles: true }));
  });
  await until('server beta -0.7', () => page.evaluate(() => window.encircle.latest().gains.beta === -0.7));
  // The number field takes an exact value; outside the proven range it is accepted and flagged with the range.
  await page.fill('[aria-label="beta"]', '-1.7');
  await page.press('[aria-label="beta"]', 'Enter');
  await until('server beta -1.7', () => page.evaluate(() => window.encircle.latest().gains.beta === -1.7));
  await until('flag shown', () => page.evaluate(() => document.querySelector('[data-gain="beta"]').classList.contains('outside')));
  assert.match(await page.textContent('[data-gain="beta"] .range'), /outside the proven range \(-1\.57735, -0\.42265\]/);
  // A refused value is shown to the person and the field returns to the gain in force.
  await page.fill('[aria-label="beta"]', '0.5');
  await page.press('[aria-label="beta"]', 'Enter');
  await until('error shown', () => page.evaluate(() => document.getElementById('messages').textContent.includes('|1 + beta| >= 1')));
  assert.strictEqual(await page.evaluate(() => window.encircle.latest().gains.beta), -1.7);
});

test('every gain\'s field, under "More parameters" too, sits inside the gains panel', async () => {
  // Long names (vertical_excitation_period, imm_switch_probability) pushed their fields past the panel's edge.
  const outside = await page.evaluate(() => {
    for (const d of document.querySelectorAll('aside.gains details')) d.open = true;
    const panel = document.querySelector('aside.gains').getBoundingClientRect();
    const fields = [...document.querySelectorAll('aside.gains .gain input, aside.gains .gain select')];
    const out = fields.filter((f) => { const r = f.getBoundingClientRect(); return r.right > panel.right + 0.5 || r.left < panel.left - 0.5; })
      .map((f) => f.closest('.gain').dataset.gain);
    for (const d of document.querySelectorAll('aside.gains details')) d.open = false;
    return { count: fields.length, out };
  });
  assert.ok(outside.count > 40, `gain fields found: ${outside.count}`);
  assert.deepStrictEqual(outside.out, [], 'fields past the panel\'s edge');
});

test('the controller is switched live from the panel, and the agents close on their points', async () => {
  // Both choices sit above the sliders, not under "More parameters".
  assert.ok(await page.isVisible('#gains-main [aria-label="controller"]'), 'the controller choice is in view');
  assert.ok(await page.isVisible('#gains-main [aria-label="estimator"]'), 'the estimator choice is in view');
  await page.fill('[aria-label="beta"]', '-0.85');
  await page.press('[aria-label="beta"]', 'Enter');
  await until('server beta -0.85', () => page.evaluate(() => window.encircle.latest().gains.beta === -0.85));
  // (18) trails each point by about 0.3 m; steering to where the point will be removes that within a few steps.
  const trailing = () => page.evaluate(() => {
    const m = window.encircle.latest();
    return m.k > 60 ? Math.max(...m.agent_error_norms) : null;
  });
  await until('settled under (18)', async () => (await trailing()) > 0.2, 30000);
  await page.selectOption('[aria-label="controller"]', 'feedforward');
  await until('server controller feedforward', () => page.evaluate(() => window.encircle.latest().gains.controller === 'feedforward'));
  await until('agents on their points', async () => { const e = await trailing(); return e !== null && e < 0.05; }, 30000);
  await page.locator('#gains-main').scrollIntoViewIfNeeded();
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-controller-feedforward.png') });
  await page.selectOption('[aria-label="controller"]', 'paper');
  await until('server controller paper', () => page.evaluate(() => window.encircle.latest().gains.controller === 'paper'));
  // The estimator choice offers every estimator the server has, the IMM among them, and switches live.
  const estimators = await page.$$eval('[aria-label="estimator"] option', (os) => os.map((o) => o.value));
  assert.deepStrictEqual(estimators, ['paper', 'kalman', 'imm']);
  await page.selectOption('[aria-label="estimator"]', 'imm');
  await until('server estimator imm', () => page.evaluate(() => window.encircle.latest().gains.estimator === 'imm'));
  // The scenario is 300 steps and the server repeats it: 20 steps on may be in the next run, whose first steps
  // are the start transient. So: 20 steps on in this run, or past step 50 of a later one.
  const atSwitch = await page.evaluate(() => ({ k: window.encircle.latest().k, run: window.encircle.latest().run }));
  await until('steps go on under the IMM', () => page.evaluate((at) => {
    const m = window.encircle.latest();
    return m.run === at.run ? m.k > at.k + 20 : m.k > 50;
  }, atSwitch));
  const asError = await page.evaluate(() => window.encircle.latest().as_error_norm);
  assert.ok(Number.isFinite(asError) && asError < 0.5, `the IMM keeps the encirclement (|e| = ${asError} m)`);
  await page.locator('#gains-main').scrollIntoViewIfNeeded();
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-estimator-imm.png') });
  await page.selectOption('[aria-label="estimator"]', 'paper');
  await until('server estimator paper', () => page.evaluate(() => window.encircle.latest().gains.estimator === 'paper'));
  assert.deepStrictEqual(pageErrors, []);
});

test('switching the source to another scenario restarts the view', async () => {
  const runBefore = await page.evaluate(() => window.encircle.latest().run);
  await page.selectOption('#source', 'scenario:paper-drift');
  await until('new run', () => page.evaluate((r) => window.encircle.latest().run !== r, runBefore));
  await until('new source in hello', () => page.evaluate(() => window.encircle.hello().source.name === 'paper-drift'));
  const k = await page.evaluate(() => window.encircle.latest().k);
  assert.ok(k < 50, `the view restarted from the new run's first steps (k = ${k})`);
  // The plots hold the new run only: emptied at the switch, then filled from its history (an answer that can
  // take a while on a slow server, so waited for) and its states, never beyond its newest step.
  await until('the plots hold the new run', () => page.evaluate(() => {
    const xs = window.encircle.plotData('plot-as')[0];
    return xs.length > 0 && xs[0] === 0 && xs[xs.length - 1] <= window.encircle.latest().k;
  }));
  await until('the new run plays', () => page.evaluate(() => window.encircle.latest().k >= 10));
  assert.strictEqual(await page.inputValue('#speed'), '3', 'the speed picker shows the server\'s speed');
  assert.deepStrictEqual(pageErrors, []);
});

test('sensor faults are counted in the readout and ticked in red under the plots\' x axes', async () => {
  // scenarios/faults.json: agent 1's range to target 2 frozen for steps 150-189, target 3 jumping 1.5 m at 300.
  await page.selectOption('#source', 'scenario:faults');
  await until('faults', () => page.evaluate(() => window.encircle.hello().source.name === 'faults'));
  await until('k >= 200', () => page.evaluate(() => window.encircle.latest().k >= 200), 40000);
  await page.click('#pause');
  await until('paused', () => page.evaluate(() => !window.encircle.latest().playing));
  const k = await page.evaluate(() => window.encircle.latest().k);
  // The readout's count is the run's, from the server; the plots' flags are every step's: they agree.
  const frozenFlagged = await until('every step plotted', () => page.evaluate((k) => {
    const f = window.encircle.flags();
    return f.length === k + 1 ? f.filter((bits) => bits & (1 << 8)).length : 0;
  }, k));
  assert.ok(frozenFlagged >= 25, `${frozenFlagged} steps flagged frozen`);
  const text = await page.textContent('#readout [data-fault="range_frozen"]');
  assert.match(text, new RegExp(`frozen range · ${frozenFlagged} steps`));
  assert.strictEqual(await page.isVisible('#readout [data-fault="range_off_track"]'), false, 'no camera: no off-track range');
  // Ticks: red pixels just under the AS plot's box over steps 150-189, next to none over steps 60-99.
  await until('the whole run in view', () => page.evaluate(() => window.encircle.scale('plot-as').min <= 60));
  const redTicks = async () => {
    await new Promise((r) => setTimeout(r, 300));  // the plots redraw at most 10 times a second
    return page.evaluate(() => {
      const c = document.querySelector('#plot-as canvas');
      const box = window.encircle.plotBox('plot-as');
      const strip = (k0, k1) => {
        const x0 = Math.round(window.encircle.xPos('plot-as', k0)), x1 = Math.round(window.encircle.xPos('plot-as', k1));
        const y0 = Math.round(box.top + box.height + 1 * devicePixelRatio);
        const d = c.getContext('2d').getImageData(x0, y0, Math.max(1, x1 - x0), Math.round(4 * devicePixelRatio)).data;
        let n = 0;
        for (let i = 0; i < d.length; i += 4) n += d[i] > 150 && d[i + 1] < 90 && d[i + 2] < 100;
        return n;
      };
      return { faults: strip(150, 189), clean: strip(60, 99) };
    });
  };
  const red = await redTicks();
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-sensor-faults.png') });
  // A narrow window: the plots stack and shrink, and the ticks still sit under their axis.
  await page.setViewportSize({ width: 800, height: 900 });
  const narrow = await redTicks();
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-sensor-faults-800.png'), fullPage: true });
  await page.locator('#plot-as').screenshot({ path: path.join(screenshotDir, 'dashboard-sensor-faults-800-as.png') });
  await page.setViewportSize({ width: 1280, height: 720 });
  await page.click('#play');
  assert.ok(red.faults > 20 && red.faults > 5 * red.clean, `red tick pixels ${JSON.stringify(red)}`);
  assert.ok(narrow.faults > 10 && narrow.faults > 5 * narrow.clean, `red tick pixels at 800 wide ${JSON.stringify(narrow)}`);
  assert.deepStrictEqual(pageErrors, []);
});

test('a camera scenario shows each agent\'s newest image in the Cameras panel, and only then', async () => {
  assert.strictEqual(await page.evaluate(() => document.getElementById('cameras').hidden), true, 'no cameras: no panel');
  await page.selectOption('#source', 'scenario:paper-camera');
  await until('paper-camera', () => page.evaluate(() => window.encircle.hello().source.name === 'paper-camera'));
  await until('the panel shows', () => page.evaluate(() => !document.getElementById('cameras').hidden));
  // Each image: a decoded 640 x 480 JPEG with the markers found outlined in green (coloured pixels, counted).
  const counts = () => page.evaluate(() => [1, 2].map((i) => {
    const img = document.getElementById(`camera${i}`);
    if (!img.complete || img.naturalWidth === 0) return { width: 0, coloured: 0 };
    const c = document.createElement('canvas');
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    const ctx = c.getContext('2d');
    ctx.drawImage(img, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let p = 0; p < d.length; p += 4)
      if (Math.max(d[p], d[p + 1], d[p + 2]) - Math.min(d[p], d[p + 1], d[p + 2]) > 60) n++;
    return { width: img.naturalWidth, coloured: n };
  }));
  let seen = [];
  await until('both cameras\' images, drawn on', async () => {
    seen = await counts();
    return seen.every((c) => c.width === 640 && c.coloured > 200);
  }, 20000).catch(() => assert.fail(`camera images: ${JSON.stringify(seen)}`));
  const caption = await page.textContent('#camera1-caption');
  assert.match(caption, /agent 1 · t = \d+\.\d s/);
  // The images keep coming while the panel is open: a later one has a later time.
  const t0 = Number(/t = ([\d.]+)/.exec(caption)[1]);
  await until('a newer image', async () => {
    const m = /t = ([\d.]+)/.exec(await page.textContent('#camera1-caption'));
    return m && Number(m[1]) > t0;
  });
  await page.locator('#cameras').scrollIntoViewIfNeeded();
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-cameras.png'), fullPage: true });
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.selectOption('#source', 'scenario:paper');
  await until('the panel hides with a source without cameras', () => page.evaluate(() =>
    window.encircle.hello().source.name === 'paper' && document.getElementById('cameras').hidden));
  assert.deepStrictEqual(pageErrors, []);
});

test('a camera rig whose streams are silent waits for them and says why', async () => {
  await page.selectOption('#source', 'rig:silent-camera');
  await until('the rig is the source', () => page.evaluate(() => window.encircle.hello().source.name === 'silent-camera'));
  await until('the reason is shown', async () =>
    /waiting for the cameras: agent \d's camera \(udp:\/\/127\.0\.0\.1:\d+\): no stream \(waiting for the sender\)/.test(
      await page.textContent('#readout')));
  await until('a camera rig has the panel', () => page.evaluate(() => !document.getElementById('cameras').hidden));
  await until('no image yet', async () => /agent 1: no image yet/.test(await page.textContent('#camera1-caption')));
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-camera-waiting.png') });
  await page.selectOption('#source', 'scenario:paper');
  await until('paper again', () => page.evaluate(() => window.encircle.hello().source.name === 'paper'));
  assert.deepStrictEqual(pageErrors, []);
});

test('a page opened late plots the run from step 0', async () => {
  await page.selectOption('#source', 'scenario:paper');
  await until('paper again', () => page.evaluate(() => window.encircle.hello().source.name === 'paper'));
  await until('k >= 150', () => page.evaluate(() => window.encircle.latest().k >= 150), 60000);
  const late = await browser.newPage({ viewport: { width: 800, height: 900 } });
  late.on('pageerror', (e) => pageErrors.push(String(e)));
  // The history comes compressed: binary frames (raw DEFLATE), each far smaller than the text it inflates to.
  const binaryFrames = [];
  late.on('websocket', (ws) => ws.on('framereceived', (f) => { if (typeof f.payload !== 'string') binaryFrames.push(f.payload.length); }));
  await late.goto(`http://127.0.0.1:${port}/`);
  // Read the steps in the same evaluation that sees them: with --repeat the run may begin again right after.
  const xs = await until('history plotted', () => late.evaluate(() => {
    const xs = window.encircle.plotData('plot-as')[0];
    return xs.length > 150 && xs[0] === 0 ? Array.from(xs) : null;
  }));
  assert.ok(xs.every((k, i) => i === 0 || k === xs[i - 1] + 1), 'every step from 0, none missing');
  assert.ok(binaryFrames.length >= 1, 'the history arrived as compressed binary frames');
  assert.ok(binaryFrames[0] < xs.length * 40, `a compressed part of ${binaryFrames[0]} bytes for ${xs.length} steps`);
  await expectDrawn(late, ['plot-as', 'plot-radius', 'plot-center'], 'the late page\'s plots draw data');
  await late.screenshot({ path: path.join(screenshotDir, 'dashboard-late-join.png') });
  await late.close();
  assert.deepStrictEqual(pageErrors, []);
});

test('a log uploaded from the browser appears among the sources', async () => {
  const file = path.join(os.tmpdir(), `uploaded-${process.pid}.jsonl`);
  fs.copyFileSync(path.join(logsDir, 'flight.jsonl'), file);
  await page.setInputFiles('#upload', file);
  const value = `log:replay:${path.basename(file)}`;
  await until('listed', () => page.evaluate((v) => [...document.querySelectorAll('#source option')].some((o) => o.value === v), value));
  assert.ok(fs.existsSync(path.join(logsDir, path.basename(file))));
  fs.rmSync(file);
});

// Picks a log of the logs folder as a replay and waits for its bar; `frames` is the log's length.
async function openReplay(name, frames) {
  await page.selectOption('#source', `log:replay:${name}`);
  await until('replay mode', () => page.evaluate((n) => {
    const s = window.encircle.latest();
    return s.replay && s.replay.mode === 'replay' && s.replay.frames === n;
  }, frames));
  // The bar is drawn on the next animation frame after the state: wait for it (under ASan a frame can lag).
  await until('replay bar shown', () => page.isVisible('#replay-bar'));
}
const seekTo = (k) => page.locator('#scrub').evaluate((el, v) => { el.value = String(v); el.dispatchEvent(new Event('change', { bubbles: true })); }, k);

test('a logged flight replays, and a seek makes the plots jump to that step', async () => {
  await openReplay('flight.jsonl', 400);
  await page.click('#pause');
  await seekTo(250);
  await until('k = 250', () => page.evaluate(() => window.encircle.latest().k === 250));
  // The plots hold the whole log, before and after the seek; the cursor is at the step on screen.
  await until('the whole log plotted', () => page.evaluate(() => {
    const xs = window.encircle.plotData('plot-as')[0];
    return xs.length === 400 && xs[0] === 0 && xs[399] === 399;
  }));
  await until('the bar at 250', async () => /k 250 · frame 251 \/ 400/.test(await page.textContent('#scrub-label')));
  // The log itself can be downloaded from the page.
  assert.ok(await page.isVisible('#export-log'), 'a log source offers its file');
  const href = await page.getAttribute('#export-log', 'href');
  const bytes = await page.evaluate(async (u) => (await (await fetch(u)).arrayBuffer()).byteLength, href);
  assert.strictEqual(bytes, fs.statSync(path.join(logsDir, 'flight.jsonl')).size);
  assert.strictEqual(await page.isDisabled('[aria-label="beta"]'), true, 'recorded gains are not tunable in a replay');
});

test('the readout says when the loop steers round the targets, and when it does not claim b', async () => {
  await openReplay('crossing.jsonl', 60);
  if (await page.evaluate(() => window.encircle.latest().playing)) await page.click('#pause');
  // Step 0 of this run: agent 1's way through the group is turned round it.
  await seekTo(0);
  await until('k = 0', () => page.evaluate(() => window.encircle.latest().k === 0));
  await until('steering shown', () => page.isVisible('#readout [data-flag="steered_clear"]'));
  assert.match(await page.textContent('#readout [data-flag="steered_clear"]'), /steering round the targets/);
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-steered-clear.png') });
  await seekTo(40);
  await until('k = 40', () => page.evaluate(() => window.encircle.latest().k === 40));
  await until('steering no longer shown at k = 40', async () => !(await page.isVisible('#readout [data-flag="steered_clear"]')));
  // The paper scenario's first step, untold the targets' speed: nothing bounds their step yet, and b is not claimed.
  await openReplay('flight.jsonl', 400);
  if (await page.evaluate(() => window.encircle.latest().playing)) await page.click('#pause');
  await seekTo(0);
  await until('k = 0', () => page.evaluate(() => window.encircle.latest().k === 0));
  await until('not assured shown', () => page.isVisible('#readout [data-flag="clearance_not_assured"]'));
  await until('the whole log plotted', () => page.evaluate(() => window.encircle.plotData('plot-as')[0].length === 400));
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-not-assured.png') });
});

test('the same flight as recorded range input recomputes beside the recording', async () => {
  await page.selectOption('#source', 'log:recorded_input:flight.jsonl');
  await until('recorded input source', () => page.evaluate(() => window.encircle.hello().source.mode === 'recorded_input'));
  await page.click('#play');  // the replay before it left the session paused
  await until('recorded input', () => page.evaluate(() => {
    const s = window.encircle.latest();
    return s.replay && s.replay.mode === 'recorded_input' && s.recorded && s.k > 5;
  }));
  assert.strictEqual(await page.evaluate(() => window.encircle.latest().recorded.estimate_difference), 0);
  const at = await page.evaluate(() => window.encircle.latest());
  assert.strictEqual(at.replay.position, at.k, 'the position is the frame on screen');
  await page.fill('[aria-label="forgetting"]', '0.4');
  await page.press('[aria-label="forgetting"]', 'Enter');
  await until('recomputation differs', () => page.evaluate(() => window.encircle.latest().recorded.estimate_difference > 1e-6));
  await until('recorded readout', async () => /C_hat now − recorded/.test(await page.textContent('#readout')));
  await page.waitForTimeout(1500);
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-recorded-input.png') });
  assert.deepStrictEqual(pageErrors, []);
});

test('a rig of recorded poses runs from the picker and shows its pose counts', async () => {
  const option = await page.$('#source optgroup[label^="Rigs"] option[value="rig:recorded-poses"]');
  assert.ok(option, 'the shipped rig is listed under Rigs');
  const lan = await page.$eval('#source option[value="rig:lan"]', (o) => ({ disabled: o.disabled, text: o.textContent, title: o.title }));
  assert.ok(lan.disabled, 'a rig that listens on every address cannot be picked from the page');
  assert.match(lan.text, /listens on 0\.0\.0\.0:0: the operator starts it/);
  assert.match(lan.title, /--allow-network-rigs/);
  await page.selectOption('#source', 'rig:recorded-poses');
  await until('rig source', () => page.evaluate(() => window.encircle.hello().source.kind === 'rig'));
  if (!(await page.evaluate(() => window.encircle.latest().playing))) await page.click('#play');
  await until('the rig run plays', () => page.evaluate(() => {
    const s = window.encircle.latest();
    return s.source_status && s.source_status.poses && s.k >= 5;
  }));
  const status = await page.evaluate(() => window.encircle.latest().source_status.poses);
  assert.ok(status.used > 20000, `files preloaded: ${status.used} poses`);
  await until('pose counts shown', async () => /poses \d+/.test(await page.textContent('#readout')));
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-rig.png') });
  assert.deepStrictEqual(pageErrors, []);
});

test('a live rig waits for a pose from every body, then steps on what arrives', async () => {
  // From a replay, whose bar must go with it even though the rig has no step to show yet.
  await page.selectOption('#source', 'log:replay:flight.jsonl');
  await until('replay bar shown', () => page.isVisible('#replay-bar'));
  await page.selectOption('#source', 'rig:live');
  await until('live rig', () => page.evaluate(() => window.encircle.hello().source.name === 'live'));
  await page.waitForTimeout(1000);  // five silence timeouts: still no step 0, since there is nothing to compute it on
  const s = await page.evaluate(() => window.encircle.latest());
  assert.strictEqual(s.k, null, 'no step computed (and so none invented) before every body has sent a pose');
  assert.strictEqual(s.source_status.started, false);
  assert.strictEqual(s.source_status.poses.received, 0);
  assert.deepStrictEqual(s.source_status.poses.silent, ['agent1', 'agent2', 'target1']);
  assert.match(await page.textContent('#readout'), /waiting for poses from agent1, agent2, target1.*poses 0/);
  assert.ok(await page.isHidden('#replay-bar'), 'the page follows the new run before its first step');
  await until('live status', async () => /^live · playing/.test(await page.textContent('#status')));
  // A motion-capture stand-in on loopback: both agents and the target, half a second at 50 Hz.
  const udpPort = await page.evaluate(() => window.encircle.hello().source.listen_port);
  const sock = dgram.createSocket('udp4');
  for (let n = 0; n < 25; ++n) {
    const t = 5 + 0.02 * n;
    for (const [body, p] of [['agent1', [0, 3, 0.5]], ['agent2', [0, -3, 0.5]], ['target1', [0.1 * n, 0, 0.5]]])
      await new Promise((r) => sock.send(JSON.stringify({ body, t, p }), udpPort, '127.0.0.1', r));
  }
  sock.close();
  await until('step 0 on the poses', () => page.evaluate(() => { const m = window.encircle.latest(); return m.k !== null && m.source_status.started; }));
  await until('the readout shows the step', async () => /k \d+.*poses 75/.test(await page.textContent('#readout')));
  assert.deepStrictEqual(pageErrors, []);
});

test('the plots: hover values, a zoom that survives playing, CSV and PNG export, keys', async () => {
  await page.selectOption('#source', 'scenario:paper');
  await until('paper', () => page.evaluate(() => window.encircle.hello().source.name === 'paper'));
  if (!(await page.evaluate(() => window.encircle.latest().playing))) await page.click('#play');
  await until('k >= 60', () => page.evaluate(() => window.encircle.latest().k >= 60), 30000);
  let over = await page.locator('#plot-as .u-over').boundingBox();
  // A click on a live run's plot shows that moment in the views, marked, while the run goes on; f returns.
  await page.mouse.click(over.x + over.width * 0.3, over.y + over.height * 0.5);
  await until('viewing', () => page.isVisible('#viewing'));
  assert.match(await page.textContent('#viewing'), /viewing k = \d+/);
  const viewed = await page.evaluate(() => window.encircle.shown().k);
  await page.waitForTimeout(500);
  const live = await page.evaluate(() => window.encircle.latest().k);
  assert.ok(viewed < live - 5, `the views show k = ${viewed} while the run is at ${live}`);
  assert.strictEqual(await page.evaluate(() => window.encircle.shown().k), viewed, 'the viewed step stays');
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-viewing.png') });
  await page.click('#inspect summary');
  await until('raw values', async () => /commands u_1, u_2.*ranges l_1j; l_2j/s.test(await page.textContent('#inspect-body')));
  assert.match(await page.textContent('#inspect-body'), /viewing.*flags.*upsilon.*gains.*beta -0\.85/s);
  await page.click('#inspect summary');
  await page.evaluate(() => window.scrollTo(0, 0));  // the click scrolled the panel into view
  await page.mouse.move(5, 5);
  await page.keyboard.press('f');
  await until('back to the live edge', async () => !(await page.isVisible('#viewing')));
  over = await page.locator('#plot-as .u-over').boundingBox();
  // Hover: the legend shows each series' value at the cursor.
  await page.mouse.move(over.x + over.width * 0.5, over.y + over.height * 0.5);
  await until('hover values', async () => {
    const values = await page.$$eval('#plot-as .u-legend .u-value', (els) => els.map((e) => e.textContent.trim()));
    return values.length >= 3 && values.slice(1).some((v) => /\d/.test(v));
  });
  // Drag to zoom x on one plot: every plot takes the zoom, and it stays while the run plays.
  await page.mouse.move(over.x + over.width * 0.2, over.y + over.height * 0.5);
  await page.mouse.down();
  await page.mouse.move(over.x + over.width * 0.5, over.y + over.height * 0.52, { steps: 5 });
  await page.mouse.up();
  const zoomed = await page.evaluate(() => window.encircle.scale('plot-as'));
  assert.strictEqual(await page.isChecked('#follow'), false, 'a zoom stops following');
  const at0 = await page.evaluate(() => ({ k: window.encircle.latest().k, run: window.encircle.latest().run }));
  await page.waitForTimeout(2000);
  const at2 = await page.evaluate(() => ({ k: window.encircle.latest().k, run: window.encircle.latest().run }));
  assert.ok(at2.k > at0.k + 3 || at2.run !== at0.run, `the run played on (or began again, --repeat): ${JSON.stringify([at0, at2])}`);
  const after2s = await page.evaluate(() => window.encircle.scale('plot-as'));
  assert.deepStrictEqual(after2s, zoomed, 'the zoom survives 2 s of playing');
  assert.deepStrictEqual(await page.evaluate(() => window.encircle.scale('plot-radius')), zoomed, 'linked x across plots');
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-zoomed.png') });
  // Shift + wheel pans the zoomed window (every plot with it); the wheel zooms around the cursor.
  await page.mouse.move(over.x + over.width * 0.5, over.y + over.height * 0.5);
  await page.keyboard.down('Shift');
  await page.mouse.wheel(0, 200);
  await page.keyboard.up('Shift');
  const panned = await page.evaluate(() => window.encircle.scale('plot-as'));
  assert.ok(panned.min > zoomed.min && Math.abs((panned.max - panned.min) - (zoomed.max - zoomed.min)) < 1e-6 * (zoomed.max - zoomed.min) + 1e-9,
            `panned right, same span: ${JSON.stringify(zoomed)} -> ${JSON.stringify(panned)}`);
  assert.deepStrictEqual(await page.evaluate(() => window.encircle.scale('plot-center')), panned, 'the pan is linked');
  await page.mouse.wheel(0, 300);
  const wider = await page.evaluate(() => window.encircle.scale('plot-as'));
  assert.ok(wider.max - wider.min > panned.max - panned.min, 'the wheel zooms out');
  // f: back to following the whole run.
  await page.mouse.move(5, 5);
  await page.keyboard.press('f');
  await until('following', () => page.isChecked('#follow'));
  await until('whole run in view', () => page.evaluate(() => window.encircle.scale('plot-as').min <= 0));
  // y past the start transient: the AS error's y range shrinks to the settled errors. Paused well past the
  // transient, so that a slow machine cannot measure across the run's --repeat restart.
  await until('k >= 100', () => page.evaluate(() => window.encircle.latest().k >= 100), 30000);
  await page.click('#pause');
  await until('paused past the transient', () => page.evaluate(() => !window.encircle.latest().playing));
  await until('the paused run in view', () => page.evaluate(() => {
    const xs = window.encircle.plotData('plot-as')[0];
    return xs.length > 60 && xs[0] === 0 && xs[xs.length - 1] === window.encircle.latest().k;
  }));
  const yAll = await page.evaluate(() => window.encircle.scale('plot-as', 'y').max);
  await page.check('#skip-start');
  await until('y from k = 50', () => page.evaluate((y) => window.encircle.scale('plot-as', 'y').max < y / 2, yAll));
  await page.uncheck('#skip-start');
  // Export: a CSV whose rows are the run's steps, and a PNG of the plots.
  await page.click('#pause');
  await page.waitForTimeout(300);
  await page.click('#export-csv');
  const csv = await page.evaluate(() => window.encircle.lastExport);
  const lines = csv.text.trim().split('\n');
  assert.strictEqual(lines[0].split(',')[0], 'k');
  const plottedSteps = await page.evaluate(() => window.encircle.plotData('plot-as')[0]);
  assert.strictEqual(lines.length - 1, plottedSteps.length, 'one CSV row per step');
  assert.strictEqual(Number(lines[1].split(',')[0]), 0);
  assert.strictEqual(Number(lines[lines.length - 1].split(',')[0]), plottedSteps[plottedSteps.length - 1]);
  await page.click('#export-png');
  const png = await page.evaluate(() => window.encircle.lastExport.url);
  assert.match(png, /^data:image\/png;base64,/);
  assert.ok(Buffer.from(png.split(',')[1], 'base64').length > 10000, 'the PNG holds the plots');
  // Keys: space plays and pauses, the right arrow steps.
  const kPaused = await page.evaluate(() => window.encircle.latest().k);
  await page.keyboard.press('ArrowRight');
  await until('one step', () => page.evaluate((k) => window.encircle.latest().k === k + 1, kPaused));
  await page.keyboard.press(' ');
  await until('playing', () => page.evaluate(() => window.encircle.latest().playing));
  await page.keyboard.press(' ');
  await until('paused', () => page.evaluate(() => !window.encircle.latest().playing));
  // Log y and seconds on x redraw the plots with data.
  await page.check('#log-y');
  await page.selectOption('#x-unit', 't');
  await page.waitForTimeout(300);
  const xsT = await page.evaluate(() => window.encircle.plotData('plot-as')[0]);
  assert.ok(Math.abs(xsT[10] - 10 * 0.1) < 1e-6, `x in seconds: ${xsT[10]}`);
  await expectDrawn(page, ['plot-as', 'plot-radius', 'plot-center'], 'the plots draw in log y and seconds');
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-log-seconds.png') });
  await page.uncheck('#log-y');
  await page.selectOption('#x-unit', 'k');
  assert.deepStrictEqual(pageErrors, []);
});

test('the views panel keeps the width it was given across a reload', async () => {
  await page.evaluate(() => { document.querySelector('section.views').style.width = '700px'; });
  await page.waitForTimeout(300);
  await page.reload();
  await until('connected again', () => page.evaluate(() => document.getElementById('connection').textContent === 'connected'));
  const w = await page.evaluate(() => document.querySelector('section.views').getBoundingClientRect().width);
  assert.ok(Math.abs(w - 700) < 2, `the views panel is 700 px wide after a reload: ${w}`);
  await page.evaluate(() => { localStorage.removeItem('encircle.viewsWidth'); document.querySelector('section.views').style.width = ''; });
  await page.reload();
  await until('connected', () => page.evaluate(() => document.getElementById('connection').textContent === 'connected'));
});

test('dark mode: from the system, and from the toggle', async () => {
  await page.emulateMedia({ colorScheme: 'dark' });
  await page.waitForTimeout(400);
  const bg = await page.evaluate(() => getComputedStyle(document.body).backgroundColor);
  const [r, g, b] = bg.match(/\d+/g).map(Number);
  assert.ok(r + g + b < 150, `a dark page: ${bg}`);
  await expectDrawn(page, ['plot-as', 'plot-radius', 'plot-center', 'top', 'view3d'], 'the plots and views draw in the dark');
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-dark.png') });
  await page.click('#theme');  // auto -> light, whatever the system says
  assert.match(await page.textContent('#theme'), /light/);
  const light = await page.evaluate(() => getComputedStyle(document.body).backgroundColor);
  assert.ok(light.match(/\d+/g).map(Number).reduce((a, x) => a + x, 0) > 600, `light again: ${light}`);
  await page.click('#theme');  // dark
  await page.click('#theme');  // auto
  await page.emulateMedia({ colorScheme: 'light' });
  assert.deepStrictEqual(pageErrors, []);
});

test('a new recording is listed without a reload', async () => {
  const before = await page.$$eval('#source option', (os) => os.map((o) => o.value));
  await page.click('#record');
  await until('recording', () => page.evaluate(() => !!window.encircle.latest().recording));
  const file = await page.evaluate(() => window.encircle.latest().recording.file);
  await until('listed', () => page.evaluate((f) => [...document.querySelectorAll('#source option')].some((o) => o.value === `log:replay:${f}`), file));
  assert.ok(!before.includes(`log:replay:${file}`));
  await page.click('#record');
  await until('stopped', () => page.evaluate(() => !window.encircle.latest().recording));
});

test('a recording as MCAP, chosen beside the Record button, replays like a JSON-lines log', async () => {
  // A live run to record (the last test left one running, or the shipped scenario).
  await page.selectOption('#source', 'scenario:paper');
  await until('live', () => page.evaluate(() => { const s = window.encircle.latest(); return s && !s.replay && s.k !== null; }));
  // From the start of the run: the server runs with --repeat at 3x, so the 300-step scenario starts again every
  // 10 s, and a recording across that restart goes on in a new file (a try on CI read the new file's name and
  // replayed its few frames).
  await page.click('#reset');
  await page.click('#play');  // an earlier test may have left the run paused or finished
  await until('playing from the start', () => page.evaluate(() => { const s = window.encircle.latest(); return s.playing && s.k > 3 && s.k < 100; }));
  await page.selectOption('#record-format', 'mcap');
  await page.click('#record');
  // One snapshot of the recording (its name and its count together); more than 40 lines, as the count holds the
  // header and the events too.
  const { file, lines } = await until('recording MCAP', () => page.evaluate(() => { const r = window.encircle.latest().recording; return r && r.file.endsWith('.mcap') && r.lines > 40 && r; }));
  assert.strictEqual(await page.isDisabled('#record-format'), true, 'the format is kept while recording');
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-recording-mcap.png'), clip: { x: 0, y: 0, width: 1280, height: 80 } });
  await page.click('#record');
  await until('stopped', () => page.evaluate(() => !window.encircle.latest().recording));
  const stopped = await until('the stop told', () => page.evaluate((f) => [...document.querySelectorAll('#messages *')].map((e) => e.textContent).find((t) => t.includes(`Recording stopped: ${f}`)), file));
  assert.ok(Number(/\((\d+) lines\)/.exec(stopped)[1]) >= lines, stopped);
  const bytes = fs.readFileSync(path.join(logsDir, file));
  assert.strictEqual(bytes.subarray(0, 8).toString('latin1'), '\x89MCAP0\r\n');
  assert.strictEqual(bytes.subarray(bytes.length - 8).toString('latin1'), '\x89MCAP0\r\n', 'closed with its footer');
  // Replayed from the picker: the whole recording plotted.
  await until('listed', () => page.evaluate((f) => [...document.querySelectorAll('#source option')].some((o) => o.value === `log:replay:${f}`), file));
  await page.selectOption('#source', `log:replay:${file}`);
  await until('replaying the MCAP log', () => page.evaluate((f) => { const s = window.encircle.latest(); return s.replay && s.replay.log === f && s.replay.frames > 30; }, file));
  await expectDrawn(page, ['plot-as', 'plot-radius'], 'the MCAP replay');
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-replay-mcap.png') });
  assert.strictEqual(await page.isVisible('#record-format'), false, 'a replay is not recorded');
  await page.selectOption('#source', 'scenario:paper');
});

test('disconnected: controls disabled, the page greyed, retry offered', async () => {
  server.kill('SIGTERM');
  await until('disconnected', () => page.evaluate(() => document.body.classList.contains('offline') &&
    document.getElementById('connection').textContent.startsWith('disconnected')));
  assert.strictEqual(await page.isDisabled('#play'), true);
  assert.strictEqual(await page.isDisabled('[aria-label="beta"]'), true);
  assert.strictEqual(await page.isVisible('#retry'), true);
  await page.waitForTimeout(500);  // a few animation frames: nothing may put the old status back
  assert.match(await page.textContent('#status'), /not connected/);
  assert.strictEqual(await page.isDisabled('#play'), true);
  await page.screenshot({ path: path.join(screenshotDir, 'dashboard-disconnected.png') });
  server = null;
});
