import assert from 'node:assert/strict';
import { test } from 'node:test';

import { explainProblem, formatBytes, formatDuration, ordinal, progressText } from '../../app/words.js';

test('known codes get advice and keep the server detail', () => {
  const { headline, detail } = explainProblem({
    status: 422, code: 'unknown_format', detail: 'no parser recognised "notes.txt"',
  });
  assert.match(headline, /could not tell which app wrote this pose log/);
  assert.equal(detail, 'No parser recognised "notes.txt"');
});

test('job errors use code and message', () => {
  const { headline, detail } = explainProblem({ code: 'job_timeout', message: 'ran 3600 s' });
  assert.match(headline, /longer than this server allows/);
  assert.equal(detail, 'Ran 3600 s');
});

test('unknown codes fall back on the status, unreachable servers say so', () => {
  assert.match(explainProblem({ status: 503, code: 'new_code', detail: '' }).headline, /went wrong on the server/);
  assert.match(explainProblem({ status: 0, code: 'network', detail: 'Failed to fetch' }).headline, /cannot be reached/);
  assert.equal(explainProblem({ status: 400, code: 'other', detail: 'bad thing' }).detail, 'Bad thing');
});

test('ordinals', () => {
  assert.deepEqual([1, 2, 3, 4, 11, 12, 13, 21, 22, 103, 111].map(ordinal),
    ['1st', '2nd', '3rd', '4th', '11th', '12th', '13th', '21st', '22nd', '103rd', '111th']);
});

test('progress lines say where a job is', () => {
  const base = { stage: 'queued', window: 0, windows: 0, step: 0, steps: 0, percent: 0, queue_position: null };
  assert.equal(progressText({ state: 'queued', progress: { ...base, queue_position: 1 } }), 'Next in the queue');
  assert.equal(progressText({ state: 'queued', progress: { ...base, queue_position: 3 } }), '3rd in the queue');
  assert.equal(progressText({ state: 'queued', progress: base, cancel_requested: true }), 'Canceling…');
  assert.equal(
    progressText({ state: 'running', progress: { ...base, stage: 'body', window: 1, windows: 7, step: 12, steps: 50, percent: 61.7 } }),
    'Moving the body · window 2 of 7 · step 12 of 50 · 61%',
  );
  assert.equal(
    progressText({ state: 'running', progress: { ...base, stage: 'hands', window: 0, windows: 1, step: 3, steps: 10, percent: 15 } }),
    'Placing the hands · step 3 of 10 · 15%',
  );
  assert.equal(progressText({ state: 'running', progress: { ...base, stage: 'writing', percent: 99 } }), 'Writing the files · 99%');
  assert.match(progressText({ state: 'failed', error: { code: 'synthesis_failed', message: 'nan' } }), /could not animate/);
});

test('sizes and durations read naturally', () => {
  assert.equal(formatBytes(999), '999 B');
  assert.equal(formatBytes(1536), '1.5 KB');
  assert.equal(formatBytes(213334), '213 KB');
  assert.equal(formatBytes(12_500_000), '13 MB');
  assert.equal(formatDuration(4.25), '4.25 s');
  assert.equal(formatDuration(27.5), '27.5 s');
  assert.equal(formatDuration(83.4), '1 min 23.4 s');
});
