#!/usr/bin/env node
// A dependency-free static file server for the assembled page (build/web by default). Node 18+.
//
//   node tools/serve.mjs [--port N] [--root DIR] [--host H]
//
// --port 0 picks a free port. Prints "rmorph page: http://HOST:PORT/" on stdout once listening (tests read
// that line). GET and HEAD only; paths are resolved inside the root and anything that escapes it (.., %2e%2e,
// encoded slashes, NUL) is refused; directories serve their index.html. No caching, so a rebuilt page shows
// at once.

import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const repoRoot = path.resolve(here, '..');

/** MIME types by extension; anything else is application/octet-stream. */
export const MIME_TYPES = {
  '.html': 'text/html; charset=utf-8',
  '.js': 'text/javascript; charset=utf-8',
  '.mjs': 'text/javascript; charset=utf-8',
  '.css': 'text/css; charset=utf-8',
  '.json': 'application/json; charset=utf-8',
  '.map': 'application/json; charset=utf-8',
  '.txt': 'text/plain; charset=utf-8',
  '.svg': 'image/svg+xml',
  '.png': 'image/png',
  '.ico': 'image/x-icon',
  '.wasm': 'application/wasm',
  '.glb': 'model/gltf-binary',
  '.gltf': 'model/gltf+json',
  '.ply': 'application/octet-stream',
  '.obj': 'text/plain; charset=utf-8',
  '.stl': 'application/octet-stream',
};

function parseArgs(argv) {
  const opts = { port: 8080, root: path.join(repoRoot, 'build', 'web'), host: '127.0.0.1' };
  for (let i = 0; i < argv.length; ++i) {
    const a = argv[i];
    const value = () => {
      if (i + 1 >= argv.length) usage(`${a} needs a value`);
      return argv[++i];
    };
    if (a === '--port') {
      const p = Number(value());
      if (!Number.isInteger(p) || p < 0 || p > 65535) usage(`--port: expected an integer in [0, 65535]`);
      opts.port = p;
    } else if (a === '--root') {
      opts.root = path.resolve(value());
    } else if (a === '--host') {
      opts.host = value();
    } else if (a === '--help' || a === '-h') {
      process.stdout.write('usage: node tools/serve.mjs [--port N (default 8080, 0 = any free)] [--root DIR (default build/web)] [--host H (default 127.0.0.1)]\n');
      process.exit(0);
    } else {
      usage(`unknown argument ${a}`);
    }
  }
  return opts;
}

function usage(message) {
  process.stderr.write(`serve.mjs: ${message}\nusage: node tools/serve.mjs [--port N] [--root DIR] [--host H]\n`);
  process.exit(2);
}

/**
 * Maps a request URL path to a file under root, or null when it is malformed or leaves the root.
 * @param {string} root absolute, resolved
 * @param {string} urlPath the request's path, percent-encoded, without query
 */
export function resolveInside(root, urlPath) {
  let decoded;
  try {
    decoded = decodeURIComponent(urlPath);
  } catch {
    return null;
  }
  if (decoded.includes('\0') || decoded.includes('\\')) return null;
  const segments = decoded.split('/');
  if (segments.some((s) => s === '..')) return null;
  const full = path.resolve(root, '.' + path.posix.normalize('/' + decoded));
  if (full !== root && !full.startsWith(root + path.sep)) return null;
  return full;
}

export function createServer(root) {
  const realRoot = fs.realpathSync(root);
  return http.createServer((req, res) => {
    const send = (code, text) => {
      res.writeHead(code, { 'Content-Type': 'text/plain; charset=utf-8', 'Cache-Control': 'no-store' });
      res.end(req.method === 'HEAD' ? undefined : text + '\n');
    };
    if (req.method !== 'GET' && req.method !== 'HEAD') {
      res.setHeader('Allow', 'GET, HEAD');
      return send(405, 'method not allowed');
    }
    const urlPath = (req.url || '/').split('?')[0].split('#')[0];
    let file = resolveInside(realRoot, urlPath);
    if (!file) return send(400, 'bad path');
    fs.stat(file, (err, st) => {
      if (!err && st.isDirectory()) {
        if (!urlPath.endsWith('/')) {
          res.writeHead(301, { Location: urlPath + '/' });
          return res.end();
        }
        file = path.join(file, 'index.html');
      }
      // Symbolic links that point outside the root are refused too.
      fs.realpath(file, (err2, real) => {
        if (err2) return send(404, 'not found');
        if (real !== realRoot && !real.startsWith(realRoot + path.sep)) return send(403, 'forbidden');
        fs.stat(real, (err3, st3) => {
          if (err3 || !st3.isFile()) return send(404, 'not found');
          const type = MIME_TYPES[path.extname(real).toLowerCase()] || 'application/octet-stream';
          res.writeHead(200, {
            'Content-Type': type,
            'Content-Length': st3.size,
            'Cache-Control': 'no-store',
            'X-Content-Type-Options': 'nosniff',
          });
          if (req.method === 'HEAD') return res.end();
          const stream = fs.createReadStream(real);
          stream.on('error', () => res.destroy());
          stream.pipe(res);
        });
      });
    });
  });
}

const isMain = process.argv[1] && path.resolve(process.argv[1]) === fileURLToPath(import.meta.url);
if (isMain) {
  const opts = parseArgs(process.argv.slice(2));
  if (!fs.existsSync(opts.root) || !fs.statSync(opts.root).isDirectory()) {
    process.stderr.write(`serve.mjs: ${opts.root}: no such directory (run bash tools/assemble-web.sh first)\n`);
    process.exit(1);
  }
  const server = createServer(opts.root);
  server.on('error', (e) => {
    process.stderr.write(`serve.mjs: ${e.message}\n`);
    process.exit(1);
  });
  server.listen(opts.port, opts.host, () => {
    const { port } = server.address();
    const shownHost = opts.host.includes(':') ? `[${opts.host}]` : opts.host;
    process.stdout.write(`rmorph page: http://${shownHost}:${port}/  (serving ${opts.root})\n`);
  });
  const stop = () => {
    server.close(() => process.exit(0));
    server.closeAllConnections(); // node 18 keeps idle keep-alive sockets open otherwise
    setTimeout(() => process.exit(0), 1000).unref();
  };
  process.on('SIGINT', stop);
  process.on('SIGTERM', stop);
}
