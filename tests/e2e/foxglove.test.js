// The Foxglove WebSocket protocol on encircle's port, spoken to by the official client (@foxglove/ws-protocol's
// FoxgloveClient over `ws`), its scenes checked against the official schema (@foxglove/schemas, ajv).
'use strict';
const { test, before, after } = require('node:test');
const assert = require('node:assert');
const path = require('node:path');
const { spawn, spawnSync } = require('node:child_process');
const fs = require('node:fs');
const os = require('node:os');
const WebSocket = require('ws');
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const schemas = require('@foxglove/schemas/jsonschema');
const Ajv = require('ajv');

const binary = process.env.ENCIRCLE_BINARY;
const scenario = path.join(__dirname, '..', '..', 'scenarios', 'paper.json');
const ajv = new Ajv({ strict: false, allErrors: true });
const validScene = ajv.compile(schemas.SceneUpdate);
let server, port;

function until(what, predicate, ms = 10000) {
  return new Promise((resolve, reject) => {
    const t0 = Date.now();
    const poll = () => {
      const v = predicate();
      if (v) return resolve(v);
      if (Date.now() - t0 > ms) return reject(new Error('timed out waiting for ' + what));
      setTimeout(poll, 20);
    };
    poll();
  });
}

/// `encircle serve ARGS` on a free port; resolves to [process, port].
async function serve(args) {
  const child = spawn(binary, ['serve', '--port', '0', ...args], { stdio: ['ignore', 'pipe', 'inherit'] });
  const at = await new Promise((resolve, reject) => {
    let out = '';
    child.stdout.on('data', (d) => { out += d; const m = /127\.0\.0\.1:(\d+)\//.exec(out); if (m) resolve(Number(m[1])); });
    child.on('exit', (code) => reject(new Error('server exited with ' + code)));
  });
  return [child, at];
}

before(async () => {
  [server, port] = await serve(['--speed', '5', '--repeat', '--scenario', scenario]);
});
after(() => server.kill('SIGTERM'));

/// A FoxgloveClient on `target`, offering `protocols`; what it received, by kind.
function connect(target = '/', protocols = [FoxgloveClient.SUPPORTED_SUBPROTOCOL], at = port) {
  const ws = new WebSocket(`ws://127.0.0.1:${at}${target}`, protocols);
  const client = new FoxgloveClient({ ws });
  const got = { serverInfo: null, channels: [], messages: [], times: [], status: [], parameters: [], errors: [], ws };
  client.on('serverInfo', (m) => { got.serverInfo = m; });
  client.on('advertise', (c) => got.channels.push(...c));
  client.on('message', (m) => got.messages.push({ sub: m.subscriptionId, time: m.timestamp, data: JSON.parse(new TextDecoder().decode(m.data)) }));
  client.on('time', (m) => got.times.push(m.timestamp));
  client.on('status', (m) => got.status.push(m));
  client.on('parameterValues', (m) => got.parameters.push(m));
  // This client version reports PlaybackState (op 5) as an unknown opcode; every other error is kept.
  client.on('error', (e) => { if (!/opcode in binary message: 5/.test(String(e))) got.errors.push(String(e)); });
  // PlaybackState (binary op 5), which this client version does not decode: read from the socket itself.
  got.playback = [];
  ws.on('message', (data, isBinary) => {
    const b = Buffer.from(data);  // an ArrayBuffer: the client sets binaryType
    if (!isBinary || b[0] !== 5) return;
    const idLength = b.readUInt32LE(15);
    got.playback.push({ status: b[1], time: b.readBigUInt64LE(2), speed: b.readFloatLE(10), didSeek: b[14] === 1,
                        requestId: b.subarray(19, 19 + idLength).toString() });
  });
  return { client, got };
}
const channel = (got, topic) => got.channels.find((c) => c.topic === topic);

test('a Foxglove client connects at / with foxglove.websocket.v1 and gets serverInfo and the channels', async () => {
  const { client, got } = connect();
  await until('channels', () => got.serverInfo && got.channels.length === 7);
  assert.strictEqual(got.ws.protocol, 'foxglove.websocket.v1');
  assert.deepStrictEqual([...got.serverInfo.capabilities].sort(), ['parameters', 'parametersSubscribe', 'time']);
  assert.strictEqual(got.serverInfo.metadata.source, 'paper');
  assert.deepStrictEqual(got.channels.map((c) => [c.topic, c.schemaName, c.encoding, c.schemaEncoding]), [
    ['/state', 'encircle.State', 'json', 'jsonschema'], ['/scene', 'foxglove.SceneUpdate', 'json', 'jsonschema'],
    ['/agents', 'foxglove.PosesInFrame', 'json', 'jsonschema'], ['/targets', 'foxglove.PosesInFrame', 'json', 'jsonschema'],
    ['/events', 'encircle.Event', 'json', 'jsonschema'], ['/agent1/image', 'foxglove.CompressedImage', 'json', 'jsonschema'],
    ['/agent2/image', 'foxglove.CompressedImage', 'json', 'jsonschema']]);
  for (const c of got.channels) JSON.parse(c.schema);  // each schema is JSON Schema text
  // The camera images' schema has the official message's fields, data as base64 (a camera rig sends them:
  // ServerTest.ACameraRigsImagesReachASubscribedFoxgloveClientAsJpegAFewASecond).
  const image = JSON.parse(channel(got, '/agent1/image').schema);
  assert.deepStrictEqual(Object.keys(image.properties).sort(), Object.keys(schemas.CompressedImage.properties).sort());
  assert.strictEqual(image.properties.data.contentEncoding, schemas.CompressedImage.properties.data.contentEncoding);
  client.close();
});

test('the SDK subprotocol alone, at /ws too, is accepted and echoed', async () => {
  for (const target of ['/', '/ws']) {
    const { client, got } = connect(target, ['foxglove.sdk.v1']);
    await until('serverInfo at ' + target, () => got.serverInfo);
    assert.strictEqual(got.ws.protocol, 'foxglove.sdk.v1');
    client.close();
  }
  // Offered both, as Lichtblick does: one is chosen.
  const { client, got } = connect('/', ['foxglove.sdk.v1', 'foxglove.websocket.v1']);
  await until('serverInfo', () => got.serverInfo);
  assert.ok(['foxglove.websocket.v1', 'foxglove.sdk.v1'].includes(got.ws.protocol));
  client.close();
});

test('subscribed scenes validate against the official SceneUpdate schema and draw the circle; /state plots', async () => {
  const { client, got } = connect();
  await until('channels', () => got.channels.length === 7);
  const sceneSub = client.subscribe(channel(got, '/scene').id);
  const stateSub = client.subscribe(channel(got, '/state').id);
  await until('20 scenes and states', () => got.messages.filter((m) => m.sub === sceneSub).length >= 20 &&
                                        got.messages.filter((m) => m.sub === stateSub).length >= 20);
  for (const m of got.messages.filter((x) => x.sub === sceneSub)) {
    if (!validScene(m.data)) assert.fail(ajv.errorsText(validScene.errors));
    const centre = m.data.entities.find((e) => e.id === 'center');
    assert.strictEqual(centre.frame_id, 'world');
    assert.strictEqual(centre.lines[0].type, 1);
    assert.ok(centre.lines[0].points.length >= 64);
    assert.strictEqual(centre.spheres[0].pose.orientation.w, 1);
  }
  const states = got.messages.filter((m) => m.sub === stateSub).map((m) => m);
  for (const s of states) {
    assert.strictEqual(typeof s.data.as_error_norm, 'number');
    assert.strictEqual(s.time, BigInt(Math.round(s.data.t * 1e9)), 'messages carry the run\'s clock');
  }
  assert.ok(states[states.length - 1].data.k > states[0].data.k, 'the run advances');
  assert.ok(got.times.length >= 20, 'time messages come with the steps');
  client.unsubscribe(sceneSub);
  client.unsubscribe(stateSub);
  // What was already on its way still lands (a loaded machine: a few frames); then nothing more comes.
  let last = got.messages.length, quietSince = Date.now();
  await until('the messages on their way to land', () => {
    if (got.messages.length !== last) { last = got.messages.length; quietSince = Date.now(); }
    return Date.now() - quietSince > 200;
  }, 5000);
  const n = got.messages.length;
  await new Promise((r) => setTimeout(r, 400));
  assert.strictEqual(got.messages.length, n, 'unsubscribed: no more messages');
  client.close();
});

test('gains are parameters: get, set, refused with a status, and the change seen by a dashboard client', async () => {
  const { client, got } = connect();
  await until('serverInfo', () => got.serverInfo);
  client.getParameters([], 'all');
  const all = await until('parameters', () => got.parameters.find((p) => p.id === 'all'));
  const beta = all.parameters.find((p) => p.name === 'beta');
  assert.strictEqual(beta.type, 'float64');
  assert.ok(all.parameters.find((p) => p.name === 'rho'));

  const dashboard = new WebSocket(`ws://127.0.0.1:${port}/ws`);
  const events = [];
  dashboard.on('message', (d) => { const m = JSON.parse(d); if (m.type === 'event' && m.event === 'gains') events.push(m); });
  await new Promise((r) => dashboard.on('open', r));
  client.subscribeParameterUpdates([]);

  client.setParameters([{ name: 'beta', value: -0.7, type: 'float64' }], 'set1');
  const set = await until('set answered', () => got.parameters.find((p) => p.id === 'set1'));
  assert.strictEqual(set.parameters.find((p) => p.name === 'beta').value, -0.7);
  await until('the dashboard saw it', () => events.find((e) => e.changed.beta === -0.7));

  // Refused as the dashboard's set_gains would be: a status at level error, the gain as it was.
  client.setParameters([{ name: 'beta', value: 5 }], 'set2');
  const refused = await until('refusal', () => got.parameters.find((p) => p.id === 'set2'));
  assert.strictEqual(refused.parameters.find((p) => p.name === 'beta').value, -0.7);
  const status = await until('status', () => got.status.find((s) => s.level === 2 && /refused/.test(s.message)));
  assert.match(status.message, /beta/);
  client.setParameters([{ name: 'no_such_gain', value: 1 }], 'set3');
  await until('unknown gain refused', () => got.status.find((s) => s.level === 2 && /no_such_gain/.test(s.message)));

  // A change from the dashboard reaches the parameter subscriber.
  dashboard.send(JSON.stringify({ type: 'set_gains', id: 1, gains: { beta: -0.9 } }));
  await until('update pushed', () => got.parameters.find((p) => !p.id && p.parameters.some((q) => q.name === 'beta' && q.value === -0.9)));
  dashboard.close();
  client.close();
});

test('session events come as /events messages and as status: a gain change, a source switch', async () => {
  const { client, got } = connect();
  await until('channels', () => got.channels.length === 7);
  const sub = client.subscribe(channel(got, '/events').id);
  const dashboard = new WebSocket(`ws://127.0.0.1:${port}/ws`);
  await new Promise((r) => dashboard.on('open', r));
  dashboard.send(JSON.stringify({ type: 'set_gains', id: 1, gains: { rho: 0.04 } }));
  const gains = await until('a gains event', () => got.messages.find((m) => m.sub === sub && m.data.kind === 'gains'));
  assert.strictEqual(gains.data.detail.changed.rho, 0.04);
  assert.strictEqual(typeof gains.data.k, 'number');
  dashboard.send(JSON.stringify({ type: 'select_source', id: 2, source: { kind: 'scenario', name: 'paper' } }));
  const status = await until('a source status', () => got.status.find((s) => s.id === 'source'));
  assert.match(status.message, /^source: paper \(scenario\), run \d+/);
  assert.strictEqual(status.level, 0);
  dashboard.close();
  client.close();
});

test('bad messages get an error status and the connection goes on', async () => {
  const { client, got } = connect();
  await until('channels', () => got.channels.length === 7);
  const ws = got.ws;
  ws.send('not json');
  ws.send(JSON.stringify({ op: 'subscribe', subscriptions: [{ id: -1, channelId: 1 }] }));
  ws.send(JSON.stringify({ op: 'subscribe', subscriptions: [{ id: 1, channelId: 99 }] }));
  ws.send(JSON.stringify({ op: 'fetchAsset', uri: 'file:///etc/passwd', requestId: 1 }));
  ws.send(Buffer.from([1, 0, 0, 0, 0]));
  ws.send(Buffer.from([3, 0, 0, 0]));
  await until('six errors', () => got.status.filter((s) => s.level === 2).length >= 6);
  const text = got.status.map((s) => s.message).join(' | ');
  assert.match(text, /not a JSON object/);
  assert.match(text, /uint32/);
  assert.match(text, /no channel 99/);
  assert.match(text, /fetchAsset is not offered/);
  assert.match(text, /binary op 1 is not accepted/);
  assert.match(text, /playback control: 4 bytes, at least 19 expected/);
  const sub = client.subscribe(channel(got, '/state').id);
  await until('still served', () => got.messages.some((m) => m.sub === sub));
  client.close();
});

test('a Foxglove offer at another path, and no offer at /, are refused', async () => {
  for (const [target, protocols] of [['/other', ['foxglove.websocket.v1']], ['/', []]]) {
    const ws = new WebSocket(`ws://127.0.0.1:${port}${target}`, protocols);
    const status = await new Promise((resolve) => {
      ws.on('unexpected-response', (req, res) => resolve(res.statusCode));
      ws.on('open', () => resolve('open'));
      ws.on('error', () => {});
    });
    assert.strictEqual(status, 404, target);
  }
});

/// A playback control request (binary op 3): command 0 play / 1 pause, speed, seek time [ns] or none, request id.
function playbackRequest(command, speed, seekNs, requestId) {
  const id = Buffer.from(requestId);
  const b = Buffer.alloc(19 + id.length);
  b[0] = 3;
  b[1] = command;
  b.writeFloatLE(speed, 2);
  b[6] = seekNs === null ? 0 : 1;
  b.writeBigUInt64LE(BigInt(seekNs ?? 0), 7);
  b.writeUInt32LE(id.length, 15);
  id.copy(b, 19);
  return b;
}

test('a replay offers playback control: pause, seek, speed and play from the client, PlaybackState back', async () => {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'encircle-foxglove-'));
  const log = path.join(dir, 'paper.jsonl');
  const run = spawnSync(binary, ['run', '--scenario', scenario, '--out', log], { encoding: 'utf8' });
  assert.strictEqual(run.status, 0, run.stderr);
  const [replay, at] = await serve(['--log', log, '--logs', dir]);
  try {
    const { client, got } = connect('/', [FoxgloveClient.SUPPORTED_SUBPROTOCOL], at);
    await until('channels', () => got.serverInfo && got.channels.length === 7);
    assert.ok(got.serverInfo.capabilities.includes('playbackControl'));
    // The log's first and last frame's time.
    const frames = fs.readFileSync(log, 'utf8').trim().split('\n').map((l) => JSON.parse(l)).filter((l) => l.type === 'frame');
    const ns = (s) => s.sec * 1e9 + s.nsec;
    assert.strictEqual(ns(got.serverInfo.dataStartTime), Math.round(frames[0].t * 1e9));
    assert.strictEqual(ns(got.serverInfo.dataEndTime), Math.round(frames[frames.length - 1].t * 1e9));
    const sub = client.subscribe(channel(got, '/state').id);

    got.ws.send(playbackRequest(1, 2, 10e9, 'seek-1'));
    const paused = await until('the answer to seek-1', () => got.playback.find((p) => p.requestId === 'seek-1'));
    assert.deepStrictEqual([paused.status, paused.time, paused.speed, paused.didSeek], [1, 10000000000n, 2, true]);
    await until('/state at k = 100', () => got.messages.some((m) => m.sub === sub && m.data.k === 100 && m.time === 10000000000n));

    got.ws.send(playbackRequest(0, 100, null, 'play-1'));
    const playing = await until('the answer to play-1', () => got.playback.find((p) => p.requestId === 'play-1'));
    assert.strictEqual(playing.status, 0);
    assert.strictEqual(playing.speed, 20);  // a replay's fastest
    assert.ok(got.status.some((s) => s.level === 1 && /20x/.test(s.message)), 'a warning says the speed was limited');
    assert.strictEqual(playing.didSeek, false);

    // Paused from the dashboard: the Foxglove client is told, with no request id.
    const dashboard = new WebSocket(`ws://127.0.0.1:${at}/ws`);
    await new Promise((r) => dashboard.on('open', r));
    dashboard.send(JSON.stringify({ type: 'control', id: 1, action: 'pause' }));
    const told = await until('a PlaybackState after the dashboard paused', () => got.playback.find((p) => p.requestId === '' && p.status === 1));
    assert.ok(told.time > 10000000000n);
    dashboard.close();
    client.close();
  } finally {
    replay.kill('SIGTERM');
    fs.rmSync(dir, { recursive: true, force: true });
  }
});

test('playback control on a live run is refused with a status', async () => {
  const { client, got } = connect();
  await until('serverInfo', () => got.serverInfo);
  assert.ok(!got.serverInfo.capabilities.includes('playbackControl'));
  got.ws.send(playbackRequest(1, 1, null, 'x'));
  const refusal = await until('a refusal', () => got.status.find((s) => /playback control applies to replays/.test(s.message)));
  assert.strictEqual(refusal.level, 2);
  client.close();
});
