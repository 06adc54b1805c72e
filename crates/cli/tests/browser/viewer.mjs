// Drives `crescendo view` in headless chromium as a person would, and checks what
// the page shows and what the server says. Usage: node viewer.mjs CRESCENDO OUTDIR
// (crates/cli/tests/viewer.rs runs it). Exits non-zero on the first failed check.
import { check, launchBrowser, openPage, startView, summary } from './common.mjs';
import { copyFileSync, mkdirSync, readFileSync, renameSync, writeFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import http from 'node:http';
import path from 'node:path';

const [bin, outDir] = process.argv.slice(2);
mkdirSync(outDir, { recursive: true });

// The showcase scene, from a file the test may edit.
const sceneFile = path.join(outDir, 'scene.toml');
copyFileSync(fileURLToPath(new URL('../../../../scenes/showcase.toml', import.meta.url)), sceneFile);
const original = readFileSync(sceneFile, 'utf8');
const { server, url } = await startView(bin, [sceneFile, '--port', '0', '--size', '256x192', '--threads', '2']);
const { origin } = new URL(url);

function get(target, headers = {}) {
  return new Promise((resolve) => {
    http.get(target, { headers }, (res) => { res.resume(); resolve(res.statusCode); }).on('error', () => resolve(0));
  });
}

const browser = await launchBrowser();
try {
  const { page, state, until } = await openPage(browser, url);
  const canvasHash = () => page.evaluate(() => window.crescendo.hash());
  await until('a first image', () => window.crescendo.tiles > 0, null, 15);
  const first = await page.evaluate(() => window.crescendo.firstTileAt);
  console.log(`first image ${first.toFixed(0)} ms after navigation`);
  check((await canvasHash()).startsWith('256x192'), 'the first image has the session\'s size');

  // It sharpens: the picture changes while `auto` refines, then settles when it is done.
  await until('auto to finish', () => window.crescendo.state && !window.crescendo.state.refining);
  const settled = await canvasHash();
  check((await page.evaluate(() => window.crescendo.firstHash)) !== settled, 'the image changed as it refined');
  check((await page.evaluate(() => window.crescendo.tiles)) >= 2, 'it came in more than one update');
  await page.waitForTimeout(300);
  check((await canvasHash()) === settled, 'a finished image stays as it is');

  // Fixed steps, then the depth control: lowering and raising it casts no eye ray.
  await page.click('#auto');
  await until('fixed steps', () => window.crescendo.state.auto === false && !window.crescendo.state.refining);
  const before = await state();
  const setDepth = (d) => page.$eval('#depth', (e, d) => { e.value = d; e.dispatchEvent(new Event('input')); }, d);
  await setDepth(2);
  await until('depth 2', () => window.crescendo.state.depth === 2 && !window.crescendo.state.refining);
  await setDepth(7);
  await until('depth 7', () => window.crescendo.state.depth === 7 && !window.crescendo.state.refining);
  const after = await state();
  // New colours may split more cells, whose new points need eye rays: one each.
  check(after.rays.eye - after.rays.probes === after.points,
    `one eye ray a point, none traced twice (${after.rays.eye} eye rays, ${after.rays.probes} of them probes, ${after.points} points)`);
  check(after.rays.retraced === before.rays.retraced, 'no ray re-traced: the kept rays carried the trees on');
  check(after.rays.reflected + after.rays.transmitted > before.rays.reflected + before.rays.transmitted, 'depth 7 cast deeper rays');

  // A region: drag over the image's top-left quarter; new points land only there.
  await page.click('#auto');
  await until('auto again', () => window.crescendo.state.auto === true && !window.crescendo.state.refining);
  const box = await page.locator('#overlay').boundingBox();
  const sx = box.width / 256, sy = box.height / 192;
  await page.mouse.move(box.x + 8 * sx, box.y + 8 * sy);
  await page.mouse.down();
  await page.mouse.move(box.x + 120 * sx, box.y + 90 * sy, { steps: 5 });
  await page.mouse.up();
  const mark = await page.evaluate(() => window.crescendo.rects.length);
  await page.$eval('#tolerance', (e) => { e.value = -3.5; e.dispatchEvent(new Event('input')); });
  await until('refinement in the region', (mark) => window.crescendo.rects.length > mark && !window.crescendo.state.refining && /region=\d/.test(window.crescendo.state.params) && window.crescendo.state.params.includes("tolerance=0.00032"), mark);
  const s = await state();
  check(/region=\d+,\d+,\d+,\d+/.test(s.params), `the server took the region (${s.params})`);
  const rects = await page.evaluate((mark) => window.crescendo.rects.slice(mark), mark);
  // Cells that overlap the region split, and reach up to a root cell (16 px) past
  // it; a new point changes the cells it borders, up to a root cell further.
  const m = 32;
  const inside = rects.every(([x0, y0, x1, y1]) => x0 >= 8 - m && y0 >= 8 - m && x1 <= 120 + m && y1 <= 90 + m);
  check(rects.length > 0 && inside, `${rects.length} updates after the drag, all by the region (${JSON.stringify(rects.map((r) => r.slice(0, 4)))})`);

  // Bad messages get an error reply and change nothing.
  const params = s.params;
  await page.evaluate(() => window.crescendo.errors.length = 0);
  await page.$eval('#budget', (e) => { e.value = 'lots'; e.dispatchEvent(new Event('change')); });
  await until('an error reply', () => window.crescendo.errors.length > 0, null, 10);
  check((await page.evaluate(() => window.crescendo.errors[0])).includes('budget'), 'a bad value is refused, and says which');
  await page.waitForTimeout(200);
  check((await state()).params === params, 'a refused message changed nothing');

  await page.screenshot({ path: path.join(outDir, 'viewer.png') });

  // Overlays: the traced points, white over the dimmed image; then the image again.
  const plain = await canvasHash();
  const white = () => page.evaluate(() => {
    const c = document.getElementById('image');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) n += d[i] === 255 && d[i + 1] === 255 && d[i + 2] === 255;
    return n;
  });
  await page.selectOption('#show', 'points');
  await until('the points overlay', () => window.crescendo.state.overlay === 'points', null, 10);
  await page.waitForTimeout(200);
  const points = (await state()).points;
  const shownPoints = await white();
  check(shownPoints > points / 4 && (await canvasHash()) !== plain, `the points overlay shows the points (${shownPoints} white pixels, ${points} points)`);
  await page.screenshot({ path: path.join(outDir, 'viewer-points.png') });
  await page.selectOption('#show', 'image');
  await until('the image again', () => window.crescendo.state.overlay === 'image', null, 10);
  await page.waitForTimeout(200);
  check((await canvasHash()) === plain, 'back to the image as it was');

  // The final image, rendered between the session's slices: then the difference
  // overlay, the quality chart's FLIP and PSNR, and stats.json's quality columns.
  check(await page.$eval('#show option[value=difference]', (o) => o.disabled), 'no difference overlay before the final image');
  await page.click('#final');
  await until('the final image', () => window.crescendo.state.final?.done === 1, null, 30);
  const withFinal = await state();
  check(withFinal.final.depth === withFinal.depth && withFinal.final.rays.eye === 256 * 192, `the final image is the conventional render at depth ${withFinal.depth} (${withFinal.final.rays.eye} eye rays)`);
  check(await page.$eval('#show option[value=difference]', (o) => !o.disabled), 'the difference overlay can be chosen');
  const q = withFinal.quality[withFinal.quality.length - 1];
  check(q.flip > 0 && q.flip < 0.2 && q.psnr > 20, `the chart has FLIP and PSNR against it (${q.flip}, ${q.psnr})`);
  await page.waitForTimeout(300);
  const chartInk = await page.evaluate(() => {
    const c = document.getElementById('chart');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    for (let i = 0; i < d.length; i += 4) n += d[i + 3] > 0;
    return n;
  });
  check(chartInk > 300, `the chart is drawn (${chartInk} pixels)`);
  await page.selectOption('#show', 'difference');
  await until('the difference overlay', () => window.crescendo.state.overlay === 'difference', null, 10);
  await page.waitForTimeout(200);
  const mean = await page.evaluate(() => {
    const c = document.getElementById('image');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let sum = 0;
    for (let i = 0; i < d.length; i += 4) sum += d[i] + d[i + 1] + d[i + 2];
    return sum / (d.length / 4 * 3);
  });
  check(mean < 25 && (await canvasHash()) !== plain, `the difference from the final image is mostly dark (mean ${mean.toFixed(1)} of 255)`);
  await page.screenshot({ path: path.join(outDir, 'viewer-difference.png') });
  await page.selectOption('#show', 'image');
  await until('the image again', () => window.crescendo.state.overlay === 'image', null, 10);
  await page.waitForTimeout(200);
  await page.screenshot({ path: path.join(outDir, 'viewer-final.png') });
  const finalDepth = withFinal.depth;
  await setDepth(finalDepth - 1);
  await until('another depth', (d) => window.crescendo.state.depth === d && !window.crescendo.state.refining, finalDepth - 1);
  check(await page.$eval('#show option[value=difference]', (o) => o.disabled), 'at another depth the final image is not compared');
  check((await page.textContent('#final-state')).includes('not the depth in force'), 'and the page says so');
  await setDepth(finalDepth);
  await until('the depth back', (d) => window.crescendo.state.depth === d && !window.crescendo.state.refining, finalDepth);
  const stats = await page.evaluate(async () => (await fetch(document.getElementById('save-stats').href)).json());
  const lastStep = stats.steps[stats.steps.length - 1];
  check(stats.width === 256 && stats.steps.length >= 3, `save stats.json gives the steps (${stats.steps.length})`);
  check(lastStep.flip > 0 && lastStep.psnr > 20, `a step finished at the final image's depth has its quality (${lastStep.flip}, ${lastStep.psnr})`);

  // The camera: an orbit starts a new, coarse image from the new view, which refines.
  const viewBefore = (await state()).camera;
  const hashBefore = await canvasHash();
  const tilesBefore = await page.evaluate(() => window.crescendo.rects.length);
  await page.locator('#overlay').hover();
  await page.keyboard.press('ArrowLeft');
  await until('the new view', (from) => JSON.stringify(window.crescendo.state.camera.from) !== JSON.stringify(from), viewBefore.from, 10);
  await until('the new view refined', () => !window.crescendo.state.refining);
  const whole = await page.evaluate((n) => window.crescendo.rects.slice(n).some(([x0, y0, x1, y1]) => x0 === 0 && y0 === 0 && x1 === 256 && y1 === 192), tilesBefore);
  check(whole, 'a new view sends a whole new image');
  check((await canvasHash()) !== hashBefore, 'the orbited view looks different');
  const moved = (await state()).camera;
  const dist = (a, b) => Math.hypot(...a.map((v, i) => v - b[i]));
  check(Math.abs(dist(moved.from, moved.at) - dist(viewBefore.from, viewBefore.at)) < 1e-3 * dist(viewBefore.from, viewBefore.at), 'an orbit keeps the distance to the target');

  // Eight tabs and a thousand changes in a burst: no crash, no growth, no thread left.
  const proc = (key) => Number((readFileSync(`/proc/${server.pid}/status`, 'utf8').match(new RegExp(`${key}:\\s+(\\d+)`)) || [])[1]);
  const threadsBefore = proc('Threads');
  const tabs = await Promise.all([...Array(7)].map(async () => {
    const p = await browser.newPage();
    await p.goto(url);
    await p.waitForFunction(() => window.crescendo.tiles > 0, null, { timeout: 15000 });
    return p;
  }));
  const burst = () => page.evaluate(() => {
    for (let i = 0; i < 500; i++) {
      window.crescendo.send({ type: 'set', params: `depth=${2 + (i % 4)} tolerance=${[0.02, 0.005][i % 2]}` });
    }
  });
  await burst();
  await until('the burst to settle', () => !window.crescendo.state.refining);
  const rssAfterFirst = proc('VmRSS');
  await burst();
  await until('the second burst to settle', () => !window.crescendo.state.refining);
  const rssAfterSecond = proc('VmRSS');
  console.log(`server memory after 500 and 1000 changes: ${rssAfterFirst} kB, ${rssAfterSecond} kB`);
  check(rssAfterSecond < rssAfterFirst * 1.1 + 4096, 'memory stays flat over a thousand changes');
  // The burst arrives over several frames: wait for the last state to reach every tab.
  let same = false;
  let mine = '';
  for (let i = 0; i < 50 && !same; i++) {
    await page.waitForTimeout(100);
    mine = (await state()).params;
    const seen = await Promise.all(tabs.map((p) => p.evaluate(() => window.crescendo.state.params)));
    same = seen.every((p) => p === mine) && !(await state()).refining;
  }
  check(same, `every tab shows the same session (${mine})`);
  await Promise.all(tabs.map((p) => p.close()));
  await page.waitForTimeout(500);
  check(proc('Threads') === threadsBefore, `closing tabs leaves no thread (${threadsBefore} before, ${proc('Threads')} after)`);

  // The scene file: a broken save shows its error and keeps the image; a good one reloads.
  const shown = await canvasHash();
  writeFileSync(sceneFile, original + '\n[[spheres]]\ncentre = [0, 0\n');
  await until('the error of a broken save', () => window.crescendo.state.scene_error, null, 15);
  const error = (await state()).scene_error;
  check(/scene\.toml:\d+:\d+/.test(error), `a broken save says where (${error.split('\n')[0]})`);
  check(await page.isVisible('#scene-error'), 'the page shows the error');
  await page.waitForTimeout(300);
  check((await canvasHash()) === shown, 'the last good image stays');
  // An editor's save: a new file renamed over the old one.
  writeFileSync(sceneFile + '.new', original.replace('background = [0.07, 0.12, 0.26]', 'background = [0.5, 0.1, 0.1]'));
  renameSync(sceneFile + '.new', sceneFile);
  await until('the reload', () => !window.crescendo.state.scene_error && !window.crescendo.state.refining, null, 30);
  check((await canvasHash()) !== shown, 'saving the scene reloads it: a red sky');
  check(!(await page.isVisible('#scene-error')), 'the error is gone');

  // Saving: the image as it stands, and the state.
  const png = await page.evaluate(async () => new Uint8Array(await (await fetch(document.getElementById('save-png').href)).arrayBuffer()).slice(0, 8).join(','));
  check(png === '137,80,78,71,13,10,26,10', 'save PNG gives a PNG file');
  const exr = await page.evaluate(async () => {
    const bytes = new Uint8Array(await (await fetch(document.getElementById('save-exr').href)).arrayBuffer());
    return [bytes.slice(0, 4).join(','), bytes.length];
  });
  check(exr[0] === '118,47,49,1' && exr[1] > 256 * 4 * 12, 'save EXR gives a float OpenEXR file of the image');
  const saved = await page.evaluate(async () => (await fetch(document.getElementById('save-state').href)).json());
  check(saved.type === 'state' && saved.width === 256, 'save state gives the state as JSON');
  check((await get(`${origin}/image.png`)) === 403, 'the image without the token is refused');

  // Requests without the token, or from a foreign origin or host, are refused.
  const bare = `${origin}/`;
  check((await get(url)) === 200, 'the page with its token is served');
  check((await get(bare)) === 403, 'the page without the token is refused');
  check((await get(url, { Origin: 'http://evil.example' })) === 403, 'a foreign Origin is refused');
  check((await get(url, { Host: `evil.example:${new URL(url).port}` })) === 403, 'a foreign Host is refused (DNS rebinding)');
  const upgrade = { Connection: 'Upgrade', Upgrade: 'websocket', 'Sec-WebSocket-Version': '13', 'Sec-WebSocket-Key': 'dGhlIHNhbXBsZSBub25jZQ==' };
  check((await get(`${origin}/ws?token=wrong`, upgrade)) === 403, 'a WebSocket with a wrong token is refused');
} finally {
  await browser.close();
  server.kill();
}
process.exit(summary());
