// crescendo's viewer page: draws the tiles the server sends, shows the session's
// state, and turns the controls into the server's messages (docs/viewer-protocol.md).
'use strict';
const token = new URLSearchParams(location.search).get('token');
const image = document.getElementById('image');
const overlay = document.getElementById('overlay');
const ctx = image.getContext('2d');
const octx = overlay.getContext('2d');
const $ = (id) => document.getElementById(id);

// What the end-to-end test reads: counts, the last state, every tile's rectangle.
// `tiles` counts frames drawn (a message each), `rects` their tiles, `frames` when each was drawn.
const viewer = (window.crescendo = { tiles: 0, firstTileAt: null, firstHash: null, lastTileAt: null, state: null, rects: [], frames: [], errors: [] });

const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(token)}`);
ws.binaryType = 'arraybuffer';
ws.onopen = () => { viewer.openedAt = performance.now(); };
ws.onmessage = (e) => {
  if (typeof e.data !== 'string') return drawTiles(e.data);
  const m = JSON.parse(e.data);
  if (m.type === 'state') showState(m);
  else if (m.type === 'error') showError(m.message);
};
ws.onclose = () => showError('The connection to crescendo closed.');

// A frame's tiles: a header (kind 1, width, height, count), then each tile's
// rectangle and RGBA pixels.
function drawTiles(buffer) {
  const h = new DataView(buffer);
  const word = (at) => h.getUint32(at, true);
  if (word(0) !== 1) return;
  const [width, height, count] = [word(4), word(8), word(12)];
  if (image.width !== width || image.height !== height) {
    for (const c of [image, overlay]) { c.width = width; c.height = height; }
  }
  const now = performance.now();
  let at = 16;
  for (let k = 0; k < count; k++) {
    const [x0, y0, w, h2] = [word(at), word(at + 4), word(at + 8), word(at + 12)];
    ctx.putImageData(new ImageData(new Uint8ClampedArray(buffer, at + 16, w * h2 * 4), w, h2), x0, y0);
    at += 16 + w * h2 * 4;
    viewer.rects.push([x0, y0, x0 + w, y0 + h2, now]);
  }
  while (viewer.rects.length > 4000) viewer.rects.shift();
  viewer.frames.push(now);
  if (viewer.frames.length > 2000) viewer.frames.shift();
  viewer.tiles++;
  if (viewer.tiles === 1) {
    viewer.firstTileAt = now;
    viewer.firstHash = canvasHash();
    // Once painted, the server's work may take the cores again.
    requestAnimationFrame(() => setTimeout(() => ws.send(JSON.stringify({ type: 'shown' })), 0));
  }
  viewer.lastTileAt = now;
}

// A checksum of the canvas, for telling images apart.
function canvasHash() {
  const d = ctx.getImageData(0, 0, image.width, image.height).data;
  let h = 0;
  for (let i = 0; i < d.length; i += 7) h = (h * 31 + d[i]) | 0;
  return `${image.width}x${image.height}:${h}`;
}
viewer.hash = canvasHash;

// Changes an element only when it would change: each change costs the browser a layout.
const setText = (e, text) => { if (e.textContent !== text) e.textContent = text; };
const setHidden = (e, hidden) => { if (e.hidden !== hidden) e.hidden = hidden; };

function showState(s) {
  viewer.state = s;
  setText($('scene-error'), s.scene_error ?? '');
  setHidden($('scene-error'), !s.scene_error);
  home ??= s.camera;
  // The server's camera, unless the page has just moved it (its message may be on the way).
  if (!moving && performance.now() - lastLook > 500) camera = s.camera;
  setText($('scene'), `${s.scene}, ${s.width} x ${s.height}`);
  // A farm's frame is steered by its tasks, not from here.
  for (const f of document.querySelectorAll('.steers')) setHidden(f, Boolean(s.farm));
  const known = s.final && s.final.done === 1 && s.final.depth === s.depth;
  setText($('final-state'), !s.final ? ''
    : s.final.done < 1 ? `rendering, ${(s.final.done * 100).toFixed(0)}%`
    : `at depth ${s.final.depth}, ${s.final.elapsed_ms.toFixed(0)} ms${s.final.depth === s.depth ? '' : ' (not the depth in force)'}`);
  const difference = $('show').querySelector('[value=difference]');
  if (difference.disabled !== !known) difference.disabled = !known;
  countRays(s);
  // The panel's numbers and the chart at most every PANEL_MS: laying them out
  // at every frame would take the browser's time from drawing the image.
  if (panelTimer === null) {
    const wait = Math.max(0, lastPanel + PANEL_MS - performance.now());
    panelTimer = setTimeout(() => {
      panelTimer = null;
      lastPanel = performance.now();
      showPanel(viewer.state);
    }, wait);
  }
}

const PANEL_MS = 150;
let panelTimer = null;
let lastPanel = -Infinity;

function showPanel(s) {
  const r = s.rays;
  const traced = r.eye + r.reflected + r.transmitted + r.shadow;
  // A farm's frame has no session of its own: no quality, no time refined.
  const quality = s.quality ?? [];
  const q = quality.length ? quality[quality.length - 1] : null;
  const rows = [
    ['state', s.refining ? 'refining' : 'done'],
    ['params', s.params],
    ['points', `${s.points.toLocaleString()} (${(s.points / (s.width * s.height) * 100).toFixed(1)}% of pixels)`],
    ['cells', s.cells.toLocaleString()],
    ['eye rays', r.eye.toLocaleString()],
    ['reflected', r.reflected.toLocaleString()],
    ['transmitted', r.transmitted.toLocaleString()],
    ['shadow', r.shadow.toLocaleString()],
    ['re-traced', `${r.retraced.toLocaleString()} (overhead ${(traced ? r.retraced / traced * 100 : 0).toFixed(1)}%)`],
  ];
  if (s.elapsed_ms != null) {
    rows.push(['refined for', `${(s.elapsed_ms / 1000).toFixed(2)} s`]);
    rows.push(['rays/s', rayRate().toLocaleString(undefined, { maximumFractionDigits: 0 })]);
  }
  if (q?.estimate != null) rows.push(['estimated error', q.estimate === 0 ? '0 (nothing left to refine)' : q.estimate.toExponential(2)]);
  const known = s.final && s.final.done === 1 && s.final.depth === s.depth;
  const lastFlip = [...quality].reverse().find((x) => x.flip != null);
  if (known && q?.psnr != null) rows.push(['PSNR', q.psnr === 'inf' ? '∞ (equal)' : `${q.psnr.toFixed(2)} dB`]);
  if (known && lastFlip) rows.push(['FLIP', lastFlip.flip.toFixed(4)]);
  if (s.last_step) {
    rows.push(['last step', `${s.last_step.index}: ${s.last_step.elapsed_ms.toFixed(0)} ms${s.last_step.stopped ? ', ' + s.last_step.stopped : ''}`]);
  }
  $('stats').replaceChildren(...rows.flatMap(([k, v]) => {
    const dt = document.createElement('dt'); dt.textContent = k;
    const dd = document.createElement('dd'); dd.textContent = v;
    return [dt, dd];
  }));
  drawChart(quality);
}

// Rays a second over the last second or so of states, on the time refined.
const rayHistory = [];
function countRays(s) {
  if (s.elapsed_ms == null) return;
  const now = s.elapsed_ms;
  const total = s.rays.eye + s.rays.reflected + s.rays.transmitted + s.rays.shadow + s.rays.retraced;
  // A new session's clock starts again.
  if (rayHistory.length && now < rayHistory[rayHistory.length - 1][0]) rayHistory.length = 0;
  rayHistory.push([now, total]);
  while (rayHistory.length > 2 && now - rayHistory[0][0] > 1000) rayHistory.shift();
}
function rayRate() {
  if (rayHistory.length < 2) return 0;
  const [[t0, r0], [t1, r1]] = [rayHistory[0], rayHistory[rayHistory.length - 1]];
  return t1 > t0 ? (r1 - r0) / ((t1 - t0) / 1000) : 0;
}

// The quality chart: the session's own error estimate, and FLIP and RMSE against
// the final image once it is known, over the time refined, on a log scale.
const series = [
  ['estimated error', '#ffd54f', (x) => x.estimate],
  ['FLIP', '#90caf9', (x) => x.flip],
  ['RMSE', '#a5d6a7', (x) => (x.psnr == null ? null : x.psnr === 'inf' ? null : Math.pow(10, -x.psnr / 20))],
];
function drawChart(samples) {
  const c = $('chart');
  const g = c.getContext('2d');
  g.clearRect(0, 0, c.width, c.height);
  g.strokeStyle = '#444';
  g.strokeRect(0.5, 0.5, c.width - 1, c.height - 1);
  const values = samples.flatMap((x) => series.map(([, , f]) => f(x))).filter((v) => v > 0);
  if (!samples.length || !values.length) return;
  const tMax = Math.max(samples[samples.length - 1].t_ms, 1);
  const lo = Math.floor(Math.log10(Math.min(...values)));
  const hi = Math.ceil(Math.log10(Math.max(...values)));
  const span = Math.max(hi - lo, 1);
  const x = (t) => 4 + (t / tMax) * (c.width - 8);
  const y = (v) => c.height - 4 - ((Math.log10(v) - lo) / span) * (c.height - 8);
  g.fillStyle = '#777';
  g.font = '10px system-ui';
  g.fillText(`1e${hi}`, 6, 12);
  g.fillText(`1e${lo}`, 6, c.height - 8);
  g.fillText(`${(tMax / 1000).toFixed(1)} s`, c.width - 40, c.height - 8);
  for (const [, color, f] of series) {
    g.strokeStyle = color;
    g.beginPath();
    let drawing = false;
    for (const sample of samples) {
      const v = f(sample);
      if (!(v > 0)) { drawing = false; continue; }
      if (drawing) g.lineTo(x(sample.t_ms), y(v)); else g.moveTo(x(sample.t_ms), y(v));
      drawing = true;
    }
    g.stroke();
  }
  $('legend').replaceChildren(...series.map(([name, color]) => {
    const span = document.createElement('span');
    span.style.color = color;
    span.textContent = `■ ${name} `;
    return span;
  }));
}

function showError(message) {
  viewer.errors.push(message);
  const e = $('error');
  e.textContent = message;
  e.hidden = false;
  setTimeout(() => { e.hidden = true; }, 5000);
}

function set(params) {
  if (ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ type: 'set', params }));
}

const tolerance = () => Math.pow(10, Number($('tolerance').value)).toPrecision(2);
$('depth').addEventListener('input', () => { $('depth-value').textContent = $('depth').value; set(`depth=${$('depth').value}`); });
$('tolerance').addEventListener('input', () => { $('tolerance-value').textContent = tolerance(); set(`tolerance=${tolerance()}`); });
$('cell').addEventListener('change', () => set(`cell=${$('cell').value}`));
$('min-cell').addEventListener('change', () => set(`min-cell=${$('min-cell').value}`));
$('inclusion').addEventListener('change', () => set(`inclusion=${$('inclusion').value}`));
$('reconstruct').addEventListener('change', () => set(`reconstruct=${$('reconstruct').value}`));
$('reuse').addEventListener('change', () => set(`reuse=${$('reuse').value}`));
$('budget').addEventListener('change', () => set(`budget=${$('budget').value.trim() || 'none'}`));
$('show').addEventListener('change', () => ws.send(JSON.stringify({ type: 'overlay', show: $('show').value })));
$('final').addEventListener('click', () => ws.send(JSON.stringify({ type: 'final' })));
$('auto').addEventListener('change', () => ws.send(JSON.stringify({ type: 'auto', on: $('auto').checked })));
$('clear-region').addEventListener('click', () => { octx.clearRect(0, 0, overlay.width, overlay.height); set('region=all'); });

// A region of interest: drag a rectangle over the image.
let drag = null;
const at = (e) => {
  const b = overlay.getBoundingClientRect();
  return [Math.round((e.clientX - b.left) * overlay.width / b.width), Math.round((e.clientY - b.top) * overlay.height / b.height)];
};
overlay.addEventListener('contextmenu', (e) => e.preventDefault());
overlay.addEventListener('mousedown', (e) => {
  if (e.button === 2 || e.altKey || e.shiftKey) {
    moving = { x: e.clientX, y: e.clientY, pan: e.shiftKey };
    return;
  }
  drag = { from: at(e), to: at(e) };
});
overlay.addEventListener('mousemove', (e) => {
  if (moving && camera) {
    const [dx, dy] = [e.clientX - moving.x, e.clientY - moving.y];
    moving.x = e.clientX;
    moving.y = e.clientY;
    const b = overlay.getBoundingClientRect();
    look(moving.pan ? pan(camera, dx, dy, b.height) : orbit(camera, dx * 0.01, dy * 0.01));
    return;
  }
  if (!drag) return;
  drag.to = at(e);
  octx.clearRect(0, 0, overlay.width, overlay.height);
  const [x0, y0] = drag.from, [x1, y1] = drag.to;
  octx.strokeStyle = '#ffd54f';
  octx.lineWidth = Math.max(1, overlay.width / 400);
  octx.strokeRect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.abs(y1 - y0));
});
window.addEventListener('mouseup', () => {
  moving = null;
  if (!drag) return;
  const [x0, y0] = drag.from, [x1, y1] = drag.to;
  drag = null;
  if (Math.abs(x1 - x0) < 2 || Math.abs(y1 - y0) < 2) return;
  set(`region=${Math.min(x0, x1)},${Math.min(y0, y1)},${Math.max(x0, x1)},${Math.max(y0, y1)}`);
});

// The camera: orbit about `at` (right-drag or alt-drag, arrow keys), pan
// (shift-drag), dolly (wheel, + and -); `r` or the button goes back home.
let camera = null;
let home = null;
let moving = null;
let pending = null;
let lastLook = -Infinity;
const sub = (a, b) => a.map((v, i) => v - b[i]);
const add = (a, b) => a.map((v, i) => v + b[i]);
const mul = (a, k) => a.map((v) => v * k);
const dot = (a, b) => a.reduce((s, v, i) => s + v * b[i], 0);
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const unit = (a) => mul(a, 1 / Math.hypot(...a));
// Rodrigues: `v` turned by `angle` about the unit axis `k`.
const turn = (v, k, angle) => {
  const [c, s] = [Math.cos(angle), Math.sin(angle)];
  return add(add(mul(v, c), mul(cross(k, v), s)), mul(k, dot(k, v) * (1 - c)));
};

function orbit(cam, yaw, pitch) {
  const up = unit(cam.up);
  let offset = turn(sub(cam.from, cam.at), up, -yaw);
  const right = unit(cross(mul(offset, -1), up));
  const tilted = turn(offset, right, -pitch);
  // Never over the pole, where `up` would lie along the view.
  if (Math.abs(dot(unit(tilted), up)) < 0.995) offset = tilted;
  return { ...cam, from: add(cam.at, offset) };
}

function pan(cam, dx, dy, pixels) {
  const forward = sub(cam.at, cam.from);
  const right = unit(cross(forward, cam.up));
  const up = unit(cross(right, forward));
  const perPixel = (2 * Math.hypot(...forward) * Math.tan((cam.fov * Math.PI) / 360)) / pixels;
  const move = add(mul(right, -dx * perPixel), mul(up, dy * perPixel));
  return { ...cam, from: add(cam.from, move), at: add(cam.at, move) };
}

function dolly(cam, k) {
  return { ...cam, from: add(cam.at, mul(sub(cam.from, cam.at), k)) };
}

// At most one camera message a frame; the last one wins.
function look(cam) {
  camera = cam;
  lastLook = performance.now();
  if (pending) return;
  pending = requestAnimationFrame(() => {
    pending = null;
    ws.send(JSON.stringify({ type: 'camera', from: camera.from, at: camera.at, up: camera.up, fov: camera.fov }));
  });
}

overlay.addEventListener('wheel', (e) => {
  e.preventDefault();
  if (camera) look(dolly(camera, Math.pow(1.0015, e.deltaY)));
}, { passive: false });
window.addEventListener('keydown', (e) => {
  if (!camera || e.target.tagName === 'INPUT' || e.target.tagName === 'SELECT') return;
  const step = Math.PI / 36;
  const moves = {
    ArrowLeft: () => orbit(camera, -step, 0),
    ArrowRight: () => orbit(camera, step, 0),
    ArrowUp: () => orbit(camera, 0, -step),
    ArrowDown: () => orbit(camera, 0, step),
    '+': () => dolly(camera, 0.9),
    '=': () => dolly(camera, 0.9),
    '-': () => dolly(camera, 1 / 0.9),
    r: () => home,
  };
  if (moves[e.key]) {
    e.preventDefault();
    look(moves[e.key]());
  }
});
$('home').addEventListener('click', () => home && look(home));
$('copy-camera').addEventListener('click', () => {
  const c = camera;
  const f = (v) => v.map((x) => +x.toPrecision(6)).join(' ');
  const text = `v\nfrom ${f(c.from)}\nat ${f(c.at)}\nup ${f(c.up)}\nangle ${+c.fov.toPrecision(6)}\n`;
  $('camera-text').textContent = text;
  $('camera-text').hidden = false;
  navigator.clipboard?.writeText(text).catch(() => {});
});
viewer.send = (message) => ws.send(JSON.stringify(message));
