// End-to-end tests of the web app in a real browser: the real `omomo serve`
// binary, Debian's Chromium driven by playwright-core.
//
// 1. --dev: drop a real ARKit capture and a box mesh onto the page, check
//    the capture report, start a job with few sampler steps, wait for it
//    over the page's own event stream, check that the viewer draws the
//    animated person (pixels change between two timeline positions), that
//    every download link of every sample answers 200 with the right kind of
//    file, and that the page logged no console error.
// 2. With tokens and no workers: the page asks for the token, refuses a
//    wrong one, keeps the right one across a reload, uploads with it, shows
//    the queued job's place in the queue from the event stream, cancels it.
//
// Screenshots and server logs go to tests/artifacts/.
//
// Environment:
//   OMOMO_BIN          the omomo binary (default: <repo>/target/debug/omomo)
//   CHROMIUM_BIN       the browser (default: /usr/bin/chromium)
//   OMOMO_SHARED_DATA  when set, a missing sample capture fails the test
//                      instead of skipping it
//   E2E_STEPS          DDIM steps of the job (default 2)
//   E2E_SAMPLES        samples of the job (default 2, so switching is tested)
//   E2E_JOB_TIMEOUT_S  how long the job may take (default 900)

import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath } from 'node:url';

import { chromium } from 'playwright-core';

const webDir = resolve(dirname(fileURLToPath(import.meta.url)), '..');
const repoDir = resolve(webDir, '..');
const artifacts = join(webDir, 'tests', 'artifacts');
const omomoBin = process.env.OMOMO_BIN ?? join(repoDir, 'target', 'debug', 'omomo');
const chromiumBin = process.env.CHROMIUM_BIN ?? '/usr/bin/chromium';
const poseLogPath = resolve(repoDir, '..', 'shared', 'data', 'arkit-samples', 'arkit-data-logger', 'ARKit_camera_pose_LARR_letters.txt');
const steps = Number(process.env.E2E_STEPS ?? 2);
const samples = Number(process.env.E2E_SAMPLES ?? 2);
const jobTimeoutMs = Number(process.env.E2E_JOB_TIMEOUT_S ?? 900) * 1000;

const CHROMIUM_FLAGS = [
  '--headless',
  '--no-sandbox',
  '--disable-gpu',
  '--disable-quic',
  '--no-first-run',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  // WebGL on the CPU: SwiftShader through ANGLE.
  '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader',
];

let skip = false;
if (!existsSync(poseLogPath)) {
  if (process.env.OMOMO_SHARED_DATA) throw new Error(`sample capture missing: ${poseLogPath}`);
  skip = `sample capture not found at ${poseLogPath}`;
}

/** A 40 × 30 × 50 cm box, in metres, y up (an OBJ as a scanner app writes it). */
function boxObj() {
  const [x, y, z] = [0.2, 0.15, 0.25];
  const v = [
    [-x, -y, -z], [x, -y, -z], [x, y, -z], [-x, y, -z],
    [-x, -y, z], [x, -y, z], [x, y, z], [-x, y, z],
  ];
  const faces = [
    [1, 3, 2], [1, 4, 3], [5, 6, 7], [5, 7, 8], [1, 2, 6], [1, 6, 5],
    [2, 3, 7], [2, 7, 6], [3, 4, 8], [3, 8, 7], [4, 1, 5], [4, 5, 8],
  ];
  return `# box\n${v.map((p) => `v ${p.join(' ')}`).join('\n')}\n${faces.map((f) => `f ${f.join(' ')}`).join('\n')}\n`;
}

/** Starts `omomo serve ARGS` on a free port; resolves to `{base, child, log}`. */
function startServer(dataDir, args) {
  return new Promise((resolvePromise, reject) => {
    const child = spawn(omomoBin, ['serve', '--addr', '127.0.0.1:0', '--data-dir', dataDir, ...args], {
      cwd: repoDir,
      stdio: ['ignore', 'pipe', 'pipe'],
    });
    const log = [];
    const timer = setTimeout(() => reject(new Error(`the server did not start in 60 s:\n${log.join('')}`)), 60_000);
    child.stdout.on('data', (chunk) => {
      log.push(chunk.toString());
      const match = /omomo listening on (http:\/\/\S+)/.exec(log.join(''));
      if (match) {
        clearTimeout(timer);
        resolvePromise({ base: match[1], child, log });
      }
    });
    child.stderr.on('data', (chunk) => log.push(chunk.toString()));
    child.on('error', (err) => {
      clearTimeout(timer);
      reject(err);
    });
    child.on('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`the server exited with ${code}:\n${log.join('')}`));
    });
  });
}

