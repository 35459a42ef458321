// Server-sent events over fetch().
//
// EventSource cannot send an Authorization header, so the app reads
// `GET /v1/jobs/{id}/events` with fetch() and parses the stream here
// (the text/event-stream format of the HTML standard: `event:`, `data:`,
// `id:` fields, blank line ends an event, `:` starts a comment).

/** Incremental parser: push decoded text, get complete events back. */
export class SseParser {
  constructor() {
    this.buffer = '';
    this.afterCr = false;
    this.reset();
  }

  reset() {
    this.eventType = '';
    this.data = [];
    this.lastId = this.lastId ?? '';
  }

  /**
   * Feeds decoded text; returns the events completed by it, each
   * `{event, data, id}` (`event` defaults to `message`).
   */
  push(text) {
    const events = [];
    let start = 0;
    for (let i = 0; i < text.length; i++) {
      const c = text[i];
      if (c === '\n' && this.afterCr) {
        // The LF of a CRLF whose CR ended the line already.
        this.afterCr = false;
        start = i + 1;
        continue;
      }
      this.afterCr = false;
      if (c !== '\n' && c !== '\r') continue;
      const line = this.buffer + text.slice(start, i);
      this.buffer = '';
      start = i + 1;
      this.afterCr = c === '\r';
      const event = this.line(line);
      if (event) events.push(event);
    }
    this.buffer += text.slice(start);
    return events;
  }

  line(line) {
    if (line === '') {
      if (this.data.length === 0) {
        this.reset();
        return null;
      }
      const event = {
        event: this.eventType || 'message',
        data: this.data.join('\n'),
        id: this.lastId,
      };
      this.reset();
      return event;
    }
    if (line.startsWith(':')) return null;
    const colon = line.indexOf(':');
    const field = colon === -1 ? line : line.slice(0, colon);
    let value = colon === -1 ? '' : line.slice(colon + 1);
    if (value.startsWith(' ')) value = value.slice(1);
    if (field === 'event') this.eventType = value;
    else if (field === 'data') this.data.push(value);
    else if (field === 'id' && !value.includes('\0')) this.lastId = value;
    return null;
  }
}

/**
 * Reads an event-stream `response` to its end, calling `onEvent` for each
 * event. Resolves when the server closes the stream; rejects on a network
 * error or abort.
 */
export async function readEventStream(response, onEvent) {
  const reader = response.body.getReader();
  const decoder = new TextDecoder();
  const parser = new SseParser();
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    for (const event of parser.push(decoder.decode(value, { stream: true }))) {
      onEvent(event);
    }
  }
  for (const event of parser.push(decoder.decode())) onEvent(event);
}
