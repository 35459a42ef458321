// Words for people: what an error code means and what to do about it, job
// states and stages, sizes and durations. Pure functions, no DOM, so that
// `node --test` checks them.

/**
 * What to tell a user for each stable `code` of the API's problem+json
 * errors and of a failed job's `error`. The server's own `detail` (which
 * names the file, line or limit) is shown under it.
 */
const CODE_ADVICE = {
  // Authentication.
  unauthorized: 'This server needs an API token. Enter the token you were given (an admin creates one with `omomo token create`).',
  // Uploads.
  missing_part: 'Add both a pose log and a mesh before uploading.',
  duplicate_part: 'The same kind of file was sent twice; remove one of them.',
  unknown_part: 'The upload contained a part the server does not know.',
  malformed_multipart: 'The upload was cut off or garbled on the way; try again.',
  malformed_json: 'A JSON file or the upload options could not be read as JSON.',
  upload_too_large: 'The pose log is larger than this server accepts.',
  mesh_too_large: 'The mesh file is larger than this server accepts; decimate it first (a few hundred thousand triangles are plenty).',
  part_too_large: 'The offset file is larger than this server accepts.',
  body_too_large: 'The request is larger than this server accepts.',
  unsupported_media_type: 'The server expected a different kind of request.',
  unknown_format: 'omomo could not tell which app wrote this pose log. Supported: the omomo JSON, Stray Scanner, Record3D, Polycam, nerfstudio/NeRFCapture, ARKit-Data-Logger, ios_logger and 3D Scanner App exports (a file or the zipped export folder).',
  ambiguous_format: 'The pose log looks like more than one format; choose the format under “Capture options”.',
  invalid_pose_log: 'The pose log could not be read.',
  invalid_input: 'The uploaded files could not be read.',
  invalid_capture: 'The capture cannot be animated as it is.',
  invalid_options: 'One of the capture options is not valid.',
  invalid_offset: 'The rig offset file could not be read.',
  invalid_mesh: 'The mesh could not be read.',
  unknown_mesh_format: 'The mesh must be an OBJ, PLY or GLB file.',
  mesh_too_many_vertices: 'The mesh has more vertices than this server accepts; decimate it first.',
  no_usable_frames: 'No frame of the pose log had usable tracking.',
  no_gravity: 'omomo could not find which way is up in this capture; set “Up direction” under “Capture options”.',
  no_floor: 'omomo could not find the floor in this capture; set “Floor height” under “Capture options”.',
  capture_too_long: 'The capture is longer than this server accepts; trim it.',
  zip_invalid: 'The zip file is damaged or not a zip file.',
  zip_truncated: 'The zip file is incomplete; upload it again.',
  zip_bomb: 'The zip file expands to far more than it holds; it was refused for safety.',
  zip_too_large: 'The zip file holds more data than this server accepts.',
  zip_too_many_entries: 'The zip file holds too many files; zip only the export folder.',
  zip_entry_too_large: 'A file inside the zip is larger than this server accepts.',
  zip_unsafe_path: 'The zip file contains a path outside its folder; it was refused for safety.',
  zip_symlink: 'The zip file contains a symbolic link; it was refused for safety.',
  zip_unsupported_entry: 'The zip file uses a compression method omomo cannot read; zip it again with ordinary (deflate) compression.',
  // Captures and jobs.
  capture_not_found: 'That capture no longer exists; upload it again.',
  capture_in_use: 'The capture is still used by a queued or running job.',
  capture_deleted: 'The capture was deleted before the job ran.',
  capture_unreadable: 'The stored capture could not be read again.',
  job_not_found: 'That job no longer exists.',
  job_finished: 'The job had already finished.',
  job_not_succeeded: 'The job has no files to download yet.',
  output_not_found: 'That file is not among the job’s outputs.',
  format_not_found: 'That file format is not among the job’s outputs.',
  unknown_output_format: 'Files can be JSON, GLB, BVH or npz.',
  invalid_steps: 'The number of sampler steps is out of range.',
  invalid_samples: 'The number of samples is out of range.',
  invalid_seed: 'The seed must be a whole number up to 9007199254740991.',
  no_formats: 'Choose at least one file format.',
  unknown_model: 'The server has no model of that name.',
  model_unavailable: 'The model cannot be loaded on the server right now; ask its admin.',
  queue_full: 'You already have as many jobs waiting as this server allows; wait for some to finish or cancel one.',
  idempotency_key_reused: 'This request repeats an earlier one with different settings.',
  // Job failures.
  job_timeout: 'The job ran longer than this server allows; try a shorter capture, fewer samples or fewer sampler steps.',
  worker_lost: 'The server stopped while running the job, too many times; start it again.',
  synthesis_failed: 'The model could not animate this capture.',
  storage_unavailable: 'The server could not read or write its files; try again later.',
  internal_error: 'Something went wrong on the server; try again, and tell its admin if it keeps happening.',
  request_timeout: 'The server took too long to answer; try again.',
  range_not_satisfiable: 'The download was asked for a part of the file that does not exist.',
};