/** Runs `omomo ARGS` to completion; resolves to its stdout. */
function runOmomo(args) {
  return new Promise((resolvePromise, reject) => {
    const child = spawn(omomoBin, args, { cwd: repoDir, stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    let err = '';
    child.stdout.on('data', (c) => { out += c; });
    child.stderr.on('data', (c) => { err += c; });
    child.on('error', reject);
    child.on('exit', (code) => (code === 0 ? resolvePromise(out) : reject(new Error(`omomo ${args.join(' ')} exited ${code}: ${err}`))));
  });
}

const state = { tmp: null, servers: [], contexts: [] };

/** A fresh browser (own profile, so no saved token) and its first page, recording console errors. */
async function openBrowser(name) {
  const context = await chromium.launchPersistentContext(join(state.tmp, `profile-${name}`), {
    executablePath: chromiumBin,
    headless: true,
    args: CHROMIUM_FLAGS,
    viewport: { width: 1400, height: 900 },
  });
  state.contexts.push(context);
  const page = context.pages()[0] ?? await context.newPage();
  const consoleErrors = [];
  page.on('console', (msg) => {
    if (msg.type() === 'error') consoleErrors.push(`${msg.text()} (${msg.location().url})`);
  });
  page.on('pageerror', (err) => consoleErrors.push(`uncaught: ${err.message}`));
  return { page, consoleErrors };
}

/** `omomo serve ARGS` on the data directory `data-NAME`, stopped after the tests. */
async function server(name, args) {
  const handle = await startServer(join(state.tmp, `data-${name}`), args);
  handle.name = name;
  state.servers.push(handle);
  return handle;
}

before(() => {
  if (skip) return;
  assert.ok(existsSync(omomoBin), `no omomo binary at ${omomoBin}; build it (cargo build -p server --bin omomo) or set OMOMO_BIN`);
  assert.ok(existsSync(chromiumBin), `no browser at ${chromiumBin}; apt-get install chromium, or set CHROMIUM_BIN`);
  mkdirSync(artifacts, { recursive: true });
  state.tmp = mkdtempSync(join(tmpdir(), 'omomo-e2e-'));
});

after(async () => {
  for (const context of state.contexts) await context.close();
  for (const handle of state.servers) {
    handle.child.removeAllListeners('exit');
    handle.child.kill('SIGTERM');
    writeFileSync(join(artifacts, `server-${handle.name}.log`), handle.log.join(''));
  }
  if (state.tmp) rmSync(state.tmp, { recursive: true, force: true });
});

/** Drops the sample pose log and a box mesh onto the page's drop zone. */
async function dropCapture(page) {
  const poseLog = readFileSync(poseLogPath, 'latin1');
  await page.evaluate(({ poseLog, obj }) => {
    const transfer = new DataTransfer();
    transfer.items.add(new File([poseLog], 'ARKit_camera_pose_LARR_letters.txt', { type: 'text/plain' }));
    transfer.items.add(new File([obj], 'box.obj', { type: 'model/obj' }));
    const zone = document.querySelector('[data-testid=dropzone]');
    zone.dispatchEvent(new DragEvent('dragover', { dataTransfer: transfer, bubbles: true, cancelable: true }));
    zone.dispatchEvent(new DragEvent('drop', { dataTransfer: transfer, bubbles: true, cancelable: true }));
  }, { poseLog, obj: boxObj() });
  assert.match(await page.textContent('.slot[data-slot=pose_log] .slot-file'), /ARKit_camera_pose_LARR_letters\.txt/);
  assert.match(await page.textContent('.slot[data-slot=mesh] .slot-file'), /box\.obj/);
}

/** Uploads the dropped files and checks the report; returns its text. */
async function uploadAndCheck(page) {
  await page.click('[data-testid=upload]');
  const report = page.locator('[data-testid=capture-report]');
  await report.waitFor({ timeout: 60_000 });
  const reportText = await report.textContent();
  assert.match(reportText, /ARKit-Data-Logger/);
  assert.match(reportText, /27\.\d s recorded at 60 Hz/);
  assert.match(reportText, /1653 read/);
  assert.match(reportText, /box\.obj \(obj\), 8 vertices, 12 triangles/);
  return reportText;
}

/**
 * Runs `body(page)`; on failure saves a full-page screenshot as
 * `failed-NAME.png` before passing the error on.
 */
async function withFailureShot(page, name, body) {
  try {
    await body();
  } catch (err) {
    await page.screenshot({ path: join(artifacts, `failed-${name}.png`), fullPage: true }).catch(() => {});
    throw err;
  }
}

/** Pixels of the viewer canvas for the frame on the timeline now. */
async function canvasPixels(page, frame) {
  await page.waitForFunction((f) => document.querySelector('[data-testid=viewer-canvas]')?.dataset.frame === String(f), frame);
  return page.evaluate(() => {
    const canvas = document.querySelector('[data-testid=viewer-canvas]');
    const copy = document.createElement('canvas');
    copy.width = canvas.width;
    copy.height = canvas.height;
    const ctx = copy.getContext('2d');
    ctx.drawImage(canvas, 0, 0);
    const { data } = ctx.getImageData(0, 0, copy.width, copy.height);
    // Pixels of the object's orange material (the body is blue-grey, the
    // floor grey), and every pixel for the diff.
    let orange = 0;
    for (let i = 0; i < data.length; i += 4) {
      if (data[i] > data[i + 2] + 50 && data[i] >= data[i + 1]) orange++;
    }
    return { width: copy.width, height: copy.height, orange, pixels: Array.from(data) };
  });
}

async function setFrame(page, frame) {
  await page.evaluate((f) => {
    const timeline = document.querySelector('[data-testid=timeline]');
    timeline.value = String(f);
    timeline.dispatchEvent(new Event('input', { bubbles: true }));
  }, frame);
}

test('upload a capture, watch the job, see the person move the object', { skip, timeout: jobTimeoutMs + 300_000 }, async () => {
  const { base } = await server('dev', ['--dev']);
  const { page, consoleErrors } = await openBrowser('dev');
  await withFailureShot(page, 'dev', async () => {
  await page.goto(base);
  await page.waitForSelector('body[data-ready=true]');

  // Drop the pose log and the mesh together; the report comes before any job.
  await dropCapture(page);
  await uploadAndCheck(page);
  await page.screenshot({ path: join(artifacts, '1-capture-report.png'), fullPage: true });

  // Few steps keep the CPU run short; two samples exercise switching.
  await page.fill('#steps', String(steps));
  await page.fill('#samples', String(samples));
  await page.fill('#seed', '7');
  // Every progress line the jobs list shows, to check it was live.
  await page.evaluate(() => {
    window.progressSeen = [];
    new MutationObserver(() => {
      const text = document.querySelector('[data-testid=job-list] li.job .progress-text')?.textContent;
      if (text && window.progressSeen.at(-1) !== text) window.progressSeen.push(text);
    }).observe(document.querySelector('[data-testid=job-list]'), { subtree: true, childList: true, characterData: true });
  });
  await page.click('[data-testid=start-job]');
  const row = page.locator('[data-testid=job-list] li.job').first();
  await row.waitFor();
  await page.screenshot({ path: join(artifacts, '2-job-started.png'), fullPage: true });
  await page.waitForFunction(
    () => ['succeeded', 'failed', 'canceled'].includes(document.querySelector('[data-testid=job-list] li.job')?.dataset.state),
    null,
    { timeout: jobTimeoutMs, polling: 500 },
  );
  const finalState = await row.getAttribute('data-state');
  if (finalState !== 'succeeded') {
    await page.screenshot({ path: join(artifacts, '3-job-failed.png'), fullPage: true });
    assert.fail(`the job ended ${finalState}: ${await row.textContent()}`);
  }

  const progressSeen = await page.evaluate(() => window.progressSeen);
  writeFileSync(join(artifacts, 'progress-lines.txt'), `${progressSeen.join('\n')}\n`);
  assert.ok(progressSeen.some((line) => /\d+%/.test(line)), `the list showed live progress: ${progressSeen.join(' | ')}`);

  // The job started here opens in the viewer by itself.
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=timeline]').max) > 0, null, { timeout: 60_000 });
  const frames = Number(await page.getAttribute('[data-testid=timeline]', 'max')) + 1;
  assert.ok(frames > 30, `the motion has ${frames} frames`);
  if ((await page.getAttribute('[data-testid=play]', 'aria-pressed')) === 'true') await page.click('[data-testid=play]');

  await setFrame(page, 0);
  const first = await canvasPixels(page, 0);
  await page.locator('#viewer-panel').screenshot({ path: join(artifacts, '4-viewer-frame-0.png') });
  const later = Math.floor((frames - 1) / 2);
  await setFrame(page, later);
  const second = await canvasPixels(page, later);
  await page.locator('#viewer-panel').screenshot({ path: join(artifacts, `5-viewer-frame-${later}.png`) });
  assert.match(await page.textContent('[data-testid=frame-label]'), new RegExp(`frame ${later} / ${frames - 1}`));
  assert.ok(first.orange > 50 && second.orange > 50, `the object is drawn (${first.orange}, ${second.orange} orange pixels)`);
  let changed = 0;
  for (let i = 0; i < first.pixels.length; i += 4) {
    const d = Math.abs(first.pixels[i] - second.pixels[i]) + Math.abs(first.pixels[i + 1] - second.pixels[i + 1]) + Math.abs(first.pixels[i + 2] - second.pixels[i + 2]);
    if (d > 24) changed++;
  }
  const total = first.width * first.height;
  assert.ok(changed > total * 0.002, `the figure moved: ${changed} of ${total} pixels changed between frames 0 and ${later}`);

  // Every format of every sample downloads.
  const sampleCount = await page.locator('[data-testid=sample] option').count();
  assert.equal(sampleCount, samples);
  for (let sample = 0; sample < sampleCount; sample++) {
    if (sample > 0) {
      await page.selectOption('[data-testid=sample]', String(sample));
      await page.waitForFunction((s) => document.querySelector('#downloads a')?.href.endsWith(`sample=${s}`), sample);
      await page.waitForFunction(() => document.querySelector('#viewer-message').hidden, null, { timeout: 60_000 });
    }
    const links = await page.$$eval('[data-testid=downloads] a', (as) => as.map((a) => ({ href: a.getAttribute('href'), format: a.dataset.format })));
    assert.deepEqual(links.map((l) => l.format).sort(), ['bvh', 'glb', 'json', 'npz']);
    for (const { href, format } of links) {
      const response = await page.request.get(base + href);
      assert.equal(response.status(), 200, `${href}`);
      const body = await response.body();
      const magic = { glb: 'glTF', json: '{', bvh: 'HIERARCHY', npz: 'PK' }[format];
      assert.equal(body.subarray(0, magic.length).toString('latin1'), magic, `${href} starts like a ${format} file`);
      if (format === 'json') assert.equal(JSON.parse(body.toString()).sample_index, sample);
    }
  }
  await page.screenshot({ path: join(artifacts, '6-finished.png'), fullPage: true });
  assert.deepEqual(consoleErrors, [], 'the page logged no console error');
  });
});

test('with auth: the token is asked for once and kept; a queued job shows its place and cancels', { skip, timeout: 180_000 }, async () => {
  // No --dev: every API call needs a token. No workers: jobs stay queued.
  const dataDir = join(state.tmp, 'data-auth');
  const token = (await runOmomo(['token', 'create', '--name', 'e2e', '--data-dir', dataDir])).trim();
  assert.ok(token.length > 16, 'omomo token create printed a token');
  const { base } = await server('auth', ['--workers', '0']);
  const { page, consoleErrors } = await openBrowser('auth');
  await withFailureShot(page, 'auth', async () => {
  await page.goto(base);
  await page.waitForSelector('body[data-ready=true]');
  await page.waitForSelector('#auth:not([hidden])');
  assert.match(await page.textContent('#auth-note'), /needs an API token/);

  // A wrong token is refused in words; the right one is kept.
  await page.fill('#token', 'omomo_not_a_token');
  await page.click('#auth-form button[type=submit]');
  await page.waitForSelector('#auth:not([hidden])');
  assert.match(await page.textContent('#auth-note'), /did not accept the saved token/);
  await page.fill('#token', token);
  await page.click('#auth-form button[type=submit]');
  await page.waitForSelector('#jobs-message:not([hidden])');
  assert.match(await page.textContent('#jobs-message'), /No jobs yet/);
  assert.equal(await page.evaluate(() => localStorage.getItem('omomo.token')), token);
  // Until here the refused requests were logged; from here on nothing may be.
  const refused = consoleErrors.splice(0);
  assert.ok(refused.every((e) => /401/.test(e)), `only the refused requests were logged: ${refused.join('; ')}`);

  // Once entered, the token survives a reload: no question, no 401.
  await page.reload();
  await page.waitForSelector('body[data-ready=true]');
  assert.equal(await page.isHidden('#auth'), true);
  assert.match(await page.textContent('#auth-toggle'), /saved/);

  // Upload (XHR), job creation and the event stream all carry the token.
  await dropCapture(page);
  await uploadAndCheck(page);
  await page.click('[data-testid=start-job]');
  const row = page.locator('[data-testid=job-list] li.job').first();
  await row.waitFor();
  await page.waitForFunction(() => /in the queue/i.test(document.querySelector('[data-testid=job-list] li.job .progress-text')?.textContent ?? ''));
  assert.equal(await row.getAttribute('data-state'), 'queued');
  assert.match(await row.locator('.progress-text').textContent(), /Next in the queue/);
  await page.screenshot({ path: join(artifacts, '7-auth-queued.png'), fullPage: true });
  await row.locator('button', { hasText: 'Cancel' }).click();
  await page.waitForFunction(() => document.querySelector('[data-testid=job-list] li.job')?.dataset.state === 'canceled');
  assert.equal(await row.locator('.badge').textContent(), 'Canceled');
  await page.screenshot({ path: join(artifacts, '8-auth-canceled.png'), fullPage: true });
  assert.deepEqual(consoleErrors, [], 'the page logged no console error after the token was entered');
  });
});
