// The upload panel: drop (or choose) the pose log, the mesh and an
// optional rig offset, upload them, show the capture report, then start a
// job with the chosen options.

import { ApiError } from './api.js';
import { h, replaceChildren } from './dom.js';
import { assignFiles } from './files.js';
import { longestSegment, renderCapture, summarizeCapture } from './report.js';
import { explainProblem, formatBytes } from './words.js';

const SLOTS = ['pose_log', 'mesh', 'offset'];

/** The API's `contact_mode` values; the first is the default. */
const CONTACT_MODES = ['hysteresis', 'reference', 'off'];

/**
 * The job request from the form's values: `values` maps field names to
 * strings (checkbox groups to arrays), as read from the form.
 */
export function jobRequest(captureId, values) {
  const request = {
    capture_id: captureId,
    sampler: values.sampler === 'ddpm' ? 'ddpm' : 'ddim',
    samples: Number.parseInt(values.samples, 10),
    contact_mode: CONTACT_MODES.includes(values.contact_mode) ? values.contact_mode : 'hysteresis',
    formats: values.formats,
  };
  if (request.sampler === 'ddim') request.steps = Number.parseInt(values.steps, 10);
  const seed = String(values.seed ?? '').trim();
  if (seed !== '') request.seed = Number(seed);
  if (values.segment !== undefined && values.segment !== '') request.segment = Number.parseInt(values.segment, 10);
  return request;
}

/** The capture `options` part from the advanced fields ("" = detect). */
export function captureOptions(values) {
  const options = {};
  if (values.format) options.format = values.format;
  if (values.mesh_unit) options.mesh_unit = values.mesh_unit;
  if (values.mesh_up_axis) options.mesh_up_axis = values.mesh_up_axis;
  if (values.camera_axes) options.camera_axes = values.camera_axes;
  return options;
}

export class UploadPanel {
  /**
   * `root` is the page (the panels' markup is in index.html);
   * `onJob(job)` gets each job started here; `onUnauthorized()` is called
   * when the server asks for a token.
   */
  constructor(root, api, { onJob = () => {}, onUnauthorized = () => {} } = {}) {
    this.api = api;
    this.onJob = onJob;
    this.onUnauthorized = onUnauthorized;
    this.files = {};
    this.capture = null;
    const $ = (sel) => root.querySelector(sel);
    this.el = {
      dropzone: $('#dropzone'),
      uploadForm: $('#upload-form'),
      upload: $('#upload'),
      progress: $('#upload-progress'),
      error: $('#upload-error'),
      report: $('#capture-report'),
      jobPanel: $('#job-panel'),
      jobForm: $('#job-form'),
      start: $('#start-job'),
      jobError: $('#job-error'),
      segmentField: $('#segment-field'),
      segment: $('#segment'),
      sampler: $('#sampler'),
      steps: $('#steps'),
    };
    this.wire(root);
    this.refresh();
  }

  wire(root) {
    const { el } = this;
    for (const slot of SLOTS) {
      const input = root.querySelector(`input[type=file][name=${slot}]`);
      input.addEventListener('change', () => {
        if (input.files?.[0]) this.setFile(slot, input.files[0]);
        input.value = '';
      });
      root.querySelector(`.slot[data-slot=${slot}] .clear`).addEventListener('click', () => this.setFile(slot, null));
    }
    const zone = el.dropzone;
    zone.addEventListener('dragover', (e) => {
      e.preventDefault();
      zone.classList.add('over');
    });
    zone.addEventListener('dragleave', () => zone.classList.remove('over'));
    zone.addEventListener('drop', (e) => {
      e.preventDefault();
      zone.classList.remove('over');
      const dropped = [...(e.dataTransfer?.files ?? [])];
      // Dropped on one slot: that slot, whatever the file looks like.
      const slot = e.target.closest?.('.slot')?.dataset.slot;
      if (slot && dropped.length === 1) this.setFile(slot, dropped[0]);
      else this.dropFiles(dropped);
    });
    el.uploadForm.addEventListener('submit', (e) => {
      e.preventDefault();
      this.upload();
    });
    el.jobForm.addEventListener('submit', (e) => {
      e.preventDefault();
      this.startJob();
    });
    el.sampler.addEventListener('change', () => this.refresh());
  }

