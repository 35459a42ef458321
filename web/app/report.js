// The capture report as a user reads it before starting a job: what the
// server made of the pose log and the mesh. `summarizeCapture` is pure (the
// JSON of `POST /v1/captures`, report schema `report_version` 1 of
// capture-format); `renderCapture` draws it.

import { h } from './dom.js';
import { formatBytes, formatDuration } from './words.js';

const FORMAT_NAMES = {
  native: 'omomo JSON',
  'native-jsonl': 'omomo JSON Lines',
  'stray-scanner': 'Stray Scanner',
  record3d: 'Record3D',
  'polycam-raw': 'Polycam',
  nerfstudio: 'nerfstudio',
  nerfcapture: 'NeRFCapture',
  'arkit-data-logger': 'ARKit-Data-Logger',
  'ios-logger': 'ios_logger',
  '3d-scanner-app': '3D Scanner App',
};

/** A pose-log format name (kebab-case, as in the report) for people. */
export function formatName(name) {
  return FORMAT_NAMES[name] ?? name ?? 'unknown';
}

const OFFSET_SOURCES = {
  given: 'from the offset file',
  calibrated: 'calibrated from the capture',
  default_identity: 'none given (phone at the object’s origin)',
};

/**
 * `{facts, gaps, segments, warnings}` of a capture: `facts` is a list of
 * `[label, value]` rows; `gaps` and `segments` are lists of lines;
 * `warnings` gathers the report's and the mesh's warnings.
 */
export function summarizeCapture(capture) {
  const report = capture.report ?? {};
  const frames = report.frames ?? {};
  const facts = [
    ['Pose log', `${capture.pose_log?.name ?? report.source_file ?? ''} (${formatBytes(capture.pose_log?.bytes)})`],
    ['Format', `${formatName(report.format)}${report.pose_kind === 'object' ? ', object poses' : ''}`],
    ['Duration', `${formatDuration(report.duration_s)} recorded at ${round(report.rate_hz, 1)} Hz`],
    ['Frames', `${frames.read ?? '?'} read, ${frames.kept ?? '?'} kept → ${capture.frames} at ${report.fps ?? 30} fps (${formatDuration(capture.duration_s)})`],
  ];
  for (const drop of frames.dropped ?? []) {
    facts.push(['Dropped', `${drop.count} (${drop.reason}), first at row ${drop.first_row}`]);
  }
  if (report.mesh) {
    const m = report.mesh;
    const extent = (m.extent_m ?? []).map((x) => round(x, 2)).join(' × ');
    facts.push(['Mesh', `${m.source_name} (${m.format}), ${m.vertices} vertices, ${m.faces} triangles`]);
    const upSource = m.up_axis_source ? `, ${m.up_axis_source.replaceAll('_', ' ')}` : '';
    facts.push(['Mesh size', `${extent} m (unit ${m.unit}, ${m.unit_source}; ${m.up_axis} up${upSource})`]);
  }
  if (report.offset) {
    facts.push(['Rig offset', OFFSET_SOURCES[report.offset.source] ?? report.offset.source]);
  }
  if (report.gravity) {
    const g = report.gravity;
    const rest = g.rest_time_s != null ? ` at ${formatDuration(g.rest_time_s)}` : '';
    facts.push(['Up', `${g.method.replaceAll('_', ' ')}${rest}`]);
  }
  if (report.floor) {
    facts.push(['Floor', `${report.floor.method.replaceAll('_', ' ')}, at ${round(report.floor.height_m, 3)} m`]);
  }
  const gaps = (report.gaps ?? []).map(
    (g) => `${formatDuration(g.duration_s)} without poses after ${formatDuration(g.after_time_s)}`,
  );
  for (const [from, to] of report.tracking_loss ?? []) {
    gaps.push(`tracking lost from ${formatDuration(from)} to ${formatDuration(to)}`);
  }
  const segments = (report.segments ?? []).map(
    (s, i) => ({
      index: i,
      frames: s.frames,
      text: `Part ${i + 1}: from ${formatDuration(s.start_time_s)}, ${formatDuration(s.duration_s)}, ${s.frames} frames` +
        (s.bridged_gaps > 0 ? ` (${s.bridged_gaps} short gaps bridged)` : ''),
    }),
  );
  const warnings = [...(report.warnings ?? []), ...(report.mesh?.warnings ?? [])];
  return { facts, gaps, segments, warnings };
}

/** Index of the longest segment (the one a job animates by default). */
export function longestSegment(segments) {
  let best = 0;
  segments.forEach((s, i) => {
    if (s.frames > segments[best].frames) best = i;
  });
  return best;
}

function round(x, digits) {
  return Number.isFinite(x) ? Number(x.toFixed(digits)) : '?';
}

/** The capture report as elements. */
export function renderCapture(capture) {
  const summary = summarizeCapture(capture);
  return h('div', { class: 'report', 'data-testid': 'capture-report' },
    h('dl', {}, summary.facts.map(([label, value]) => [h('dt', {}, label), h('dd', {}, value)])),
    summary.gaps.length > 0 && h('div', { class: 'gaps' },
      h('h4', {}, `Gaps (${summary.gaps.length})`),
      h('ul', {}, summary.gaps.map((g) => h('li', {}, g)))),
    summary.segments.length > 1 && h('div', { class: 'segments' },
      h('h4', {}, `The track has ${summary.segments.length} parts`),
      h('ul', {}, summary.segments.map((s) => h('li', {}, s.text)))),
    summary.warnings.length > 0 && h('div', { class: 'warnings', role: 'status' },
      h('h4', {}, `Warnings (${summary.warnings.length})`),
      h('ul', {}, summary.warnings.map((w) => h('li', {}, w)))),
    summary.warnings.length === 0 && h('p', { class: 'ok' }, 'No warnings.'),
  );
}
