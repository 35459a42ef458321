// The jobs panel: the tenant's jobs, newest first, each with its state,
// a live progress bar (from the job's event stream), its place in the
// queue, a cancel button, and its error in words. Rows are built once and
// updated in place, so a click is never lost to a progress redraw.

import { ApiError, isTerminal } from './api.js';
import { h, replaceChildren } from './dom.js';
import { STATE_LABELS, explainProblem, formatClock, progressText } from './words.js';

const PAGE_SIZE = 20;

const CONTACT_TEXT = {
  hysteresis: 'hands attach and release',
  reference: 'hands attach at first touch',
  off: 'hands free',
};

/** "DDIM, 50 steps · 2 samples · seed 7 · hands attach and release" */
export function parametersText(parameters) {
  if (!parameters) return '';
  const p = parameters;
  const parts = [
    p.sampler === 'ddim' ? `DDIM, ${p.steps} steps` : `DDPM, ${p.steps} steps`,
    p.samples === 1 ? '1 sample' : `${p.samples} samples`,
    `seed ${p.seed}`,
    CONTACT_TEXT[p.contact_mode] ?? `contacts ${p.contact_mode}`,
  ];
  return parts.join(' · ');
}

export class JobsPanel {
  /**
   * `root` holds `#job-list`, `#jobs-more`, `#jobs-message`; `onView(job)`
   * is called when the user opens a finished job, `onFinished(job)` when a
   * followed job reaches a final state, `onUnauthorized()` when the server
   * asks for a token.
   */
  constructor(root, api, { onView = () => {}, onFinished = () => {}, onUnauthorized = () => {} } = {}) {
    this.api = api;
    this.onView = onView;
    this.onFinished = onFinished;
    this.onUnauthorized = onUnauthorized;
    this.list = root.querySelector('#job-list');
    this.more = root.querySelector('#jobs-more');
    this.note = root.querySelector('#jobs-message');
    this.jobs = new Map();
    this.rows = new Map();
    this.watchers = new Map();
    this.nextAfter = null;
    this.selected = null;
    this.more.addEventListener('click', () => this.loadMore());
  }

  /** Loads the first page again (after a token change, say). */
  async reload() {
    for (const controller of this.watchers.values()) controller.abort();
    this.watchers.clear();
    this.jobs.clear();
    this.rows.clear();
    replaceChildren(this.list);
    this.nextAfter = null;
    await this.loadPage(null);
  }

  async loadMore() {
    if (this.nextAfter) await this.loadPage(this.nextAfter);
  }

  async loadPage(after) {
    this.setNote('');
    try {
      const page = await this.api.listJobs({ limit: PAGE_SIZE, after });
      for (const job of page.items) this.put(job, { append: true });
      this.nextAfter = page.next_after ?? null;
      this.more.hidden = !this.nextAfter;
      if (this.jobs.size === 0) this.setNote('No jobs yet. Upload a capture to start one.');
    } catch (err) {
      this.fail(err);
    }
  }

  /** Adds a job just created (top of the list) and follows it. */
  add(job) {
    this.setNote('');
    this.put(job, { append: false });
  }

  /** The job with `id`, fetched if it is not on the list. */
  async find(id) {
    if (this.jobs.has(id)) return this.jobs.get(id);
    const job = await this.api.getJob(id);
    this.put(job, { append: false });
    return job;
  }

  put(job, { append }) {
    const known = this.rows.has(job.id);
    this.jobs.set(job.id, job);
    if (!known) {
      const row = this.buildRow(job);
      this.rows.set(job.id, row);
      if (append) this.list.append(row.el);
      else this.list.prepend(row.el);
    }
    this.update(job.id);
    if (!isTerminal(job.state)) this.watch(job.id);
  }

