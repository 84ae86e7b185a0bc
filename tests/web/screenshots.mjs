// Takes the page's screenshots for a person to look at (not a test): the start, the fitted scan side by
// side, and the controls scrolled down. Writes build/web-test/shot-*.png.
//
//   node tests/web/screenshots.mjs [SCAN.ply]
import fs from 'node:fs';
import path from 'node:path';
import { artifactDir, launchChromium, startServer } from './helpers.mjs';

const server = await startServer();
const browser = await launchChromium();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
  await page.goto(server.url);
  await page.evaluate(() => window.rmorphPage.ready);
  await page.evaluate(() => window.rmorphPage.whenIdle());
  fs.mkdirSync(artifactDir, { recursive: true });
  await page.screenshot({ path: path.join(artifactDir, 'shot-start.png') });
  const scan = process.argv[2];
  if (scan) {
    await page.locator('[data-testid="scan-input"]').setInputFiles(scan);
    await page.waitForFunction(() => window.rmorphPage.state().exampleKind === 'fitted' || window.rmorphPage.state().statusKind === 'error', null, { timeout: 120_000 });
    await page.evaluate(() => window.rmorphPage.whenIdle());
    await page.screenshot({ path: path.join(artifactDir, 'shot-fitted.png') });
  }
  await page.locator('.controls').evaluate((el) => { el.scrollTop = el.scrollHeight; });
  await page.locator('[data-testid="caricature-slider"]').fill('2');
  await page.evaluate(() => window.rmorphPage.whenIdle());
  await page.screenshot({ path: path.join(artifactDir, 'shot-explore.png') });
} finally {
  await browser.close();
  await server.stop();
}
