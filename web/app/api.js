// The omomo HTTP API (`/v1`), as the app uses it: the bearer token kept in
// the browser, problem+json errors turned into ApiError, uploads with
// progress, and job event streams that reconnect.

import { readEventStream } from './sse.js';

/** localStorage key of the API token. */
export const TOKEN_KEY = 'omomo.token';

/** A failed request: HTTP `status` (0 when the server was not reached), the problem's stable `code` and `detail`. */
export class ApiError extends Error {
  constructor({ status, code, detail, title }) {
    super(detail || title || code || `HTTP ${status}`);
    this.name = 'ApiError';
    this.status = status;
    this.code = code ?? '';
    this.detail = detail ?? '';
    this.title = title ?? '';
  }
}

/**
 * The ApiError for a non-2xx answer: `status` and the `text` of its body,
 * read as problem+json when it is JSON with a `code`.
 */
export function problemFromText(status, text) {
  try {
    const body = JSON.parse(text);
    if (body && typeof body === 'object') {
      return new ApiError({
        status,
        code: typeof body.code === 'string' ? body.code : '',
        detail: typeof body.detail === 'string' ? body.detail : '',
        title: typeof body.title === 'string' ? body.title : '',
      });
    }
  } catch {
    // Not JSON (a proxy's HTML page, say): keep the first line of text.
  }
  const detail = (text ?? '').trim().split('\n')[0].slice(0, 200);
  return new ApiError({ status, code: '', detail });
}

/** Waits `ms` milliseconds, or rejects when `signal` aborts. */
function sleep(ms, signal) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(resolve, ms);
    signal?.addEventListener('abort', () => {
      clearTimeout(timer);
      reject(signal.reason);
    }, { once: true });
  });
}

const TERMINAL = new Set(['succeeded', 'failed', 'canceled']);

/** Whether a job `state` is final. */
export function isTerminal(state) {
  return TERMINAL.has(state);
}

export class Api {
  /**
   * `base`: URL prefix of the server ("" for the page's own origin);
   * `storage`: where the token is kept (localStorage by default).
   */
  constructor({ base = '', storage = globalThis.localStorage, fetchImpl = globalThis.fetch.bind(globalThis) } = {}) {
    this.base = base;
    this.storage = storage;
    this.fetchImpl = fetchImpl;
  }

  /** The saved token, or "". */
  get token() {
    try {
      return this.storage?.getItem(TOKEN_KEY) ?? '';
    } catch {
      return '';
    }
  }

  /** Saves `token` for later visits ("" forgets it). */
  setToken(token) {
    const trimmed = (token ?? '').trim();
    if (trimmed) this.storage?.setItem(TOKEN_KEY, trimmed);
    else this.storage?.removeItem(TOKEN_KEY);
  }

  authHeaders() {
    const token = this.token;
    return token ? { Authorization: `Bearer ${token}` } : {};
  }

  /** fetch() with the token; network failures become ApiError status 0. */
  async send(path, init = {}) {
    const headers = { ...this.authHeaders(), ...(init.headers ?? {}) };
    try {
      return await this.fetchImpl(this.base + path, { ...init, headers });
    } catch (err) {
      if (err?.name === 'AbortError') throw err;
      throw new ApiError({ status: 0, code: 'network', detail: String(err?.message ?? err) });
    }
  }

  /** A JSON request; resolves to `{status, body, headers}` or throws ApiError. */
  async request(method, path, { json, signal } = {}) {
    const init = { method, signal, headers: { Accept: 'application/json' } };
    if (json !== undefined) {
      init.headers['Content-Type'] = 'application/json';
      init.body = JSON.stringify(json);
    }
    const response = await this.send(path, init);
    const text = await response.text();
    if (!response.ok) throw problemFromText(response.status, text);
    return { status: response.status, body: text ? JSON.parse(text) : null, headers: response.headers };
  }

