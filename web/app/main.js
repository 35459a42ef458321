// The omomo web app: wires the token box, the upload panel, the jobs panel
// and the viewer together. `#job=<id>` in the address opens that job.

import { Api } from './api.js';
import { JobsPanel } from './jobs.js';
import { Player } from './player.js';
import { UploadPanel } from './upload.js';

const api = new Api();

const auth = {
  box: document.querySelector('#auth'),
  form: document.querySelector('#auth-form'),
  input: document.querySelector('#token'),
  note: document.querySelector('#auth-note'),
  toggle: document.querySelector('#auth-toggle'),
  forget: document.querySelector('#forget-token'),
};

function showAuth(reason = '') {
  auth.box.hidden = false;
  auth.note.textContent = reason;
  auth.input.focus();
}

function updateAuthToggle() {
  auth.toggle.textContent = api.token ? 'API token: saved' : 'API token: none';
  auth.forget.hidden = !api.token;
}

let askedForToken = false;
function onUnauthorized() {
  if (askedForToken && !auth.box.hidden) return;
  askedForToken = true;
  showAuth(api.token
    ? 'The server did not accept the saved token. Enter a valid one.'
    : 'This server needs an API token. Enter the token you were given (an admin creates one with `omomo token create`).');
}

const player = new Player(document.querySelector('#viewer-panel'), api);

function openJob(job) {
  history.replaceState(null, '', `#job=${encodeURIComponent(job.id)}`);
  document.querySelector('#viewer-panel').scrollIntoView({ behavior: 'smooth', block: 'start' });
  player.showJob(job);
}

// The job started from this page last; it opens by itself when done.
let latestStarted = null;

const jobs = new JobsPanel(document.querySelector('#jobs-panel'), api, {
  onView: openJob,
  onFinished: (job) => {
    if (job.id === latestStarted && job.state === 'succeeded') jobs.view(job.id);
  },
  onUnauthorized,
});

new UploadPanel(document, api, {
  onJob: (job) => {
    latestStarted = job.id;
    jobs.add(job);
  },
  onUnauthorized,
});

auth.toggle.addEventListener('click', () => {
  if (auth.box.hidden) showAuth('');
  else auth.box.hidden = true;
});
auth.form.addEventListener('submit', async (e) => {
  e.preventDefault();
  api.setToken(auth.input.value);
  auth.input.value = '';
  auth.box.hidden = true;
  askedForToken = false;
  updateAuthToggle();
  await jobs.reload();
});
auth.forget.addEventListener('click', async () => {
  api.setToken('');
  updateAuthToggle();
  await jobs.reload();
});

async function openFromAddress() {
  const match = /^#job=(.+)$/.exec(location.hash);
  if (!match) return;
  try {
    const job = await jobs.find(decodeURIComponent(match[1]));
    if (job.state === 'succeeded') jobs.view(job.id);
  } catch {
    // A stale link: the jobs list shows what exists.
  }
}

updateAuthToggle();
await jobs.reload();
await openFromAddress();
document.body.dataset.ready = 'true';