  dropFiles(files) {
    const { slots, ignored } = assignFiles(files, this.files);
    this.files = slots;
    this.capture = null;
    this.refresh();
    if (ignored.length > 0) {
      this.showError(this.el.error, {
        headline: 'Some files were left out: drop one pose log, one mesh and at most one offset file.',
        detail: `Left out: ${ignored.map((f) => f.name).join(', ')}`,
      });
    }
  }

  setFile(slot, file) {
    if (file) this.files[slot] = file;
    else delete this.files[slot];
    this.capture = null;
    this.refresh();
  }

  /** Redraws the slots, buttons and the job form for the current state. */
  refresh() {
    const { el } = this;
    for (const slot of SLOTS) {
      const file = this.files[slot];
      const box = el.dropzone.querySelector(`.slot[data-slot=${slot}]`);
      box.classList.toggle('filled', Boolean(file));
      box.querySelector('.slot-file').textContent = file ? `${file.name} (${formatBytes(file.size)})` : (slot === 'offset' ? 'optional' : 'none yet');
      box.querySelector('.clear').hidden = !file;
    }
    el.upload.disabled = !(this.files.pose_log && this.files.mesh);
    el.error.hidden = true;
    if (!this.capture) replaceChildren(el.report);
    el.jobPanel.hidden = !this.capture;
    el.steps.disabled = el.sampler.value === 'ddpm';
    el.steps.title = el.steps.disabled ? 'DDPM always runs the model’s full schedule' : '';
  }

  async upload() {
    const { el } = this;
    el.upload.disabled = true;
    el.progress.hidden = false;
    el.progress.removeAttribute('value');
    el.error.hidden = true;
    try {
      const values = Object.fromEntries(new FormData(el.uploadForm));
      const capture = await this.api.uploadCapture(this.files, captureOptions(values), (sent, total) => {
        el.progress.max = total;
        el.progress.value = sent;
      });
      this.capture = capture;
      this.refresh();
      this.showCapture(capture);
    } catch (err) {
      this.handleError(el.error, err);
    } finally {
      el.progress.hidden = true;
      el.upload.disabled = !(this.files.pose_log && this.files.mesh);
    }
  }

  showCapture(capture) {
    const { el } = this;
    replaceChildren(el.report, h('h3', {}, 'What omomo read'), renderCapture(capture));
    const { segments } = summarizeCapture(capture);
    el.segmentField.hidden = segments.length < 2;
    replaceChildren(el.segment, segments.map((s) => h('option', { value: s.index }, s.text)));
    if (segments.length > 0) el.segment.value = String(longestSegment(segments));
    el.jobPanel.hidden = false;
    el.jobError.hidden = true;
  }

  async startJob() {
    const { el } = this;
    if (!this.capture) return;
    const data = new FormData(el.jobForm);
    const values = Object.fromEntries(data);
    values.formats = data.getAll('formats');
    if (el.segmentField.hidden) delete values.segment;
    el.start.disabled = true;
    el.jobError.hidden = true;
    try {
      const job = await this.api.createJob(jobRequest(this.capture.id, values));
      this.onJob(job);
    } catch (err) {
      this.handleError(el.jobError, err);
    } finally {
      el.start.disabled = false;
    }
  }

  handleError(box, err) {
    if (err instanceof ApiError && err.status === 401) this.onUnauthorized();
    this.showError(box, explainProblem(err));
  }

  showError(box, { headline, detail }) {
    replaceChildren(box, h('strong', {}, headline), detail && h('p', {}, detail));
    box.hidden = false;
  }
}
