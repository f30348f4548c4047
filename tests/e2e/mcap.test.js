// `encircle export --mcap`: the file read back by the official MCAP readers (@mcap/core, CRCs validated), its
// messages checked against the official Foxglove schemas (@foxglove/schemas) with a JSON Schema validator.
'use strict';
const { test, after } = require('node:test');
const assert = require('node:assert');
const path = require('node:path');
const fs = require('node:fs');
const os = require('node:os');
const { execFileSync, spawn, spawnSync } = require('node:child_process');
const WebSocket = require('ws');
const { McapIndexedReader, McapStreamReader } = require('@mcap/core');
const { decompress } = require('fzstd');
const schemas = require('@foxglove/schemas/jsonschema');
const Ajv = require('ajv');

const binary = process.env.ENCIRCLE_BINARY;
const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'encircle-mcap-'));
const scenario = path.join(__dirname, '..', '..', 'scenarios', 'paper.json');
const log = path.join(dir, 'flight.jsonl');
execFileSync(binary, ['run', '--scenario', scenario, '--steps', '250', '--out', log]);
// An event between steps, as a recording writes one when a gain changes.
{
  const lines = fs.readFileSync(log, 'utf8').split('\n');
  const at = lines.findIndex((l) => l.startsWith('{"type":"frame","k":100,'));
  lines.splice(at, 0, JSON.stringify({ type: 'event', k: 100, event: 'note', text: 'a note at step 100' }));
  fs.writeFileSync(log, lines.join('\n'));
}
after(() => fs.rmSync(dir, { recursive: true, force: true }));
const frames = fs.readFileSync(log, 'utf8').split('\n').filter((l) => l.startsWith('{"type":"frame"')).map((l) => JSON.parse(l));

const decompressHandlers = { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) };
const text = (bytes) => JSON.parse(new TextDecoder().decode(bytes));
const ajv = new Ajv({ strict: false, allErrors: true });
const validScene = ajv.compile(schemas.SceneUpdate);
const validPoses = ajv.compile(schemas.PosesInFrame);

function exportMcap(compression) {
  const out = path.join(dir, `flight-${compression}.mcap`);
  execFileSync(binary, ['export', log, '--mcap', out, '--compression', compression], { stdio: ['ignore', 'ignore', 'pipe'] });
  return fs.readFileSync(out);
}

async function indexed(bytes) {
  const readable = { size: async () => BigInt(bytes.length), read: async (o, l) => bytes.subarray(Number(o), Number(o + l)) };
  return McapIndexedReader.Initialize({ readable, decompressHandlers });
}

