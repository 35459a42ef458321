// The viewer panel: loads a finished job's GLB (and, for the hand-contact
// markers, its motion JSON) into the Viewer, and wires the controls —
// play/pause, timeline with frame number, speed, contact markers, sample
// switch, camera reset — and the download buttons of every output.

import { h, replaceChildren } from './dom.js';
import { Viewer } from './viewer.js';
import { contactsOf, outputOf, samplesOf } from './outputs.js';
import { explainProblem, formatBytes } from './words.js';

const FORMAT_LABELS = { glb: 'GLB', json: 'JSON', bvh: 'BVH', npz: 'npz' };
const FORMAT_HINTS = {
  glb: 'Skinned body and object, animated (Blender, three.js, game engines)',
  json: 'omomo motion JSON: joints, rotations, contacts',
  bvh: 'BioVision motion capture (Blender, MotionBuilder)',
  npz: 'AMASS-style SMPL parameters (numpy)',
};

export class Player {
  /** `root` holds the panel's markup (see index.html); `api` is an Api. */
  constructor(root, api) {
    this.api = api;
    this.el = {
      title: root.querySelector('#viewer-title'),
      stage: root.querySelector('#viewer-stage'),
      message: root.querySelector('#viewer-message'),
      play: root.querySelector('#play'),
      timeline: root.querySelector('#timeline'),
      frameLabel: root.querySelector('#frame-label'),
      speed: root.querySelector('#speed'),
      contacts: root.querySelector('#contacts'),
      sample: root.querySelector('#sample'),
      reset: root.querySelector('#reset-camera'),
      downloads: root.querySelector('#downloads'),
      openFile: root.querySelector('#open-glb'),
    };
    this.job = null;
    this.sample = 0;
    this.loadSeq = 0;
    try {
      this.viewer = new Viewer(this.el.stage, { onTime: (frame) => this.showFrame(frame) });
    } catch (err) {
      this.viewer = null;
      this.message(`This browser cannot show the 3D view (WebGL is not available: ${err.message}). The downloads still work.`);
    }
    this.wire();
    this.setEnabled(false);
  }

  wire() {
    const { el } = this;
    el.play.addEventListener('click', () => this.togglePlay());
    el.timeline.addEventListener('input', () => this.viewer?.setFrame(Number(el.timeline.value)));
    el.speed.addEventListener('change', () => this.viewer?.setSpeed(Number(el.speed.value)));
    el.contacts.addEventListener('change', () => this.viewer?.setShowContacts(el.contacts.checked));
    el.sample.addEventListener('change', () => this.showSample(Number(el.sample.value)));
    el.reset.addEventListener('click', () => this.viewer?.resetCamera());
    el.openFile?.addEventListener('change', () => {
      const files = [...(el.openFile.files ?? [])];
      const glb = files.find((f) => f.name.toLowerCase().endsWith('.glb'));
      const json = files.find((f) => f.name.toLowerCase().endsWith('.json'));
      if (glb) this.openFiles(glb, json);
      else if (files.length > 0) this.message('Choose a .glb file (and, for contact markers, its motion .json).', { error: true });
      el.openFile.value = '';
    });
    el.stage.addEventListener('keydown', (e) => this.key(e));
    el.stage.tabIndex = 0;
  }

