// Baseline a user might otherwise write: a minimal Node.js `ws` server broadcasting a state of the same size
// at 30 Hz to every client. Prints its port; run by scripts/dev bench beside the real server.
'use strict';
const { WebSocketServer } = require('ws');
const fs = require('fs');
const template = fs.readFileSync(process.argv[2], 'utf8').trim();  // a real encircle state message
const wss = new WebSocketServer({ host: '127.0.0.1', port: 0 });
wss.on('listening', () => console.log(`serving ws://127.0.0.1:${wss.address().port}/`));
let k = 0;
setInterval(() => {
  const stamp = Math.round((performance.timeOrigin + performance.now()) * 1000);
  const msg = template.replace(/"server_time_us":\d+/, `"server_time_us":${stamp}`).replace(/"k":\d+/, `"k":${k++}`);
  for (const c of wss.clients) if (c.readyState === 1) c.send(msg);
}, 1000 / 30);
