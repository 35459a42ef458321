// Which upload slot a dropped file belongs in: the pose log (a file or a
// zipped export), the object mesh, or the rig offset. Pure, for tests.

const MESH_EXTENSIONS = ['obj', 'ply', 'glb'];

/** The lower-case extension of `name` without the dot ("" if none). */
export function extensionOf(name) {
  const base = name.split(/[\\/]/).pop() ?? '';
  const dot = base.lastIndexOf('.');
  return dot > 0 ? base.slice(dot + 1).toLowerCase() : '';
}

/**
 * `mesh` for OBJ/PLY/GLB, `offset` for a JSON file whose name says offset
 * or rig, `pose_log` for everything else (every pose-log format, a zip of
 * an export folder, nerfstudio's transforms.json).
 */
export function classifyFile(name) {
  const ext = extensionOf(name);
  if (MESH_EXTENSIONS.includes(ext)) return 'mesh';
  const base = (name.split(/[\\/]/).pop() ?? '').toLowerCase();
  if (ext === 'json' && /(offset|rig)/.test(base)) return 'offset';
  return 'pose_log';
}

/**
 * Assigns dropped `files` (objects with a `name`) to slots. Returns
 * `{slots, ignored}`: `slots` maps slot name to file, starting from
 * `current`; a later file replaces an earlier one of the same slot, and
 * `ignored` lists the files that lost their slot to a later one in the
 * same drop.
 */
export function assignFiles(files, current = {}) {
  const slots = { ...current };
  const taken = new Map();
  const ignored = [];
  for (const file of files) {
    const slot = classifyFile(file.name);
    if (taken.has(slot)) ignored.push(taken.get(slot));
    taken.set(slot, file);
    slots[slot] = file;
  }
  return { slots, ignored };
}