  watch(id) {
    if (this.watchers.has(id)) return;
    const controller = new AbortController();
    this.watchers.set(id, controller);
    this.api.watchJob(id, {
      signal: controller.signal,
      onJob: (job) => {
        const before = this.jobs.get(id);
        this.jobs.set(id, job);
        this.update(id);
        if (isTerminal(job.state) && before && !isTerminal(before.state)) this.onFinished(job);
      },
      onProgress: (progress) => {
        const job = this.jobs.get(id);
        if (!job) return;
        // Progress comes only while running; a job event carries states.
        this.jobs.set(id, { ...job, state: job.state === 'queued' ? 'running' : job.state, progress });
        this.update(id);
      },
    }).catch((err) => {
      if (controller.signal.aborted) return;
      this.fail(err);
    }).finally(() => {
      if (this.watchers.get(id) === controller) this.watchers.delete(id);
    });
  }

  buildRow(job) {
    const row = {};
    row.state = h('span', { class: 'badge' });
    row.bar = h('progress', { max: 100, value: 0 });
    row.text = h('span', { class: 'progress-text' });
    row.error = h('div', { class: 'job-error', role: 'alert', hidden: true });
    row.cancel = h('button', { type: 'button', class: 'secondary', onclick: () => this.cancel(job.id) }, 'Cancel');
    row.view = h('button', { type: 'button', onclick: () => this.view(job.id) }, 'View');
    row.params = h('div', { class: 'params' });
    row.el = h('li', { class: 'job', 'data-job-id': job.id },
      h('div', { class: 'job-head' },
        row.state,
        h('code', { class: 'job-id', title: `capture ${job.capture_id}` }, job.id),
        h('span', { class: 'created' }, formatClock(job.created_at)),
        h('span', { class: 'actions' }, row.cancel, row.view)),
      row.params,
      h('div', { class: 'job-progress' }, row.bar, row.text),
      row.error);
    return row;
  }

  update(id) {
    const job = this.jobs.get(id);
    const row = this.rows.get(id);
    if (!job || !row) return;
    row.el.dataset.state = job.state;
    row.state.textContent = STATE_LABELS[job.state] ?? job.state;
    row.state.className = `badge ${job.state}`;
    row.params.textContent = parametersText(job.parameters);
    const active = !isTerminal(job.state);
    row.bar.hidden = !active && job.state !== 'succeeded';
    row.bar.value = job.state === 'succeeded' ? 100 : Math.max(0, Math.min(100, job.progress?.percent ?? 0));
    if (job.state === 'queued') row.bar.removeAttribute('value');
    row.text.textContent = job.state === 'failed' ? '' : progressText(job);
    row.cancel.hidden = !active;
    row.cancel.disabled = Boolean(job.cancel_requested);
    row.view.hidden = job.state !== 'succeeded';
    row.el.classList.toggle('selected', this.selected === id);
    if (job.state === 'failed' && job.error) {
      const { headline, detail } = explainProblem(job.error);
      replaceChildren(row.error, h('strong', {}, headline), detail && h('p', {}, detail));
      row.error.hidden = false;
    } else if (active && job.error) {
      // A transient error while the job is retried.
      replaceChildren(row.error, h('span', {}, `Retrying: ${explainProblem(job.error).headline}`));
      row.error.hidden = false;
    } else {
      row.error.hidden = true;
    }
  }

  async cancel(id) {
    const row = this.rows.get(id);
    row.cancel.disabled = true;
    try {
      const job = await this.api.cancelJob(id);
      this.jobs.set(id, job);
      this.update(id);
    } catch (err) {
      if (err instanceof ApiError && err.code === 'job_finished') {
        this.jobs.set(id, await this.api.getJob(id));
        this.update(id);
        return;
      }
      row.cancel.disabled = false;
      this.fail(err);
    }
  }

  view(id) {
    const previous = this.selected;
    this.selected = id;
    if (previous) this.update(previous);
    this.update(id);
    this.onView(this.jobs.get(id));
  }

  fail(err) {
    if (err instanceof ApiError && err.status === 401) {
      this.onUnauthorized();
      return;
    }
    const { headline, detail } = explainProblem(err);
    this.setNote(detail ? `${headline} (${detail})` : headline, { error: true });
  }

  setNote(text, { error = false } = {}) {
    this.note.textContent = text;
    this.note.hidden = !text;
    this.note.classList.toggle('error', error);
  }
}
