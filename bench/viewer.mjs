// The viewer's speed in headless chromium (run by bench/viewer.sh): the first
// image after the page opens, the first updated pixels after a change, updates a
// second while refining, and the time `auto` takes to finish in the viewer.
// Usage: node bench/viewer.mjs CRESCENDO SCENE WxH THREADS ROUNDS
import { createRequire } from 'node:module';
import { spawn } from 'node:child_process';

const require = createRequire(new URL('../crates/cli/tests/browser/package.json', import.meta.url));
const { chromium } = require('playwright-core');
const [bin, scene, size, threads, rounds] = process.argv.slice(2);
const median = (v) => [...v].sort((a, b) => a - b)[Math.floor(v.length / 2)];

async function once(browser) {
  const server = spawn(bin, ['view', ...(scene ? [scene] : []), '--port', '0', '--size', size, '--threads', threads], {
    stdio: ['ignore', 'pipe', 'inherit'],
  });
  try {
    const url = await new Promise((resolve, reject) => {
      let out = '';
      server.stdout.on('data', (d) => { out += d; const m = out.match(/http:\/\/\S+/); if (m) resolve(m[0]); });
      server.on('exit', (c) => reject(new Error(`crescendo view exited (${c})`)));
    });
    const page = await browser.newPage();
    await page.goto(url);
    await page.waitForFunction(() => window.crescendo.tiles > 0, null, { timeout: 30000 });
    const first = await page.evaluate(() => window.crescendo.firstTileAt);
    const opened = await page.evaluate(() => window.crescendo.openedAt);
    // Updates a second while refining, and the time from the first state to done.
    await page.waitForFunction(() => window.crescendo.state && !window.crescendo.state.refining, null, { timeout: 120000 });
    const { tiles, refine } = await page.evaluate(() => {
      const f = window.crescendo.frames;
      const span = (f[f.length - 1] - f[0]) / 1000;
      return { tiles: (f.length - 1) / Math.max(span, 1e-3), refine: f[f.length - 1] - window.crescendo.firstTileAt };
    });
    const auto = await page.evaluate(() => window.crescendo.state.last_step.elapsed_ms);
    // A control: the time from a depth change sent to its first tile drawn.
    const latencies = [];
    for (let i = 0; i < 10; i++) {
      latencies.push(await page.evaluate((d) => new Promise((resolve) => {
        const n = window.crescendo.rects.length;
        const t0 = performance.now();
        window.crescendo.send({ type: 'set', params: `depth=${d}` });
        const poll = () => (window.crescendo.rects.length > n ? resolve(window.crescendo.rects[n][4] - t0) : requestAnimationFrame(poll));
        poll();
      }), 2 + (i % 2) * 3));
      await page.waitForFunction(() => !window.crescendo.state.refining, null, { timeout: 60000 });
    }
    await page.close();
    return { first, opened, tiles, refine, auto, control: median(latencies) };
  } finally {
    server.kill();
  }
}

const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', args: ['--no-sandbox'] });
const runs = [];
for (let i = 0; i < Number(rounds); i++) runs.push(await once(browser));
await browser.close();
const m = (k) => median(runs.map((r) => r[k]));
console.log(`scene ${scene || 'built-in'}, ${size}, ${threads} threads, median of ${rounds} rounds`);
console.log(`first image after the page opens   ${m('first').toFixed(0)} ms   (target <= 150; the socket opened at ${m('opened').toFixed(0)} ms)`);
console.log(`first tile after a depth change    ${m('control').toFixed(0)} ms   (target <= 100)`);
console.log(`updates a second while refining    ${m('tiles').toFixed(0)}      (target >= 20)`);
console.log(`auto to the end: in the page       ${m('refine').toFixed(0)} ms, the session's own step ${m('auto').toFixed(0)} ms`);
