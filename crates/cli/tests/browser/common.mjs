// What the browser tests share: counting checks, and starting `crescendo view`.
import { spawn } from 'node:child_process';
import { chromium } from 'playwright-core';

let failures = 0;
let passes = 0;

// Prints one check's outcome; `summary()` tells the exit status.
export function check(ok, what) {
  if (ok) passes++;
  else failures++;
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
}

export function summary() {
  console.log(`${passes} passed, ${failures} failed`);
  return failures ? 1 : 0;
}

// Starts `crescendo view ARGS` and resolves to the server and the URL it prints.
export async function startView(bin, args) {
  const server = spawn(bin, ['view', ...args], { stdio: ['ignore', 'pipe', 'inherit'] });
  const url = await new Promise((resolve, reject) => {
    let out = '';
    server.stdout.on('data', (d) => {
      out += d;
      const m = out.match(/http:\/\/\S+/);
      if (m) resolve(m[0]);
    });
    server.on('exit', (code) => reject(new Error(`crescendo view exited (${code}) before printing its URL`)));
    setTimeout(() => reject(new Error('no URL within 20 s')), 20000);
  });
  return { server, url };
}

// The page's state as the viewer publishes it, and a wait for `predicate` in the
// page that, on a time-out, says what the page last knew.
export function watchPage(page) {
  const state = () => page.evaluate(() => window.crescendo.state);
  const until = async (what, predicate, arg = null, seconds = 60) => {
    try {
      await page.waitForFunction(predicate, arg, { timeout: seconds * 1000 });
    } catch (e) {
      console.log(`FAIL ${what}: the page's last state ${JSON.stringify(await state())}`);
      throw e;
    }
  };
  return { state, until };
}

// Headless chromium: CHROMIUM, or Debian's.
export function launchBrowser() {
  const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
  return chromium.launch({ executablePath, args: ['--no-sandbox'] });
}

// Opens `url` in a page of `browser` at the size the tests see the viewer at; an
// error the page raises fails a check. Resolves to the page and its watch.
export async function openPage(browser, url) {
  const page = await browser.newPage({ viewport: { width: 900, height: 560 } });
  page.on('pageerror', (e) => check(false, `the page raised no error (${e.message})`));
  await page.goto(url);
  return { page, ...watchPage(page) };
}