  /**
   * Uploads a capture: `files` = `{pose_log, mesh, offset?}` (File or
   * Blob with a name), `options` = the capture options object (omitted
   * when empty). `onProgress(sent, total)` follows the upload.
   */
  uploadCapture(files, options = {}, onProgress = () => {}) {
    const form = new FormData();
    for (const part of ['pose_log', 'mesh', 'offset']) {
      if (files[part]) form.append(part, files[part], files[part].name);
    }
    if (Object.keys(options).length > 0) {
      form.append('options', new Blob([JSON.stringify(options)], { type: 'application/json' }), 'options.json');
    }
    if (typeof XMLHttpRequest === 'undefined') {
      return this.send('/v1/captures', { method: 'POST', body: form }).then(async (response) => {
        const text = await response.text();
        if (!response.ok) throw problemFromText(response.status, text);
        return JSON.parse(text);
      });
    }
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open('POST', this.base + '/v1/captures');
      for (const [name, value] of Object.entries(this.authHeaders())) xhr.setRequestHeader(name, value);
      xhr.setRequestHeader('Accept', 'application/json');
      xhr.upload.addEventListener('progress', (e) => {
        if (e.lengthComputable) onProgress(e.loaded, e.total);
      });
      xhr.addEventListener('load', () => {
        if (xhr.status >= 200 && xhr.status < 300) {
          try {
            resolve(JSON.parse(xhr.responseText));
          } catch (err) {
            reject(new ApiError({ status: xhr.status, code: '', detail: `unreadable answer: ${err.message}` }));
          }
        } else {
          reject(problemFromText(xhr.status, xhr.responseText));
        }
      });
      xhr.addEventListener('error', () => reject(new ApiError({ status: 0, code: 'network', detail: 'the upload did not reach the server' })));
      xhr.send(form);
    });
  }

  async getCapture(id) {
    return (await this.request('GET', `/v1/captures/${encodeURIComponent(id)}`)).body;
  }

  async createJob(body) {
    return (await this.request('POST', '/v1/jobs', { json: body })).body;
  }

  async getJob(id) {
    return (await this.request('GET', `/v1/jobs/${encodeURIComponent(id)}`)).body;
  }

  /** One page of jobs, newest first: `{items, next_after}`. */
  async listJobs({ state, limit, after } = {}) {
    const query = new URLSearchParams();
    if (state) query.set('state', state);
    if (limit) query.set('limit', String(limit));
    if (after) query.set('after', after);
    const qs = query.toString();
    return (await this.request('GET', `/v1/jobs${qs ? `?${qs}` : ''}`)).body;
  }

  async cancelJob(id) {
    return (await this.request('POST', `/v1/jobs/${encodeURIComponent(id)}/cancel`)).body;
  }

  /** The bytes of an output file (`href` as the job's `outputs` give it). */
  async fetchOutput(href, { signal } = {}) {
    const response = await this.send(href, { signal });
    if (!response.ok) throw problemFromText(response.status, await response.text());
    return response.arrayBuffer();
  }

  /**
   * Follows job `id` until it reaches a final state: `onJob(job)` for every
   * snapshot, `onProgress(progress)` in between. A dropped stream is
   * reopened (after a fresh snapshot) with growing pauses. Resolves with
   * the final job; rejects with an ApiError the stream cannot recover from
   * (401, 404), or when `signal` aborts.
   */
  async watchJob(id, { onJob = () => {}, onProgress = () => {}, signal } = {}) {
    let last = null;
    let pause = 500;
    for (;;) {
      try {
        const response = await this.send(`/v1/jobs/${encodeURIComponent(id)}/events`, {
          signal,
          headers: { Accept: 'text/event-stream' },
        });
        if (!response.ok) throw problemFromText(response.status, await response.text());
        await readEventStream(response, (event) => {
          const data = JSON.parse(event.data);
          if (event.event === 'job') {
            last = data;
            onJob(data);
          } else if (event.event === 'progress') {
            onProgress(data);
          }
          pause = 500;
        });
        if (last && isTerminal(last.state)) return last;
      } catch (err) {
        if (signal?.aborted) throw err;
        if (err instanceof ApiError && err.status >= 400 && err.status < 500 && err.status !== 408 && err.status !== 429) throw err;
      }
      await sleep(pause, signal);
      pause = Math.min(pause * 2, 10_000);
      // The stream starts with a snapshot, so nothing is lost in between.
    }
  }
}
