// The browser test (web/test.sh runs it): web/dist served on 127.0.0.1, opened in Debian's
// Chromium, headless, WebGL2 on SwiftShader, driven by playwright-core (the DevTools protocol).
//
//  1. Free play on the official field: no error in the page (console errors, a panic's
//     message, uncaught exceptions), a canvas that is not blank (the screenshot's colours), the
//     canvas following the browser window's size; the time to the first frame and the frames
//     per second, printed.
//  2. Held keys drive the robot: W held, the robot's true pose (window.rafsim.pose()) moves
//     forward; D held, it turns.
//  3. The exports are downloads (report, TUM, screenshot), window.rafsim.report() is the
//     report so far.
//  4. The scenario picker opens a shipped scenario; the file button opens a scenario file (a
//     broken one shows the error `rafsim match` prints for it, a good one plays and its
//     report=1 is the native report byte for byte) and a level file (free play on it).
//  5. ?scenario=NAME&report=1 for every shipped scenario: the page's report against
//     `rafsim match NAME --report`, byte for byte (a difference fails, listed value by value).
//  6. ?bench=match: `rafsim bench match`'s table measured in the page, beside the native one
//     (one thread), printed for docs/benchmarks.md; not a pass/fail.
//
//   node web/test.mjs RAFSIM_BINARY      (web/test.sh installs playwright-core and runs this)
//   RAFSIM_WEB_SHOT=page.png             keeps free play's screenshot
import { execFileSync, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

// playwright-core from where web/test.sh installed it (not a dependency of the repository).
const tools = process.env.RAFSIM_WEB_TOOLS || path.join(os.homedir(), '.cache/rafsim-web-tools/node');
const { chromium } = createRequire(path.join(tools, 'package.json'))('playwright-core');

const ROOT = path.dirname(path.dirname(fileURLToPath(import.meta.url)));
const DIST = path.join(ROOT, 'web', 'dist');
const RAFSIM = process.argv[2];
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const failures = [];
const fail = (what) => { failures.push(what); console.log(`  FAIL: ${what}`); };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

if (!RAFSIM) throw new Error('usage: node web/test.mjs RAFSIM_BINARY');
if (!fs.existsSync(path.join(DIST, 'rafsim_bg.wasm'))) {
  console.error('web/dist is missing: run ./web/build.sh');
  process.exit(2);
}

/** web/dist on 127.0.0.1, a free port; .wasm as application/wasm (streamed compilation). */
function serve() {
  const types = { '.html': 'text/html', '.js': 'text/javascript', '.wasm': 'application/wasm' };
  const server = http.createServer((req, res) => {
    const name = decodeURIComponent(new URL(req.url, 'http://x').pathname);
    const file = path.join(DIST, name === '/' ? 'index.html' : name);
    if (!file.startsWith(DIST) || !fs.existsSync(file) || fs.statSync(file).isDirectory()) {
      res.writeHead(404).end();
      return;
    }
    res.writeHead(200, { 'content-type': types[path.extname(file)] || 'application/octet-stream' });
    fs.createReadStream(file).pipe(res);
  });
  return new Promise((resolve) => server.listen(0, '127.0.0.1', () =>
    resolve([server, `http://127.0.0.1:${server.address().port}/`])));
}

/** A page whose console errors and uncaught exceptions are kept (Bevy's control-flow
 *  exception is not an error). */
async function open(context, url) {
  const page = await context.newPage();
  page.errors = [];
  page.on('console', (m) => { if (m.type() === 'error') page.errors.push(m.text()); });
  page.on('pageerror', (e) => {
    if (!String(e).includes('Using exceptions for control flow')) page.errors.push(String(e));
  });
  const t0 = Date.now();
  await page.goto(url);
  page.loadMs = Date.now() - t0;
  return page;
}

const frames = (page, n, timeout = 180000) =>
  page.waitForFunction((n) => window.rafsim.frames >= n, n, { timeout, polling: 100 });
const state = (page) => page.evaluate(() => window.rafsim.state);
const statusText = (page) => page.evaluate(() => document.getElementById('status').textContent);

/** The colours in a PNG (ImageMagick). */
function colours(png) {
  const f = path.join(os.tmpdir(), `rafsim-shot-${process.pid}.png`);
  fs.writeFileSync(f, png);
  const n = Number(execFileSync('convert', [f, '-format', '%k', 'info:']).toString());
  fs.unlinkSync(f);
  return n;
}

/** `rafsim match FILE --report` run in `cwd`: its report's text. */
function nativeReport(file, cwd = ROOT) {
  const out = path.join(os.tmpdir(), `rafsim-native-${process.pid}.json`);
  spawnSync(RAFSIM, ['match', file, '--report', out], { cwd, stdio: 'ignore' });
  const text = fs.readFileSync(out, 'utf8');
  fs.unlinkSync(out);
  return text;
}

/** Value-by-value differences of two reports (numbers within 1e-12 relative marked). */
function differences(a, b, at = 'report', out = []) {
  if (a && b && typeof a === 'object' && typeof b === 'object' && Array.isArray(a) === Array.isArray(b)
      && (!Array.isArray(a) || a.length === b.length)) {
    for (const k of new Set([...Object.keys(a), ...Object.keys(b)])) differences(a[k], b[k], `${at}.${k}`, out);
  } else if (a !== b) {
    const near = typeof a === 'number' && typeof b === 'number'
      && Math.abs(a - b) <= 1e-12 * Math.max(Math.abs(a), Math.abs(b));
    out.push(`${at}: native ${JSON.stringify(a)}, page ${JSON.stringify(b)}${near ? ' (within 1e-12)' : ''}`);
  }
  return out;
}

/** The page's report=1 (or bench) output: #report's text once written. */
async function pageOutput(context, url) {
  const page = await open(context, url);
  await page.waitForFunction(() => document.getElementById('report').textContent !== ''
    || document.getElementById('status').className === 'error', null, { timeout: 600000, polling: 200 });
  const out = await page.evaluate(() => document.getElementById('report').textContent);
  const errors = page.errors.slice();
  const status = await statusText(page);
  await page.close();
  return { out, errors, status };
}

function sameReport(name, page, native) {
  if (page === native) {
    console.log(`  ${name}: the page's report is the native one, byte for byte`);
    return;
  }
  const diffs = differences(JSON.parse(native), JSON.parse(page));
  diffs.forEach((d) => console.log(`    ${d}`));
  fail(`${name}: the page's report is not the native one (${diffs.length} values differ)`);
}

async function freePlay(context, base) {
  console.log('free play');
  const page = await open(context, base);
  await frames(page, 40);
  const first = await page.evaluate(() => window.rafsim.firstFrameMs);
  const [f0, s0, t0] = [await page.evaluate(() => window.rafsim.frames), await state(page), Date.now()];
  await sleep(10000);
  const [f1, s1, t1] = [await page.evaluate(() => window.rafsim.frames), await state(page), Date.now()];
  const wall = (t1 - t0) / 1000;
  console.log(`  first frame ${(first / 1000).toFixed(2)} s after navigation (page load ${page.loadMs} ms); `
    + `${((f1 - f0) / wall).toFixed(1)} frames/s over ${wall.toFixed(1)} s; `
    + `simulated ${((s1.time - s0.time) / wall).toFixed(2)} s per wall second`);
  const fs1 = s1.frameStats;
  console.log(`  a frame: ${fs1.frameMs.toFixed(0)} ms, of which the simulation ${fs1.simMs.toFixed(0)} ms `
    + `(${fs1.simulatedMs.toFixed(0)} ms simulated) and our systems and UI ${fs1.oursMs.toFixed(0)} ms `
    + `(${fs1.frames} frames after the warm-up)`);
  const shot = await page.screenshot();
  if (process.env.RAFSIM_WEB_SHOT) fs.writeFileSync(process.env.RAFSIM_WEB_SHOT, shot);
  const n = colours(shot);
  console.log(`  the screenshot has ${n} colours`);
  if (n < 200) fail(`free play: the canvas looks blank (${n} colours)`);
  if (s1.scenario !== 'free play') fail(`free play: the page plays "${s1.scenario}"`);
  if (!s1.truth) fail('free play: no true pose through window.rafsim.pose()');

  // The canvas fills the page below the bar, and follows the window's size.
  const fits = () => page.evaluate(() => {
    const c = document.getElementById('bevy');
    const r = window.devicePixelRatio;
    return [c.width, c.height, Math.round(innerWidth * r), Math.round((innerHeight - 30) * r)];
  });
  for (const [w, h] of [[1280, 800], [900, 640]]) {
    await page.setViewportSize({ width: w, height: h });
    await sleep(1500);
    await frames(page, (await page.evaluate(() => window.rafsim.frames)) + 2);
    const [cw, ch, ww, wh] = await fits();
    console.log(`  window ${w}x${h}: canvas ${cw}x${ch} (room ${ww}x${wh})`);
    if (Math.abs(cw - ww) > 2 || Math.abs(ch - wh) > 2) fail(`free play: the canvas is ${cw}x${ch} in ${ww}x${wh}`);
  }
  await page.setViewportSize({ width: 1280, height: 800 });

  // Held keys drive: W forward, then D turns.
  await page.focus('#bevy');
  const drive = async (key, ms) => {
    const before = await page.evaluate(() => window.rafsim.pose());
    await page.keyboard.down(key);
    await sleep(ms);
    await page.keyboard.up(key);
    await sleep(1000);
    const after = await page.evaluate(() => window.rafsim.pose());
    return [before, after];
  };
  let [a, b] = await drive('KeyW', 4000);
  const moved = Math.hypot(b.x - a.x, b.y - a.y);
  const along = (b.x - a.x) * Math.cos(a.theta) + (b.y - a.y) * Math.sin(a.theta);
  console.log(`  W held 4 s: the robot moved ${(1000 * moved).toFixed(0)} mm, ${(1000 * along).toFixed(0)} mm along its heading`);
  if (!(along > 0.05 && along > 0.9 * moved)) fail(`held W: the robot moved ${moved} m, ${along} m forward`);
  [a, b] = await drive('KeyD', 3000);
  const turned = Math.atan2(Math.sin(b.theta - a.theta), Math.cos(b.theta - a.theta));
  console.log(`  D held 3 s: the robot turned ${(turned * 180 / Math.PI).toFixed(1)}°`);
  if (!(turned < -0.05)) fail(`held D: the robot turned ${turned} rad (clockwise is negative)`);

  // The exports are downloads; the report hook is the report so far.
  for (const [what, expect] of [['report', /^report-\d+\.json$/], ['tum', /^tum-\d+-[a-z0-9-]+\.tum$/],
    ['screenshot', /^screenshot-\d+\.png$/]]) {
    const got = [];
    const listen = (d) => got.push(d);
    page.on('download', listen);
    await page.evaluate((w) => window.rafsim.export(w), what);
    await sleep(what === 'screenshot' ? 6000 : 3000);
    page.off('download', listen);
    const names = got.map((d) => d.suggestedFilename());
    console.log(`  export ${what}: downloads ${names.join(', ') || 'none'}`);
    if (!names.length || !names.every((n) => expect.test(n))) fail(`export ${what}: downloads [${names}]`);
    for (const d of got) {
      const bytes = fs.readFileSync(await d.path());
      if (what === 'report' && JSON.parse(bytes).scenario?.name !== 'free play') fail('export report: not the run\'s report');
      if (what === 'tum' && !/^[0-9.]+ /.test(bytes.toString())) fail(`export tum: ${d.suggestedFilename()} is not TUM`);
      if (what === 'screenshot' && colours(bytes) < 200) fail('export screenshot: blank');
    }
    if (what === 'tum' && !names.some((n) => n.endsWith('-truth.tum'))) fail('export tum: no truth trajectory');
  }
  const report = JSON.parse(await page.evaluate(() => window.rafsim.report()));
  const now = await state(page);
  console.log(`  rafsim.report(): ${report.scenario.name}, score ${report.score}`);
  if (report.scenario.name !== 'free play' || report.score !== now.score) fail('rafsim.report(): not the run\'s');
  page.errors.forEach((e) => fail(`free play: error in the page: ${e}`));
  await page.close();
}

async function picker(context, base) {
  console.log('the scenario picker');
  const page = await open(context, base);
  await frames(page, 3);
  await Promise.all([page.waitForURL(/scenario=round3_analytic/), page.selectOption('#scenarios', 'round3_analytic')]);
  await frames(page, 3);
  const s = await state(page);
  console.log(`  picked round3_analytic: the page plays "${s.scenario}"`);
  if (s.scenario !== 'Round 3, analytic EKF') fail(`picker: plays "${s.scenario}"`);
  const shown = await page.$eval('#scenarios', (x) => x.value);
  if (shown !== 'round3_analytic') fail(`picker: shows "${shown}" after round3_analytic opened`);
  const options = await page.$$eval('#scenarios option', (o) => o.map((x) => x.value).filter(Boolean));
  const shipped = fs.readdirSync(path.join(ROOT, 'levels', 'scenarios')).filter((f) => f.endsWith('.ron')).map((f) => f.slice(0, -4)).sort();
  if (options.join() !== shipped.join()) fail(`picker offers [${options}], shipped [${shipped}]`);
  page.errors.forEach((e) => fail(`picker: error in the page: ${e}`));
  await page.close();
}

async function openFiles(context, base, tmp) {
  console.log('opening files');
  // The page's file system is the levels folder: so is this one's for the native runs.
  fs.cpSync(path.join(ROOT, 'levels'), path.join(tmp, 'levels'), { recursive: true });
  const shippedRound1 = fs.readFileSync(path.join(ROOT, 'levels/scenarios/round1_analytic.ron'), 'utf8');
  const openFile = async (page, name, text) => {
    fs.writeFileSync(path.join(tmp, name), text);
    await Promise.all([page.waitForURL(new RegExp(`open=${name}`)), page.setInputFiles('#open', path.join(tmp, name))]);
  };
  const page = await open(context, base);
  await frames(page, 3);

  // A broken scenario: the page says what `rafsim match` says, file, line and column.
  const broken = shippedRound1.replace('round: 1,', 'round: one,');
  await openFile(page, 'broken.ron', broken);
  await page.waitForFunction(() => document.getElementById('status').className === 'error', null, { timeout: 60000 });
  const shown = await statusText(page);
  fs.writeFileSync(path.join(tmp, 'levels/scenarios/broken.ron'), broken);
  const cli = spawnSync(RAFSIM, ['match', 'levels/scenarios/broken.ron'], { cwd: tmp, encoding: 'utf8' });
  console.log(`  broken.ron: the page says "${shown.trim()}"; rafsim match says "${cli.stderr.trim()}" (exit ${cli.status})`);
  if (cli.status !== 2 || !cli.stderr.includes(shown.trim())) fail('broken.ron: the page\'s error is not the command line\'s');
  if (!/levels\/scenarios\/broken\.ron:\d+:\d+/.test(shown)) fail(`broken.ron: the error names no place: ${shown}`);
  // The page logs what it shows (console.error): expected here.
  page.errors = page.errors.filter((e) => e.trim() !== shown.trim());

  // A good one (round 1 with another seed): it plays, and its report=1 is the native report.
  const mine = shippedRound1.replace('seed: 1,', 'seed: 5,').replace('Round 1, analytic EKF', 'my round');
  await openFile(page, 'my_round.ron', mine);
  await frames(page, 3);
  const s = await state(page);
  console.log(`  my_round.ron: the page plays "${s.scenario}"`);
  if (s.scenario !== 'my round') fail(`my_round.ron: plays "${s.scenario}"`);
  await page.goto(`${base}?open=my_round.ron&report=1`);
  await page.waitForFunction(() => document.getElementById('report').textContent !== ''
    || document.getElementById('status').className === 'error', null, { timeout: 600000 });
  const report = await page.evaluate(() => document.getElementById('report').textContent);
  fs.writeFileSync(path.join(tmp, 'levels/scenarios/my_round.ron'), mine);
  sameReport('my_round.ron (opened)', report, nativeReport('levels/scenarios/my_round.ron', tmp));

  // A level file: free play on it.
  const level = fs.readFileSync(path.join(ROOT, 'levels/robotatfactory4.ron'), 'utf8')
    .replace('name: "RobotAtFactory 4.0 (official field)"', 'name: "my field"');
  await page.goto(base);
  await frames(page, 3);
  await openFile(page, 'my_field.ron', level);
  await frames(page, 3);
  const report2 = JSON.parse(await page.evaluate(() => window.rafsim.report()));
  console.log(`  my_field.ron: ${report2.scenario.name} on "${report2.scenario.level}" (${report2.scenario.file})`);
  if (report2.scenario.level !== 'my field') fail(`my_field.ron: plays on ${report2.scenario.level}`);
  page.errors.forEach((e) => fail(`opening files: error in the page: ${e}`));
  await page.close();
}

async function reports(context, base) {
  console.log('every shipped scenario, report=1 against rafsim match');
  const names = fs.readdirSync(path.join(ROOT, 'levels', 'scenarios')).filter((f) => f.endsWith('.ron')).map((f) => f.slice(0, -4)).sort();
  for (const name of names) {
    const t = Date.now();
    const { out, errors, status } = await pageOutput(context, `${base}?scenario=${name}&report=1`);
    errors.forEach((e) => fail(`${name}: error in the page: ${e}`));
    if (!out) { fail(`${name}: no report in the page; status: ${status}`); continue; }
    sameReport(`${name} (${((Date.now() - t) / 1000).toFixed(1)} s in the page)`, out, nativeReport(`levels/scenarios/${name}.ron`));
  }
}

async function bench(context, base) {
  const secs = Number(process.env.RAFSIM_WEB_BENCH_SECS || 20);
  if (!secs) return;
  console.log(`bench match round3_analytic, ${secs} s simulated: the page, then native on one thread`);
  const { out, status } = await pageOutput(context, `${base}?scenario=round3_analytic&bench=match&secs=${secs}`);
  console.log(out || `  no table: ${status}`);
  if (!out) fail(`bench: no table in the page: ${status}`);
  const native = spawnSync(RAFSIM, ['bench', 'match', '--scenario', 'levels/scenarios/round3_analytic.ron',
    '--secs', String(secs)], { cwd: ROOT, encoding: 'utf8', env: { ...process.env, RAYON_NUM_THREADS: '1' } });
  console.log(native.stdout || native.stderr);
  if (native.status !== 0) fail('bench: rafsim bench match failed');
}

const [server, base] = await serve();
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'rafsim-web-'));
const browser = await chromium.launch({
  executablePath: CHROMIUM,
  args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});
try {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, acceptDownloads: true });
  const only = process.env.RAFSIM_WEB_TEST;
  for (const [name, step] of [['free', freePlay], ['picker', picker], ['open', openFiles],
    ['reports', reports], ['bench', bench]]) {
    if (!only || only.split(',').includes(name)) await step(context, base, tmp);
  }
} finally {
  await browser.close();
  server.close();
  fs.rmSync(tmp, { recursive: true, force: true });
}
if (failures.length) {
  console.log(`FAILED:\n${failures.join('\n')}`);
  process.exit(1);
}
console.log('ok');
