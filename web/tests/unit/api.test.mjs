// The API client against a real HTTP server on loopback (node:http), so
// headers, status codes and streamed bodies go through a real socket.
import assert from 'node:assert/strict';
import { createServer } from 'node:http';
import { test } from 'node:test';

import { Api, ApiError, TOKEN_KEY, problemFromText } from '../../app/api.js';

class MemoryStorage {
  constructor() { this.map = new Map(); }
  getItem(k) { return this.map.has(k) ? this.map.get(k) : null; }
  setItem(k, v) { this.map.set(k, String(v)); }
  removeItem(k) { this.map.delete(k); }
}

async function listen(handler) {
  const server = createServer(handler);
  await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
  const { port } = server.address();
  return { base: `http://127.0.0.1:${port}`, close: () => new Promise((r) => server.close(r)) };
}

test('problem+json bodies become ApiErrors with their code; other bodies keep their first line', () => {
  const err = problemFromText(422, JSON.stringify({
    type: 'urn:omomo:problem:invalid_steps', title: 'Unprocessable Entity', status: 422,
    detail: 'ddim steps must be between 1 and 1000, got 0', code: 'invalid_steps',
  }));
  assert.ok(err instanceof ApiError);
  assert.equal(err.status, 422);
  assert.equal(err.code, 'invalid_steps');
  assert.equal(err.detail, 'ddim steps must be between 1 and 1000, got 0');
  const html = problemFromText(502, '<html>Bad Gateway</html>\n<body>');
  assert.equal(html.code, '');
  assert.equal(html.detail, '<html>Bad Gateway</html>');
});

test('the saved token is sent as a bearer token, and none without one', async () => {
  const seen = [];
  const server = await listen((req, res) => {
    seen.push(req.headers.authorization ?? null);
    res.setHeader('content-type', 'application/json');
    res.end(JSON.stringify({ items: [], next_after: null }));
  });
  try {
    const storage = new MemoryStorage();
    const api = new Api({ base: server.base, storage });
    await api.listJobs({ limit: 5 });
    api.setToken('  omomo_secret  ');
    assert.equal(storage.getItem(TOKEN_KEY), 'omomo_secret');
    await api.listJobs();
    api.setToken('');
    assert.equal(storage.getItem(TOKEN_KEY), null);
    await api.listJobs();
    assert.deepEqual(seen, [null, 'Bearer omomo_secret', null]);
  } finally {
    await server.close();
  }
});

test('list queries and job bodies reach the server as sent', async () => {
  const requests = [];
  const server = await listen(async (req, res) => {
    let body = '';
    for await (const chunk of req) body += chunk;
    requests.push({ method: req.method, url: req.url, type: req.headers['content-type'], body });
    res.statusCode = req.method === 'POST' ? 202 : 200;
    res.setHeader('content-type', 'application/json');
    res.end(JSON.stringify({ id: 'job_1', state: 'queued', items: [] }));
  });
  try {
    const api = new Api({ base: server.base, storage: new MemoryStorage() });
    await api.listJobs({ state: 'running', limit: 3, after: 'job_9' });
    const job = await api.createJob({ capture_id: 'cap_1', sampler: 'ddim', steps: 2 });
    assert.equal(job.id, 'job_1');
    await api.cancelJob('job_1');
    assert.deepEqual(requests.map((r) => `${r.method} ${r.url}`), [
      'GET /v1/jobs?state=running&limit=3&after=job_9',
      'POST /v1/jobs',
      'POST /v1/jobs/job_1/cancel',
    ]);
    assert.equal(requests[1].type, 'application/json');
    assert.deepEqual(JSON.parse(requests[1].body), { capture_id: 'cap_1', sampler: 'ddim', steps: 2 });
  } finally {
    await server.close();
  }
});

test('errors carry the problem code, and an unreachable server is status 0', async () => {
  const server = await listen((req, res) => {
    res.statusCode = 401;
    res.setHeader('content-type', 'application/problem+json');
    res.end(JSON.stringify({ type: 'urn:omomo:problem:unauthorized', title: 'Unauthorized', status: 401, detail: 'missing bearer token', code: 'unauthorized' }));
  });
  const api = new Api({ base: server.base, storage: new MemoryStorage() });
  await assert.rejects(api.getJob('job_x'), (err) => err instanceof ApiError && err.status === 401 && err.code === 'unauthorized');
  await server.close();
  await assert.rejects(api.getJob('job_x'), (err) => err instanceof ApiError && err.status === 0);
});

test('watchJob follows progress, reconnects after a dropped stream and ends at a final state', async () => {
  let connections = 0;
  const job = (state, percent) => ({ id: 'job_1', state, progress: { stage: 'body', percent } });
  const server = await listen((req, res) => {
    assert.equal(req.url, '/v1/jobs/job_1/events');
    connections++;
    res.setHeader('content-type', 'text/event-stream');
    if (connections === 1) {
      // Drops after some progress, before the job finishes.
      res.write(`event: job\ndata: ${JSON.stringify(job('running', 10))}\n\n`);
      res.write(`event: progress\ndata: ${JSON.stringify({ stage: 'body', percent: 40 })}\n\n`);
      setTimeout(() => res.destroy(), 50);
    } else {
      res.write(`event: job\ndata: ${JSON.stringify(job('running', 60))}\n\n`);
      res.write(': keep-alive\n\n');
      res.end(`event: job\ndata: ${JSON.stringify(job('succeeded', 100))}\n\n`);
    }
  });
  try {
    const api = new Api({ base: server.base, storage: new MemoryStorage() });
    const seen = [];
    const last = await api.watchJob('job_1', {
      onJob: (j) => seen.push(`job ${j.state} ${j.progress.percent}`),
      onProgress: (p) => seen.push(`progress ${p.percent}`),
    });
    assert.equal(last.state, 'succeeded');
    assert.equal(connections, 2);
    assert.deepEqual(seen, ['job running 10', 'progress 40', 'job running 60', 'job succeeded 100']);
  } finally {
    await server.close();
  }
});

test('watchJob gives up on a job that does not exist', async () => {
  const server = await listen((req, res) => {
    res.statusCode = 404;
    res.setHeader('content-type', 'application/problem+json');
    res.end(JSON.stringify({ status: 404, code: 'job_not_found', detail: 'no job job_2' }));
  });
  try {
    const api = new Api({ base: server.base, storage: new MemoryStorage() });
    await assert.rejects(api.watchJob('job_2'), (err) => err.code === 'job_not_found');
  } finally {
    await server.close();
  }
});