  key(e) {
    if (!this.viewer?.frameCount) return;
    if (e.key === ' ') {
      this.togglePlay();
    } else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
      this.viewer.pause();
      this.viewer.setFrame(this.viewer.frame + (e.key === 'ArrowLeft' ? -1 : 1));
      this.updatePlayButton();
    } else {
      return;
    }
    e.preventDefault();
  }

  togglePlay() {
    if (!this.viewer) return;
    if (this.viewer.playing) this.viewer.pause();
    else this.viewer.play();
    this.updatePlayButton();
  }

  updatePlayButton() {
    const playing = Boolean(this.viewer?.playing);
    this.el.play.textContent = playing ? 'Pause' : 'Play';
    this.el.play.setAttribute('aria-pressed', String(playing));
  }

  showFrame(frame) {
    const count = this.viewer?.frameCount ?? 0;
    this.el.timeline.value = String(frame);
    const seconds = frame / (this.viewer?.fps || 30);
    this.el.frameLabel.textContent = count > 0 ? `frame ${frame} / ${count - 1} · ${seconds.toFixed(2)} s` : '';
    if (this.viewer && !this.viewer.playing) this.updatePlayButton();
  }

  setEnabled(on) {
    for (const control of [this.el.play, this.el.timeline, this.el.speed, this.el.reset]) control.disabled = !on;
  }

  message(text, { error = false } = {}) {
    this.el.message.textContent = text;
    this.el.message.hidden = !text;
    this.el.message.classList.toggle('error', error);
  }

  /** Shows a succeeded job: its first sample in 3D, its files to download. */
  async showJob(job) {
    this.job = job;
    const samples = samplesOf(job);
    this.el.title.textContent = job.id;
    replaceChildren(this.el.sample, samples.map((s) => h('option', { value: s }, `${s + 1} of ${samples.length}`)));
    this.el.sample.disabled = samples.length < 2;
    this.el.sample.parentElement.hidden = false;
    await this.showSample(samples[0] ?? 0);
  }

  async showSample(sample) {
    const job = this.job;
    this.sample = sample;
    this.el.sample.value = String(sample);
    this.renderDownloads(job, sample);
    const glb = outputOf(job, 'glb', sample);
    const json = outputOf(job, 'json', sample);
    this.el.contacts.disabled = !json;
    this.el.contacts.parentElement.title = json ? '' : 'Contact markers need the JSON output of the job';
    if (!this.viewer) return;
    if (!glb) {
      this.viewer.unload();
      this.setEnabled(false);
      this.message('This job made no GLB file, which the 3D view needs. Its other files are below.');
      return;
    }
    const seq = ++this.loadSeq;
    this.viewer.pause();
    this.setEnabled(false);
    this.message(`Loading sample ${sample + 1} (${formatBytes(glb.bytes)})…`);
    try {
      const [glbBytes, motion] = await Promise.all([
        this.api.fetchOutput(glb.href),
        json ? this.api.fetchOutput(json.href).then((b) => JSON.parse(new TextDecoder().decode(b))) : null,
      ]);
      if (seq !== this.loadSeq) return;
      await this.display(glbBytes, contactsOf(motion));
    } catch (err) {
      if (seq !== this.loadSeq) return;
      const { headline, detail } = explainProblem(err);
      this.message(`Could not load the motion: ${headline}${detail ? ` (${detail})` : ''}`, { error: true });
    }
  }

  /**
   * Opens a GLB from the user's disk (e.g. one downloaded earlier), with
   * the hand contacts of its motion JSON when one is given.
   */
  async openFiles(glb, json) {
    if (!this.viewer) return;
    const seq = ++this.loadSeq;
    this.job = null;
    this.el.title.textContent = json ? `${glb.name} + ${json.name}` : glb.name;
    replaceChildren(this.el.sample);
    this.el.sample.disabled = true;
    this.el.sample.parentElement.hidden = true;
    this.el.contacts.disabled = !json;
    replaceChildren(this.el.downloads);
    try {
      const [bytes, motion] = await Promise.all([
        glb.arrayBuffer(),
        json ? json.text().then((text) => JSON.parse(text)) : null,
      ]);
      if (seq !== this.loadSeq) return;
      await this.display(bytes, contactsOf(motion));
    } catch (err) {
      this.message(`Could not open ${glb.name}: ${err.message}`, { error: true });
    }
  }

  async display(bytes, contacts) {
    const info = await this.viewer.load(bytes, { contacts });
    this.viewer.setShowContacts(this.el.contacts.checked);
    this.viewer.setSpeed(Number(this.el.speed.value));
    this.el.timeline.max = String(info.frames - 1);
    this.message('');
    this.setEnabled(true);
    this.showFrame(0);
    this.viewer.play();
    this.updatePlayButton();
  }

  renderDownloads(job, sample) {
    const links = (job?.outputs ?? []).filter((o) => o.sample === sample);
    replaceChildren(this.el.downloads, links.map((o) => {
      const name = `${job.id}-sample${sample}.${o.format}`;
      const link = h('a', {
        class: 'button download',
        href: o.href,
        download: name,
        title: FORMAT_HINTS[o.format] ?? '',
        'data-format': o.format,
        onclick: (e) => this.download(e, o.href, name),
      }, `${FORMAT_LABELS[o.format] ?? o.format} `, h('small', {}, formatBytes(o.bytes)));
      return link;
    }));
  }

  /**
   * Links work as they are without a token (--dev mode). With a token the
   * browser cannot add the header to a plain link, so the file is fetched
   * here and handed over as a blob.
   */
  async download(event, href, name) {
    if (!this.api.token) return;
    event.preventDefault();
    try {
      const bytes = await this.api.fetchOutput(href);
      const url = URL.createObjectURL(new Blob([bytes]));
      const a = h('a', { href: url, download: name });
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 60_000);
    } catch (err) {
      const { headline, detail } = explainProblem(err);
      this.message(`Download failed: ${headline}${detail ? ` (${detail})` : ''}`, { error: true });
    }
  }
}
