import assert from 'node:assert/strict';
import { test } from 'node:test';

import { SseParser, readEventStream } from '../../app/sse.js';

test('events split across chunks come out whole, with their type and data', () => {
  const parser = new SseParser();
  const stream = 'event: job\ndata: {"id":"job_1",\ndata: "state":"queued"}\n\n: keep-alive\n\nevent: progress\r\ndata: {"percent":12.5}\r\n\r\n';
  const events = [];
  // Feed one character at a time: every split point must work.
  for (const c of stream) events.push(...parser.push(c));
  assert.deepEqual(events, [
    { event: 'job', data: '{"id":"job_1",\n"state":"queued"}', id: '' },
    { event: 'progress', data: '{"percent":12.5}', id: '' },
  ]);
  assert.deepEqual(JSON.parse(events[0].data), { id: 'job_1', state: 'queued' });
});

test('a bare carriage return ends a line, and data without a type is a message', () => {
  const parser = new SseParser();
  const events = parser.push('id: 7\rdata:x\r\r');
  assert.deepEqual(events, [{ event: 'message', data: 'x', id: '7' }]);
});

test('an unfinished event at the end of the stream is dropped', async () => {
  const body = new Response('event: job\ndata: {"a":1}\n\nevent: job\ndata: {"a":2}\n');
  const seen = [];
  await readEventStream(body, (e) => seen.push(JSON.parse(e.data).a));
  assert.deepEqual(seen, [1]);
});

test('multi-byte characters split between chunks are decoded once', async () => {
  const bytes = new TextEncoder().encode('data: “ünïcødé”\n\n');
  const stream = new ReadableStream({
    start(controller) {
      for (const b of bytes) controller.enqueue(new Uint8Array([b]));
      controller.close();
    },
  });
  const seen = [];
  await readEventStream(new Response(stream), (e) => seen.push(e.data));
  assert.deepEqual(seen, ['“ünïcødé”']);
});
