// Browser test of the 3-D replay (scripts/test-web.sh): open DIR/replay.html in Debian's
// headless Chromium, fail on any console error, page error or network request, check the page
// names the scenario and outcome, that the bar of controls does not cover the canvas, and that
// moving the time slider changes the picture.
// Usage: node web/test/replay.test.mjs path/to/replay.html
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync, existsSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';

const file = process.argv[2];
if (!file || !existsSync(file)) {
  console.error(`usage: node web/test/replay.test.mjs REPLAY.html (got ${file ?? 'nothing'})`);
  process.exit(2);
}
const executablePath = process.env.CHROMIUM ?? '/usr/bin/chromium';
const userDataDir = mkdtempSync(join(tmpdir(), 'engarde-chromium-'));
const failures = [];
const fail = (msg) => { failures.push(msg); console.error(`FAIL: ${msg}`); };

const context = await chromium.launchPersistentContext(userDataDir, {
  executablePath,
  headless: true,
  viewport: { width: 1200, height: 800 },
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    // WebGL without a GPU: Chromium's software rasteriser, which it no longer falls back to by itself.
    '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});
try {
  const page = context.pages()[0] ?? await context.newPage();
  page.on('console', (m) => { if (m.type() === 'error') fail(`console error: ${m.text()}`); });
  page.on('pageerror', (e) => fail(`page error: ${e.message}`));
  page.on('request', (r) => {
    const url = r.url();
    if (!/^(file|blob|data):/.test(url)) fail(`network request at view time: ${url}`);
  });
  await page.goto(pathToFileURL(resolve(file)).href);
  await page.waitForFunction(() => window.replay && window.replay.ready, null, { timeout: 60000 });
  const frames = await page.evaluate(() => window.replay.frames);
  if (!(frames > 10)) fail(`expected more than 10 frames, got ${frames}`);
  const title = await page.textContent('#title');
  const outcome = await page.textContent('#outcome');
  if (!/engarde replay: \S+/.test(title)) fail(`title does not name the scenario: "${title}"`);
  if (!/(blocked|hit|no contact)/.test(outcome)) fail(`no outcome shown: "${outcome}"`);
  const canvas = page.locator('canvas');
  if ((await canvas.count()) !== 1) fail('expected one WebGL canvas');
  // The bar of controls must not cover the scene: the canvas starts below it and fills the rest.
  const ui = await page.locator('#ui').boundingBox();
  const cb = await canvas.boundingBox();
  if (!ui || !cb) fail('no bounding box for #ui or the canvas');
  else {
    if (cb.y < ui.y + ui.height - 0.5) fail(`the bar (bottom ${ui.y + ui.height}) covers the canvas (top ${cb.y})`);
    if (cb.height < 400) fail(`the canvas is only ${cb.height} px high in an 800 px window`);
  }
  const first = await canvas.screenshot();
  // Move the slider as a user would: set its value and fire the input event.
  await page.$eval('#slider', (el) => {
    el.value = el.max;
    el.dispatchEvent(new Event('input', { bubbles: true }));
  });
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const shown = await page.evaluate(() => window.replay.frame);
  if (shown !== frames - 1) fail(`slider moved to the last frame but the replay shows frame ${shown}`);
  const time = await page.textContent('#time');
  const last = await canvas.screenshot();
  if (first.equals(last)) fail('the scene did not change when the slider moved (two screenshots are identical)');
  // Play runs forward from the start.
  await page.$eval('#slider', (el) => { el.value = '0'; el.dispatchEvent(new Event('input', { bubbles: true })); });
  await page.click('#play');
  await page.waitForTimeout(700);
  const playing = await page.evaluate(() => window.replay.frame);
  if (!(playing > 0)) fail('pressing Play did not advance the replay');
  console.log(`replay: ${frames} frames, last ${time}, ${outcome}; play reached frame ${playing}`);
} finally {
  await context.close();
  rmSync(userDataDir, { recursive: true, force: true });
}
if (failures.length) {
  console.error(`replay test: ${failures.length} failure(s)`);
  process.exit(1);
}
console.log('replay test: ok');