for (const compression of ['zstd', 'none']) {
  test(`an exported MCAP (${compression}) reads back whole, indexed, CRCs valid`, async () => {
    const bytes = exportMcap(compression);
    // Every record from the first byte to the last, each chunk's and the data section's and summary's CRCs checked.
    const stream = new McapStreamReader({ validateCrcs: true, decompressHandlers });
    stream.append(bytes);
    const seen = {};
    for (let r; (r = stream.nextRecord());) seen[r.type] = (seen[r.type] || 0) + 1;
    assert.ok(stream.done(), 'the stream ends at the trailing magic');
    // Per frame its /log line and four topics; the header line; the event on /log and /events.
    assert.strictEqual(seen.Message, frames.length * 5 + 3);
    for (const type of ['Header', 'Schema', 'Channel', 'DataEnd', 'Statistics', 'ChunkIndex', 'SummaryOffset', 'Footer'])
      assert.ok(seen[type] >= 1, `a ${type} record`);

    const reader = await indexed(bytes);
    const topics = [...reader.channelsById.values()].map((c) => c.topic);
    assert.deepStrictEqual(topics, ['/log', '/state', '/scene', '/agents', '/targets', '/events']);
    assert.strictEqual(reader.statistics.messageCount, BigInt(frames.length * 5 + 3));
    assert.ok(reader.chunkIndexes.length >= 1);
    for (const c of reader.chunkIndexes) {
      assert.strictEqual(c.compression, compression === 'zstd' ? 'zstd' : '');
      assert.ok(c.messageIndexOffsets.size >= 1, 'each chunk has its message indexes');
    }
    const schemaNames = [...reader.channelsById.values()].map((c) => reader.schemasById.get(c.schemaId).name);
    assert.deepStrictEqual(schemaNames, ['encircle.LogLine', 'encircle.State', 'foxglove.SceneUpdate', 'foxglove.PosesInFrame', 'foxglove.PosesInFrame', 'encircle.Event']);

    // /log holds the log itself: every line, in order, as written.
    const logLines = [];
    for await (const m of reader.readMessages({ topics: ['/log'] })) logLines.push(new TextDecoder().decode(m.data));
    assert.deepStrictEqual(logLines, fs.readFileSync(log, 'utf8').split('\n').filter((l) => l.length > 0));

    // One /state per frame, at the frame's time, with the frame's numbers.
    const states = [];
    for await (const m of reader.readMessages({ topics: ['/state'] })) states.push({ time: m.logTime, s: text(m.data) });
    assert.strictEqual(states.length, frames.length);
    states.forEach(({ time, s }, i) => {
      const f = frames[i];
      assert.strictEqual(s.k, f.k);
      assert.strictEqual(time, BigInt(Math.round(f.t * 1e9)));
      assert.ok(Math.abs(s.radius - f.radius) < 1e-9 * (1 + f.radius), `radius at k = ${f.k}`);
    });
    // Read by time through the index: the messages of one second only.
    const window = [];
    for await (const m of reader.readMessages({ topics: ['/state'], startTime: 5_000_000_000n, endTime: 5_999_999_999n })) window.push(m);
    assert.ok(window.length > 0 && window.every((m) => m.logTime >= 5_000_000_000n && m.logTime < 6_000_000_000n));

    // The scene: valid against the official schema; the circle a closed line of r(k) around C_hat(k).
    let scenes = 0;
    for await (const m of reader.readMessages({ topics: ['/scene'] })) {
      const scene = text(m.data);
      if (!validScene(scene)) assert.fail(`/scene at ${m.logTime}: ${ajv.errorsText(validScene.errors)}`);
      const centre = scene.entities.find((e) => e.id === 'center');
      const circle = centre.lines[0];
      assert.strictEqual(circle.type, 1);
      assert.ok(circle.points.length >= 64);
      const s = states[scenes].s;
      const c = s.center_estimate;
      for (const p of circle.points) assert.ok(Math.abs(Math.hypot(p.x - c.x, p.y - c.y) - s.radius) < 2e-4);
      assert.strictEqual(scene.entities.find((e) => e.id === 'targets').spheres.length, 3);
      scenes++;
    }
    assert.strictEqual(scenes, frames.length);
    for await (const m of reader.readMessages({ topics: ['/agents', '/targets'] })) {
      const poses = text(m.data);
      if (!validPoses(poses)) assert.fail(`${m.logTime}: ${ajv.errorsText(validPoses.errors)}`);
    }
    const events = [];
    for await (const m of reader.readMessages({ topics: ['/events'] })) events.push(text(m.data));
    assert.deepStrictEqual(events.map((e) => [e.k, e.kind, e.detail.text]), [[100, 'note', 'a note at step 100']]);
  });
}

test('zstd keeps the file, log and topics, near the log\'s size, and a third of the uncompressed file at most', () => {
  const zstd = fs.statSync(path.join(dir, 'flight-zstd.mcap')).size, none = fs.statSync(path.join(dir, 'flight-none.mcap')).size;
  assert.ok(zstd < 1.25 * fs.statSync(log).size, `${zstd} bytes against the log's ${fs.statSync(log).size}`);
  assert.ok(zstd * 3 < none, `${zstd} against ${none}`);
});

