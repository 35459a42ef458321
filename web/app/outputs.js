// A job's output files: which samples and formats it made, and the
// hand-contact labels inside a motion JSON. Pure, for tests.

/** Samples of a job (sorted indices) from its `outputs`. */
export function samplesOf(job) {
  return [...new Set((job.outputs ?? []).map((o) => o.sample))].sort((a, b) => a - b);
}

/** The output link of `format` for `sample`, if the job made one. */
export function outputOf(job, format, sample) {
  return (job.outputs ?? []).find((o) => o.format === format && o.sample === sample) ?? null;
}

/** `{left, right}` per-frame 0/1 hand contacts from a motion JSON document. */
export function contactsOf(motion) {
  const channels = motion?.channels;
  if (!channels?.contact_left || !channels?.contact_right) return null;
  return { left: channels.contact_left, right: channels.contact_right };
}
