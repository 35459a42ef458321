import assert from 'node:assert/strict';
import { test } from 'node:test';

import { formatName, longestSegment, summarizeCapture } from '../../app/report.js';
import { captureOptions, jobRequest } from '../../app/upload.js';
import { contactsOf, outputOf, samplesOf } from '../../app/outputs.js';
import { parametersText } from '../../app/jobs.js';

/** A capture as `POST /v1/captures` answers it (report_version 1). */
const capture = {
  id: 'cap_01',
  created_at: '2025-01-01T00:00:00Z',
  pose_log: { name: 'ARKit_camera_pose_LARR_letters.txt', bytes: 213334 },
  mesh: { name: 'box.obj', bytes: 260 },
  offset: null,
  options: {},
  frames: 826,
  duration_s: 27.5,
  report: {
    report_version: 1,
    format: 'arkit-data-logger',
    pose_kind: 'camera',
    source_file: 'ARKit_camera_pose_LARR_letters.txt',
    frames: { read: 1653, kept: 1650, output: 826, dropped: [{ reason: 'duplicate timestamp', count: 3, first_row: 12 }] },
    duration_s: 27.53,
    rate_hz: 60.02,
    gaps: [{ after_time_s: 3.5, duration_s: 0.4 }],
    tracking_loss: [[10, 10.5]],
    segments: [
      { start_time_s: 0, duration_s: 10, source_frames: 600, frames: 300, bridged_gaps: 1 },
      { start_time_s: 10.5, duration_s: 17, source_frames: 1020, frames: 510, bridged_gaps: 0 },
    ],
    gravity: { method: 'object_at_rest', up_in_source_world: [0, 1, 0], rest_time_s: 0.5 },
    floor: { method: 'object_on_floor_at_first_frame', height_m: -1.2346 },
    offset: { applied: false, source: 'default_identity' },
    mesh: {
      source_name: 'box.obj', format: 'obj', vertices: 8, faces: 12, up_axis: 'y', up_axis_source: 'detected_at_rest', unit: 'm',
      unit_source: 'detected', extent_m: [0.4, 0.3, 0.5], warnings: ['mesh is not watertight'],
    },
    fps: 30,
    warnings: ['tracking lost for 0.5 s'],
  },
};

test('the summary names the format, frames, duration, gaps and every warning', () => {
  const s = summarizeCapture(capture);
  const facts = Object.fromEntries(s.facts);
  assert.equal(facts.Format, 'ARKit-Data-Logger');
  assert.equal(facts['Pose log'], 'ARKit_camera_pose_LARR_letters.txt (213 KB)');
  assert.equal(facts.Duration, '27.5 s recorded at 60 Hz');
  assert.equal(facts.Frames, '1653 read, 1650 kept → 826 at 30 fps (27.5 s)');
  assert.equal(facts.Dropped, '3 (duplicate timestamp), first at row 12');
  assert.equal(facts.Mesh, 'box.obj (obj), 8 vertices, 12 triangles');
  assert.equal(facts['Mesh size'], '0.4 × 0.3 × 0.5 m (unit m, detected; y up, detected at rest)');
  assert.equal(facts.Up, 'object at rest at 0.5 s');
  assert.equal(facts.Floor, 'object on floor at first frame, at -1.235 m');
  assert.deepEqual(s.gaps, ['0.4 s without poses after 3.5 s', 'tracking lost from 10 s to 10.5 s']);
  assert.deepEqual(s.warnings, ['tracking lost for 0.5 s', 'mesh is not watertight']);
  assert.equal(s.segments.length, 2);
  assert.equal(longestSegment(s.segments), 1);
  assert.match(s.segments[0].text, /1 short gaps bridged/);
});

test('format names for people, unknown names as they are', () => {
  assert.equal(formatName('stray-scanner'), 'Stray Scanner');
  assert.equal(formatName('3d-scanner-app'), '3D Scanner App');
  assert.equal(formatName('some-new-app'), 'some-new-app');
});

test('the job request carries the form values with the API’s field names', () => {
  assert.deepEqual(
    jobRequest('cap_01', { sampler: 'ddim', steps: '2', samples: '3', seed: ' 7 ', contact_mode: 'reference', formats: ['glb', 'json'], segment: '1' }),
    { capture_id: 'cap_01', sampler: 'ddim', steps: 2, samples: 3, seed: 7, contact_mode: 'reference', formats: ['glb', 'json'], segment: 1 },
  );
  // DDPM ignores steps; an empty seed lets the server pick one.
  assert.deepEqual(
    jobRequest('cap_01', { sampler: 'ddpm', steps: '50', samples: '1', seed: '', contact_mode: 'off', formats: ['npz'] }),
    { capture_id: 'cap_01', sampler: 'ddpm', samples: 1, contact_mode: 'off', formats: ['npz'] },
  );
  // An unknown mode falls back on the default.
  assert.equal(jobRequest('c', { sampler: 'ddim', steps: '5', samples: '1', contact_mode: 'lock', formats: [] }).contact_mode, 'hysteresis');
});

test('capture options leave out what is detected', () => {
  assert.deepEqual(captureOptions({ format: '', mesh_unit: '', mesh_up_axis: '' }), {});
  assert.deepEqual(captureOptions({ format: 'stray-scanner', mesh_unit: 'cm', mesh_up_axis: 'z', camera_axes: 'gl' }),
    { format: 'stray-scanner', mesh_unit: 'cm', mesh_up_axis: 'z', camera_axes: 'gl' });
});

test('samples, outputs and contacts of a finished job', () => {
  const link = (format, sample) => ({ format, sample, href: `/v1/jobs/job_1/outputs/${format}?sample=${sample}`, bytes: 10, etag: '"x"' });
  const job = { id: 'job_1', outputs: [link('glb', 1), link('json', 1), link('glb', 0), link('bvh', 0)] };
  assert.deepEqual(samplesOf(job), [0, 1]);
  assert.equal(outputOf(job, 'glb', 1).href, '/v1/jobs/job_1/outputs/glb?sample=1');
  assert.equal(outputOf(job, 'json', 0), null);
  assert.deepEqual(contactsOf({ channels: { contact_left: [0, 1], contact_right: [1, 0] } }), { left: [0, 1], right: [1, 0] });
  assert.equal(contactsOf({ channels: {} }), null);
});

test('job parameters in one line', () => {
  assert.equal(
    parametersText({ sampler: 'ddim', steps: 50, samples: 2, seed: 7, contact_mode: 'hysteresis', formats: [] }),
    'DDIM, 50 steps · 2 samples · seed 7 · hands attach and release',
  );
});
