// The viewer's speed with a WebSocket client that draws nothing (run by
// bench/viewer.sh): a browser on a machine with few cores shares the tracer's
// cores, so this is the measure of the server alone. Each round starts
// `crescendo view`, opens its socket (`/ws?token=T`, docs/viewer-protocol.md),
// says `shown` at the first frame as the page does, counts the binary frames
// (reading only their kind) and reads the `state` messages until one says the
// `auto` step stopped refining.
// Usage: node bench/viewer-socket.mjs CRESCENDO SCENE WxH THREADS ROUNDS
import { createRequire } from 'node:module';
import { spawn } from 'node:child_process';
import { performance } from 'node:perf_hooks';

const require = createRequire(new URL('../crates/cli/tests/browser/package.json', import.meta.url));
const WebSocket = require('ws');
const [bin, scene, size, threads, rounds] = process.argv.slice(2);
const median = (v) => [...v].sort((a, b) => a - b)[Math.floor(v.length / 2)];

// Rejects after `ms`, naming what it waited for.
const within = (ms, what, promise) => Promise.race([
  promise,
  new Promise((_, reject) => setTimeout(() => reject(new Error(`no ${what} within ${ms / 1000} s`)), ms).unref()),
]);

async function once() {
  const server = spawn(bin, ['view', ...(scene ? [scene] : []), '--port', '0', '--size', size, '--threads', threads], {
    stdio: ['ignore', 'pipe', 'inherit'],
  });
  const exited = new Promise((resolve) => server.on('exit', resolve));
  let ws;
  try {
    const page = await within(60000, 'address from crescendo view', new Promise((resolve, reject) => {
      let out = '';
      server.stdout.on('data', (d) => { out += d; const m = out.match(/http:\/\/\S+/); if (m) resolve(new URL(m[0])); });
      server.on('exit', (c) => reject(new Error(`crescendo view exited (${c})`)));
    }));
    // The page's own socket: the same host, path and token (viewer.js).
    const url = `ws://${page.host}/ws?token=${encodeURIComponent(page.searchParams.get('token'))}`;
    const t0 = performance.now();
    ws = new WebSocket(url);
    let opened = null;
    let first = null;
    const frames = [];
    const result = new Promise((resolve, reject) => {
      ws.on('open', () => { opened = performance.now() - t0; });
      ws.on('error', reject);
      ws.on('close', (code) => reject(new Error(`the socket closed (${code}) before refining stopped`)));
      ws.on('message', (data, isBinary) => {
        const now = performance.now();
        if (isBinary) {
          // A frame: kind 1, then width, height, tile count and the tiles.
          if (data.length < 16 || data.readUInt32LE(0) !== 1) return;
          frames.push(now);
          if (first === null) {
            first = now;
            ws.send(JSON.stringify({ type: 'shown' }));
          }
          return;
        }
        const m = JSON.parse(data.toString());
        if (m.type === 'error') return reject(new Error(`the server refused a message: ${m.message}`));
        if (m.type !== 'state' || first === null || m.refining || !m.last_step) return;
        // Frames a second from the first frame to the last before refining stopped.
        const span = (frames[frames.length - 1] - first) / 1000;
        resolve({
          first: first - t0,
          opened,
          fps: (frames.length - 1) / Math.max(span, 1e-3),
          frames: frames.length,
          refine: now - first,
          auto: m.last_step.elapsed_ms,
        });
      });
    });
    return await within(180000, 'state saying refining stopped', result);
  } finally {
    if (ws) ws.terminate();
    server.kill();
    await exited;
  }
}

const runs = [];
for (let i = 0; i < Number(rounds); i++) runs.push(await once());
const m = (k) => median(runs.map((r) => r[k]));
console.log(`socket client (draws nothing): scene ${scene || 'built-in'}, ${size}, ${threads} threads, median of ${rounds} rounds`);
console.log(`socket: first frame after connect      ${m('first').toFixed(0)} ms   (target <= 150; the socket opened at ${m('opened').toFixed(0)} ms)`);
console.log(`socket: frames a second while refining ${m('fps').toFixed(0)}      (target >= 20; ${m('frames')} frames)`);
console.log(`socket: first frame to refining done   ${m('refine').toFixed(0)} ms, the session's own step ${m('auto').toFixed(0)} ms`);