/**
 * `{headline, detail}` for an API problem or a job error. `problem` has
 * `code`, `status` and `detail` (from problem+json) or `code` and
 * `message` (a job's `error`); a network failure has `status` 0.
 */
export function explainProblem(problem) {
  const code = problem?.code ?? '';
  const detail = problem?.detail ?? problem?.message ?? '';
  if (problem?.status === 0) {
    return {
      headline: 'The omomo server cannot be reached. Is it running?',
      detail,
    };
  }
  let headline = CODE_ADVICE[code];
  if (!headline) {
    const status = problem?.status ?? 0;
    if (status >= 500) headline = CODE_ADVICE.internal_error;
    else if (status === 429) headline = CODE_ADVICE.queue_full;
    else if (status === 404) headline = 'That was not found on the server.';
    else headline = detail ? 'The server refused the request.' : 'Something went wrong.';
  }
  // Server errors hide their cause; repeating "internal error" adds nothing.
  const sameAsHeadline = !detail || detail === headline;
  return { headline, detail: sameAsHeadline ? '' : capitalise(detail) };
}

function capitalise(text) {
  return text.charAt(0).toUpperCase() + text.slice(1);
}

/** A job state as a short label. */
export const STATE_LABELS = {
  queued: 'Queued',
  running: 'Running',
  succeeded: 'Done',
  failed: 'Failed',
  canceled: 'Canceled',
};

const STAGE_LABELS = {
  queued: 'Waiting in the queue',
  loading: 'Loading the capture and the model',
  hands: 'Placing the hands',
  body: 'Moving the body',
  writing: 'Writing the files',
  retrying: 'Retrying after an error',
  done: 'Finished',
};

/** 1 → "1st", 2 → "2nd", 11 → "11th", 23 → "23rd". */
export function ordinal(n) {
  const tens = n % 100;
  if (tens >= 11 && tens <= 13) return `${n}th`;
  const suffix = { 1: 'st', 2: 'nd', 3: 'rd' }[n % 10] ?? 'th';
  return `${n}${suffix}`;
}

/** One line saying where a job is, from its `state` and `progress`. */
export function progressText(job) {
  const p = job.progress ?? {};
  switch (job.state) {
    case 'queued': {
      if (job.cancel_requested) return 'Canceling…';
      if (p.queue_position === 1) return 'Next in the queue';
      if (p.queue_position > 1) return `${ordinal(p.queue_position)} in the queue`;
      return STAGE_LABELS.queued;
    }
    case 'running': {
      if (job.cancel_requested) return 'Stopping…';
      const parts = [STAGE_LABELS[p.stage] ?? capitalise(p.stage ?? 'running')];
      if ((p.stage === 'hands' || p.stage === 'body') && p.windows > 0) {
        if (p.windows > 1) parts.push(`window ${p.window + 1} of ${p.windows}`);
        if (p.steps > 0) parts.push(`step ${Math.min(p.step, p.steps)} of ${p.steps}`);
      }
      parts.push(`${Math.floor(p.percent ?? 0)}%`);
      return parts.join(' · ');
    }
    case 'succeeded':
      return 'Finished';
    case 'failed':
      return explainProblem(job.error).headline;
    case 'canceled':
      return 'Canceled';
    default:
      return job.state ?? '';
  }
}

/** 1536 → "1.5 KB". */
export function formatBytes(bytes) {
  if (!Number.isFinite(bytes)) return '';
  if (bytes < 1000) return `${bytes} B`;
  const units = ['KB', 'MB', 'GB', 'TB'];
  let value = bytes;
  let unit = -1;
  do {
    value /= 1000;
    unit++;
  } while (value >= 1000 && unit < units.length - 1);
  return `${value < 10 ? value.toFixed(1) : Math.round(value)} ${units[unit]}`;
}

/** 83.4 → "1 min 23.4 s"; 4.25 → "4.25 s". */
export function formatDuration(seconds) {
  if (!Number.isFinite(seconds)) return '';
  if (seconds < 60) return `${Number(seconds.toFixed(seconds < 10 ? 2 : 1))} s`;
  const minutes = Math.floor(seconds / 60);
  const rest = seconds - minutes * 60;
  return `${minutes} min ${Number(rest.toFixed(1))} s`;
}

/** An RFC 3339 time as the browser's local time, e.g. "14:03:12". */
export function formatClock(rfc3339, locale) {
  const date = new Date(rfc3339);
  if (Number.isNaN(date.getTime())) return '';
  return date.toLocaleTimeString(locale, { hour: '2-digit', minute: '2-digit', second: '2-digit' });
}
