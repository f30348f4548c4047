// Baseline a user might otherwise write: a minimal Node.js `ws` server broadcasting a state of the same size
// at 30 Hz to every client, or (with a rate of 100, and the state's "steps" left out) each step of a 10x run as its
// own message. Prints its port; run by scripts/dev bench beside the real server.
// usage: node node_broadcaster.js STATE.json [RATE_HZ]
'use strict';
const { WebSocketServer } = require('ws');
const fs = require('fs');
const rate = Number(process.argv[3] || 30);
let template = fs.readFileSync(process.argv[2], 'utf8').trim();  // a real encircle state message
if (rate !== 30) template = template.replace(/,"steps":\{.*\}\}$/, '}');  // one step per message: no batch
const wss = new WebSocketServer({ host: '127.0.0.1', port: 0 });
wss.on('listening', () => console.log(`serving ws://127.0.0.1:${wss.address().port}/`));
let k = 0;
setInterval(() => {
  const stamp = Math.round((performance.timeOrigin + performance.now()) * 1000);
  const msg = template.replace(/"server_time_us":\d+/, `"server_time_us":${stamp}`).replace(/"k":\d+/, `"k":${k++}`);
  for (const c of wss.clients) if (c.readyState === 1) c.send(msg);
}, 1000 / rate);
