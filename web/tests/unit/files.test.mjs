import assert from 'node:assert/strict';
import { test } from 'node:test';

import { assignFiles, classifyFile, extensionOf } from '../../app/files.js';

test('meshes, offsets and pose logs are told apart by name', () => {
  const cases = {
    'chair.obj': 'mesh',
    'Chair.PLY': 'mesh',
    'scan.glb': 'mesh',
    'rig_offset.json': 'offset',
    'phone-rig.json': 'offset',
    'transforms.json': 'pose_log',
    'capture.json': 'pose_log',
    'export.zip': 'pose_log',
    'ARKit_camera_pose_LARR_letters.txt': 'pose_log',
    'odometry.csv': 'pose_log',
    'data.r3d': 'pose_log',
    'folder/ARposes.txt': 'pose_log',
  };
  for (const [name, slot] of Object.entries(cases)) assert.equal(classifyFile(name), slot, name);
});

test('extensions', () => {
  assert.equal(extensionOf('a/b/c.TXT'), 'txt');
  assert.equal(extensionOf('.hidden'), '');
  assert.equal(extensionOf('noext'), '');
});

test('a drop fills slots, keeps earlier ones and reports what it replaced in the same drop', () => {
  const existing = { offset: { name: 'offset.json' } };
  const { slots, ignored } = assignFiles(
    [{ name: 'a.txt' }, { name: 'box.obj' }, { name: 'b.csv' }],
    existing,
  );
  assert.equal(slots.pose_log.name, 'b.csv');
  assert.equal(slots.mesh.name, 'box.obj');
  assert.equal(slots.offset.name, 'offset.json');
  assert.deepEqual(ignored.map((f) => f.name), ['a.txt']);
  assert.equal(existing.pose_log, undefined, 'the current slots are not changed in place');
});
