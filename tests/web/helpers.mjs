// Helpers of the browser tests: the page's own static server (tools/serve.mjs on a free port) and Debian's
// Chromium driven by playwright-core (TOOLCHAIN.md: no downloaded browsers here).

import { spawn } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const repoRoot = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
export const webRoot = process.env.RMORPH_WEB_ROOT ? path.resolve(process.env.RMORPH_WEB_ROOT) : path.join(repoRoot, 'build', 'web');
export const artifactDir = path.join(repoRoot, 'build', 'web-test');

export const CHROMIUM = process.env.RMORPH_CHROMIUM || '/usr/bin/chromium';
export const CHROMIUM_ARGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
];

/** Fails with the command to run when the page has not been assembled. */
export function requireAssembledPage() {
  for (const f of ['index.html', 'app.js', 'worker.js', 'rmorph_web.js', 'rmorph_web.wasm', 'default_model.glb']) {
    if (!fs.existsSync(path.join(webRoot, f))) {
      throw new Error(`${path.join(webRoot, f)} is missing: run bash tools/assemble-web.sh first`);
    }
  }
}

/**
 * Starts tools/serve.mjs on a free port; resolves with { url, stop() } once it prints its URL.
 * @param {string} root the directory to serve
 */
export function startServer(root = webRoot) {
  const child = spawn(process.execPath, [path.join(repoRoot, 'tools', 'serve.mjs'), '--port', '0', '--root', root], {
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  let stderr = '';
  child.stderr.on('data', (d) => { stderr += d; });
  return new Promise((resolve, reject) => {
    let stdout = '';
    const timer = setTimeout(() => {
      child.kill();
      reject(new Error(`serve.mjs did not start within 10 s: ${stderr}`));
    }, 10_000);
    child.on('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`serve.mjs exited with ${code}: ${stderr}`));
    });
    child.stdout.on('data', (d) => {
      stdout += d;
      const m = stdout.match(/(http:\/\/[^\s]+\/)/);
      if (!m) return;
      clearTimeout(timer);
      child.removeAllListeners('exit');
      resolve({
        url: m[1],
        stop: () => new Promise((done) => {
          if (child.exitCode !== null) return done();
          child.on('exit', () => done());
          child.kill('SIGTERM');
        }),
      });
    });
  });
}

/**
 * Launches Debian's Chromium headless. playwright's launch() gives every browser a fresh temporary
 * user-data-dir (and refuses a --user-data-dir argument), so no profile state is shared between runs.
 */
export async function launchChromium(extraArgs = []) {
  const { chromium } = await import('playwright-core');
  if (!fs.existsSync(CHROMIUM)) throw new Error(`${CHROMIUM} not found (apt-get install chromium)`);
  return chromium.launch({ executablePath: CHROMIUM, headless: true, args: [...CHROMIUM_ARGS, ...extraArgs] });
}

export const delay = (ms) => new Promise((r) => setTimeout(r, ms));

/** Opens the page at `url` in `page` and waits until it is ready (default model loaded) and idle. */
export async function gotoReady(page, url) {
  await page.goto(url);
  await page.evaluate(() => window.rmorphPage.ready);
  await page.evaluate(() => window.rmorphPage.whenIdle());
}
