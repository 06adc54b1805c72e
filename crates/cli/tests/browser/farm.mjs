// `crescendo view --farm` in headless chromium: a farm's frame shows the tiles
// that have landed, then grows as another lands, and is then the merged frame.
// Usage: node farm.mjs CRESCENDO OUTDIR (crates/cli/tests/viewer.rs runs it).
import { check, launchBrowser, openPage, startView, summary } from './common.mjs';
import { spawnSync } from 'node:child_process';
import { mkdirSync, readFileSync, rmSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import path from 'node:path';

const [bin, outDir] = process.argv.slice(2);
rmSync(outDir, { recursive: true, force: true });
mkdirSync(outDir, { recursive: true });
function run(...args) {
  const r = spawnSync(bin, args, { encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`crescendo ${args.join(' ')}: ${r.stderr}`);
}

const scene = fileURLToPath(new URL('../../../../scenes/spd/balls.nff.gz', import.meta.url));
const plan = path.join(outDir, 'plan');
run('plan', scene, '--tiles', '2', '--size', '256x192', '--align', '16', '--out-dir', plan);
run('render', '--plan', plan, '--tile', '0');

const { server, url } = await startView(bin, ['--farm', plan, '--port', '0']);

const browser = await launchBrowser();
try {
  const { page, state, until } = await openPage(browser, url);
  await until('a first image', () => window.crescendo.tiles > 0 && window.crescendo.state, null, 20);
  let s = await state();
  check(s.farm.done === 1 && s.farm.missing === 1, `one tile landed, one missing (${s.params})`);
  check(s.refining, 'the frame is not finished');
  const partial = await page.evaluate(() => window.crescendo.hash());
  check(partial.startsWith('256x192'), 'the frame has the plan\'s size');

  // The other task ends: its tile shows without a reload.
  run('render', '--plan', plan, '--tile', '1');
  await until('the second tile', () => window.crescendo.state.farm.done === 2, null, 20);
  s = await state();
  check(!s.refining && s.rays.eye === 256 * 192, `the finished frame counts every task's rays (${s.rays.eye} eye rays)`);
  await page.waitForFunction((before) => window.crescendo.hash() !== before, partial, { timeout: 5000 }).catch(() => {});
  check((await page.evaluate(() => window.crescendo.hash())) !== partial, 'the frame changed as the tile landed');
  const shown = Buffer.from(await page.evaluate(async () => Array.from(new Uint8Array(await (await fetch(document.getElementById('save-png').href)).arrayBuffer()))));
  run('merge', plan, '-o', path.join(outDir, 'merged.png'));
  check(shown.equals(readFileSync(path.join(outDir, 'merged.png'))), 'the page\'s image is the merged frame, byte for byte');
  await page.screenshot({ path: path.join(outDir, 'farm.png') });
} finally {
  await browser.close();
  server.kill();
}
process.exit(summary());