test('export refuses what it cannot do, naming it, and never overwrites', () => {
  const run = (...args) => spawnSync(binary, ['export', ...args], { encoding: 'utf8' });
  let r = run(log, '--mcap', path.join(dir, 'flight-zstd.mcap'));
  assert.strictEqual(r.status, 1);
  assert.match(r.stderr, /flight-zstd\.mcap: cannot create \(File exists\)/);
  r = run(path.join(dir, 'missing.jsonl'), '--mcap', path.join(dir, 'x.mcap'));
  assert.strictEqual(r.status, 1);
  assert.match(r.stderr, /missing\.jsonl/);
  r = run(log, '--mcap', path.join(dir, 'y.mcap'), '--compression', 'lz4');
  assert.strictEqual(r.status, 2);
  assert.match(r.stderr, /--compression is zstd or none, not 'lz4'/);
  r = run(log, '--mcap', path.join(dir, 'z.mcap'), '--csv', '-');
  assert.strictEqual(r.status, 2);
  // A log whose frame 50 is damaged: an error naming the line, and no half-written file left behind.
  const bad = path.join(dir, 'bad.jsonl');
  const lines = fs.readFileSync(log, 'utf8').split('\n');
  const at = lines.findIndex((l) => l.startsWith('{"type":"frame","k":50,'));
  lines[at] = lines[at].replace('"radius":', '"radius":"wide",');
  fs.writeFileSync(bad, lines.join('\n'));
  r = run(bad, '--mcap', path.join(dir, 'bad.mcap'));
  assert.strictEqual(r.status, 1, r.stderr);
  assert.match(r.stderr, /bad\.jsonl:\d+/);
  assert.ok(!fs.existsSync(path.join(dir, 'bad.mcap')), 'the incomplete export is removed');
});

