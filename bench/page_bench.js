// The dashboard's main-thread time per second of wall time (Chromium's TaskDuration, from the DevTools protocol)
// while a run plays, for the page in web/ and, as the baseline in the same run, the page of another checkout's
// web/ folder (an earlier commit), both against the same server. usage:
//   node bench/page_bench.js BUILD_DIR BASELINE_WEB_DIR [SECONDS]
// At 1280 x 720, and this page again at 1280 x 1100, where its 3-D view is on screen (it is not drawn otherwise).
// Prints one JSON line per page and speed: ms of main-thread work per second.
'use strict';
const { spawn } = require('node:child_process');
const path = require('node:path');
const { chromium } = require('playwright-core');

const [build, baselineWeb, secondsArg] = process.argv.slice(2);
const seconds = Number(secondsArg || 10);
const root = path.join(__dirname, '..');

const servers = new Set();  // killed on any exit, so a failed measurement cannot leave one running
process.on('exit', () => { for (const p of servers) p.kill('SIGTERM'); });

function serve(web, speed) {
  return new Promise((resolve, reject) => {
    const p = spawn(path.join(build, 'encircle'), ['serve', '--port', '0', '--speed', String(speed), '--web', web,
      '--scenario', path.join(root, 'bench', 'paper-long.json')], { stdio: ['ignore', 'pipe', 'inherit'] });
    servers.add(p);
    let out = '';
    p.stdout.on('data', (d) => {
      out += d;
      const m = /serving http:\/\/127\.0\.0\.1:(\d+)\//.exec(out);
      if (m) resolve({ p, port: Number(m[1]) });
    });
    p.on('exit', (code) => reject(new Error('server exited with ' + code)));
  });
}

async function measure(browser, label, web, speed, height = 720) {
  const { p, port } = await serve(web, speed);
  const page = await browser.newPage({ viewport: { width: 1280, height } });
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForTimeout(3000);  // connected, history in, a few hundred steps plotted
  if (!(await page.evaluate(() => !!(window.encircle && window.encircle.plotted))))
    throw new Error(`the page in ${web} did not start (is uPlot under its node_modules?)`);
  const cdp = await page.context().newCDPSession(page);
  await cdp.send('Performance.enable');
  const task = async () => (await cdp.send('Performance.getMetrics')).metrics.find((m) => m.name === 'TaskDuration').value;
  const t0 = await task(), w0 = Date.now();
  await page.waitForTimeout(seconds * 1000);
  const t1 = await task(), w1 = Date.now();
  const plotted = await page.evaluate(() => window.encircle.plotted());
  await page.close();
  p.kill('SIGTERM');
  servers.delete(p);
  const msPerSecond = ((t1 - t0) * 1000) / ((w1 - w0) / 1000);
  console.log(JSON.stringify({ page: label, speed, viewport: `1280x${height}`, main_thread_ms_per_s: +msPerSecond.toFixed(1), points_plotted: plotted }));
}

(async () => {
  const browser = await chromium.launch({
    executablePath: '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
           '--disable-sync', '--no-first-run'],
  });
  await measure(browser, 'baseline', baselineWeb, 1);
  await measure(browser, 'baseline', baselineWeb, 10);
  await measure(browser, 'this', path.join(root, 'web'), 1);
  await measure(browser, 'this', path.join(root, 'web'), 10);
  await measure(browser, 'this', path.join(root, 'web'), 1, 1100);
  await measure(browser, 'this', path.join(root, 'web'), 10, 1100);
  await browser.close();
})().catch((e) => { console.error(e); process.exit(1); });
