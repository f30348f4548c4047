// `encircle export --mcap`: the file read back by the official MCAP readers (@mcap/core, CRCs validated), its
// messages checked against the official Foxglove schemas (@foxglove/schemas) with a JSON Schema validator.
'use strict';
const { test, after } = require('node:test');
const assert = require('node:assert');
const path = require('node:path');
const fs = require('node:fs');
const os = require('node:os');
const { execFileSync, spawnSync } = require('node:child_process');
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

test('zstd makes the file smaller than the log, and a third of the uncompressed file at most', () => {
  const zstd = fs.statSync(path.join(dir, 'flight-zstd.mcap')).size, none = fs.statSync(path.join(dir, 'flight-none.mcap')).size;
  assert.ok(zstd < fs.statSync(log).size, `${zstd} bytes against the log's ${fs.statSync(log).size}`);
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