/// `encircle serve --log FILE --paused` on a free port; resolves to [process, port].
async function serveLog(file) {
  const child = spawn(binary, ['serve', '--port', '0', '--paused', '--log', file, '--logs', dir], { stdio: ['ignore', 'pipe', 'inherit'] });
  const port = await new Promise((resolve, reject) => {
    let out = '';
    child.stdout.on('data', (d) => { out += d; const m = /127\.0\.0\.1:(\d+)\//.exec(out); if (m) resolve(Number(m[1])); });
    child.on('exit', (code) => reject(new Error('server exited with ' + code)));
  });
  return [child, port];
}

/// The states a replay shows at each step of `steps`, sought one after another, and its whole history.
async function statesOf(port, steps) {
  const ws = new WebSocket(`ws://127.0.0.1:${port}/ws`);
  const inbox = [];
  ws.on('message', (d, binary) => { if (!binary) inbox.push(JSON.parse(d.toString())); });
  await new Promise((r) => ws.on('open', r));
  const next = (what, pred) => new Promise((resolve, reject) => {
    const t0 = Date.now();
    const poll = () => {
      const i = inbox.findIndex(pred);
      if (i >= 0) return resolve(inbox.splice(0, i + 1).pop());
      if (Date.now() - t0 > 10000) return reject(new Error('timed out waiting for ' + what + ': ' + JSON.stringify(inbox.slice(-3)).slice(0, 600)));
      setTimeout(poll, 10);
    };
    poll();
  });
  const hello = await next('hello', (m) => m.type === 'hello');
  const states = [];
  for (const k of steps) {
    ws.send(JSON.stringify({ type: 'control', id: k, action: 'seek', value: k }));
    await next(`the ack of seek ${k}`, (m) => m.type === 'ack' && m.id === k);
    const s = await next(`the state at k = ${k}`, (m) => m.type === 'state' && m.k === k);
    // What names the file or the moment differs; everything the replay shows must not.
    delete s.server_time_us;
    delete s.replay.log;
    states.push(s);
  }
  ws.send(JSON.stringify({ type: 'history', id: 'h', from: 0 }));
  // The parts are cut by the session's time slices, which differ from run to run: their series, joined, do not.
  const history = {};
  for (;;) {
    const part = await next('history', (m) => m.type === 'history' && m.id === 'h');
    for (const [name, column] of Object.entries(part.series)) {
      // agent_error_norms is a pair of columns, [agent 1, agent 2]: joined column by column.
      if (Array.isArray(column[0])) history[name] = column.map((c, i) => ((history[name] || [])[i] || []).concat(c));
      else history[name] = (history[name] || []).concat(column);
    }
    if (part.done) break;
  }
  ws.close();
  delete hello.source.name;
  delete hello.sources;
  return { hello, states, history };
}

test('round trip: JSONL -> MCAP -> replay shows the same states as the JSONL replay', async () => {
  const mcap = path.join(dir, 'round-trip.mcap');
  execFileSync(binary, ['export', log, '--mcap', mcap], { stdio: ['ignore', 'ignore', 'pipe'] });
  const steps = [0, 1, 99, 100, 101, 175, frames[frames.length - 1].k, 3];
  const seen = [];
  for (const file of [log, mcap]) {
    const [child, port] = await serveLog(file);
    try {
      seen.push(await statesOf(port, steps));
    } finally {
      child.kill('SIGTERM');
    }
  }
  const [jsonl, fromMcap] = seen;
  assert.strictEqual(jsonl.states.length, steps.length);
  assert.deepStrictEqual(fromMcap.states, jsonl.states);
  assert.strictEqual(jsonl.history.t.length, frames.length);
  assert.strictEqual(jsonl.history.agent_error_norms[1].length, frames.length);
  assert.deepStrictEqual(fromMcap.history, jsonl.history);
  assert.deepStrictEqual(fromMcap.hello.gains, jsonl.hello.gains);
  assert.deepStrictEqual(fromMcap.hello.source, jsonl.hello.source);
  assert.ok(jsonl.states[2].k === 99 && jsonl.states[2].radius > 0);
});

test('an MCAP log cut off mid-write replays what it holds, with a warning; a foreign MCAP is refused by name', async () => {
  const whole = fs.readFileSync(path.join(dir, 'flight-none.mcap'));
  const cut = path.join(dir, 'cut.mcap');
  fs.writeFileSync(cut, whole.subarray(0, Math.floor(whole.length * 0.6)));
  const r = spawnSync(binary, ['export', cut, '--csv', '-'], { encoding: 'utf8', maxBuffer: 1 << 26 });
  assert.strictEqual(r.status, 0, r.stderr);
  const rows = r.stdout.trim().split('\n').length - 1;
  assert.ok(rows > 0.4 * frames.length && rows < frames.length, `${rows} of ${frames.length} frames`);
  assert.match(r.stderr, /cut\.mcap: offset \d+: the file ends inside a record/);
  // An MCAP file without encircle's /log channel: written here with the official writer.
  const { McapWriter } = require('@mcap/core');
  const chunks = [];
  const writer = new McapWriter({ writable: { position: () => BigInt(chunks.reduce((n, c) => n + c.length, 0)), write: async (b) => { chunks.push(Buffer.from(b)); } } });
  await writer.start({ profile: '', library: 'test' });
  const schema = await writer.registerSchema({ name: 'x', encoding: 'jsonschema', data: new TextEncoder().encode('{}') });
  const channel = await writer.registerChannel({ topic: '/other', schemaId: schema, messageEncoding: 'json', metadata: new Map() });
  await writer.addMessage({ channelId: channel, sequence: 0, logTime: 0n, publishTime: 0n, data: new TextEncoder().encode('{}') });
  await writer.end();
  const foreign = path.join(dir, 'foreign.mcap');
  fs.writeFileSync(foreign, Buffer.concat(chunks));
  const f = spawnSync(binary, ['export', foreign, '--csv', '-'], { encoding: 'utf8' });
  assert.strictEqual(f.status, 1);
  assert.match(f.stderr, /foreign\.mcap: an MCAP file without encircle's \/log channel/);
});
