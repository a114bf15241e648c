// JSON-RPC 2.0 over one websocket plus the binary frame codec of proto/README.md.
//
// The codec functions (encodeBinaryFrame, parseBinaryFrame, parseTextMessage,
// encodeRequest) are pure: no socket, so tests can feed them the proto/vectors
// directly. RpcClient is the thin I/O layer on top.

const MAX_HEADER_BYTES = 64 * 1024; // as the server (net/framing.py): headers are a few hundred bytes
const FRAME_FORMATS = new Set(['jpeg', 'png', 'exr', 'raw']); // render.json#/$defs/format

export const PARSE_ERROR = -32700;
export const INVALID_REQUEST = -32600;

/**
 * A message that breaks the protocol. `code` is the JSON-RPC code the server would answer
 * it with (-32700: not JSON / bad framing; -32600: not a valid envelope), `path` the
 * RFC 6901 pointer of the offending member ('' for the whole message, null for syntax).
 */
export class ProtocolError extends Error {
  constructor(message, path = '', code = INVALID_REQUEST) {
    super(message);
    this.name = 'ProtocolError';
    this.path = path;
    this.code = code;
  }
}

const parseError = (message) => new ProtocolError(message, null, PARSE_ERROR);

/** JSON.parse that refuses what the protocol calls a parse error: numbers overflowing to ±Infinity. */
function parseJSON(text, what) {
  let value;
  try {
    value = JSON.parse(text);
  } catch (e) {
    throw parseError(`${what} is not JSON: ${e.message}`);
  }
  const finite = (v) => {
    if (typeof v === 'number') return Number.isFinite(v);
    if (v !== null && typeof v === 'object') return Object.values(v).every(finite);
    return true;
  };
  if (!finite(value)) throw parseError(`${what} holds a number too large for a double`);
  return value;
}

/** A JSON-RPC error response, or a local failure of a call (timeout, connection lost). */
export class RpcError extends Error {
  constructor(error, method = '') {
    const path = error && error.data && error.data.path;
    super(`${method ? method + ': ' : ''}${error.message}${path ? ` (at ${path})` : ''}`);
    this.name = 'RpcError';
    this.code = error.code;
    this.data = error.data;
    this.method = method;
    this.rpcMessage = error.message;
  }
}

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);
const isInt = (v) => typeof v === 'number' && Number.isInteger(v);

/**
 * Build a binary message: 4-byte big-endian header length, UTF-8 JSON header, payload.
 * @param {object} header
 * @param {Uint8Array|ArrayBuffer} [payload]
 * @returns {Uint8Array}
 */
export function encodeBinaryFrame(header, payload = new Uint8Array(0)) {
  if (!isObject(header)) throw new ProtocolError('binary header must be a JSON object');
  const body = payload instanceof Uint8Array ? payload : new Uint8Array(payload);
  const head = new TextEncoder().encode(JSON.stringify(header));
  const out = new Uint8Array(4 + head.length + body.length);
  new DataView(out.buffer).setUint32(0, head.length, false);
  out.set(head, 4);
  out.set(body, 4 + head.length);
  return out;
}

/**
 * Split a binary message into its JSON header and payload, checking the framing.
 * Frame headers (type "frame") are also checked for the fields a viewer relies on.
 * @param {ArrayBuffer|Uint8Array} data
 * @returns {{header: object, payload: Uint8Array}}
 * @throws {ProtocolError}
 */
export function parseBinaryFrame(data) {
  const bytes = data instanceof Uint8Array ? data : new Uint8Array(data);
  if (bytes.length < 4) throw parseError(`binary message of ${bytes.length} bytes is shorter than its 4-byte length prefix`);
  const n = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength).getUint32(0, false);
  if (n > MAX_HEADER_BYTES) throw parseError(`binary header length ${n} exceeds ${MAX_HEADER_BYTES}`);
  if (4 + n > bytes.length) throw parseError(`binary header length ${n} runs past the end of the ${bytes.length}-byte message`);
  let text;
  try {
    text = new TextDecoder('utf-8', { fatal: true }).decode(bytes.subarray(4, 4 + n));
  } catch (e) {
    throw parseError('binary header is not valid UTF-8');
  }
  const header = parseJSON(text, 'binary header');
  if (!isObject(header)) throw parseError('binary header must be a JSON object');
  if (header.type === 'frame') checkFrameHeader(header);
  else if (header.type === 'upload') checkUploadHeader(header);
  else throw new ProtocolError(`binary header "type" must be "frame" or "upload", got ${JSON.stringify(header.type)}`, '/type');
  return { header, payload: bytes.subarray(4 + n) };
}

const OBJECT_ID = /^[A-Za-z0-9_.:-]{1,64}$/;
const isObjectId = (v) => typeof v === 'string' && OBJECT_ID.test(v);
const isRequestId = (v) => (typeof v === 'string' && v.length <= 128) || isInt(v);
const isNumber = (v) => typeof v === 'number' && Number.isFinite(v);

/** Frame header fields (proto/schemas/binary.json#/$defs/frame). */
function checkFrameHeader(h) {
  const has = (k) => h[k] !== undefined;
  if (has('request') === has('subscription')) throw new ProtocolError('frame header must name exactly one of "request" and "subscription"');
  if (has('request') && !isRequestId(h.request)) throw new ProtocolError('frame "request" must be a request id (string or integer)', '/request');
  if (has('subscription') && !isObjectId(h.subscription)) throw new ProtocolError('frame "subscription" must be a subscription id', '/subscription');
  for (const k of ['scene', 'seq', 'format', 'width', 'height', 'channels', 'dtype', 'render_ms', 'encode_ms', 'quality']) {
    if (!has(k)) throw new ProtocolError(`frame header has no "${k}"`, `/${k}`);
  }
  if (!isObjectId(h.scene)) throw new ProtocolError('frame "scene" must be a scene id', '/scene');
  if (!isInt(h.seq) || h.seq < 0) throw new ProtocolError('frame "seq" must be a non-negative integer', '/seq');
  if (has('version') && (!isInt(h.version) || h.version < 0)) throw new ProtocolError('frame "version" must be a non-negative integer', '/version');
  if (!FRAME_FORMATS.has(h.format)) throw new ProtocolError(`frame "format" ${JSON.stringify(h.format)} is not one of ${[...FRAME_FORMATS].join(', ')}`, '/format');
  for (const k of ['width', 'height']) {
    if (!isInt(h[k]) || h[k] < 1) throw new ProtocolError(`frame "${k}" must be a positive integer`, `/${k}`);
  }
  if (!isInt(h.channels) || h.channels < 1 || h.channels > 4) throw new ProtocolError('frame "channels" must be an integer from 1 to 4', '/channels');
  if (typeof h.dtype !== 'string') throw new ProtocolError('frame "dtype" must be a string', '/dtype');
  for (const k of ['render_ms', 'encode_ms']) {
    if (!isNumber(h[k]) || h[k] < 0) throw new ProtocolError(`frame "${k}" must be a non-negative number`, `/${k}`);
  }
  if (h.quality !== 'interactive' && h.quality !== 'still') throw new ProtocolError('frame "quality" must be "interactive" or "still"', '/quality');
  if (has('dropped') && (!isInt(h.dropped) || h.dropped < 0)) throw new ProtocolError('frame "dropped" must be a non-negative integer', '/dropped');
}

/** Upload chunk header (proto/schemas/binary.json#/$defs/upload). */
function checkUploadHeader(h) {
  for (const k of Object.keys(h)) {
    if (!['type', 'upload', 'offset'].includes(k)) throw new ProtocolError(`upload header has an unknown field "${k}"`, `/${k}`);
  }
  if (!isObjectId(h.upload)) throw new ProtocolError('upload header needs an upload id', '/upload');
  if (!isInt(h.offset) || h.offset < 0) throw new ProtocolError('upload "offset" must be a non-negative integer', '/offset');
}

/**
 * Parse and classify one text message from the server.
 * @param {string} text
 * @returns {{kind: 'result'|'error'|'notification'|'request', id?: any, result?: any, error?: object, method?: string, params?: any}}
 * @throws {ProtocolError}
 */
export function parseTextMessage(text) {
  return checkEnvelope(parseJSON(text, 'message'));
}

/**
 * Check a decoded JSON-RPC 2.0 message (response or notification) and classify it.
 * Batches are not used by this protocol and are refused.
 */
export function checkEnvelope(msg) {
  if (Array.isArray(msg)) throw new ProtocolError('batches are not supported');
  if (!isObject(msg)) throw new ProtocolError('message must be a JSON object');
  if (msg.jsonrpc !== '2.0') throw new ProtocolError('"jsonrpc" must be "2.0"', '/jsonrpc');
  const only = (allowed) => {
    for (const k of Object.keys(msg)) {
      if (!allowed.includes(k)) throw new ProtocolError(`unexpected member "${k}"`, `/${k}`);
    }
  };
  if ('method' in msg) {
    only(['jsonrpc', 'method', 'params', 'id']);
    if (typeof msg.method !== 'string' || msg.method === '' || msg.method.length > 64) throw new ProtocolError('"method" must be a string of 1 to 64 characters', '/method');
    if ('params' in msg && !isObject(msg.params) && !Array.isArray(msg.params)) throw new ProtocolError('"params" must be an object or array', '/params');
    if ('id' in msg) {
      if (!isRequestId(msg.id)) throw new ProtocolError('"id" must be a string (at most 128 characters) or an integer', '/id');
      return { kind: 'request', id: msg.id, method: msg.method, params: msg.params };
    }
    return { kind: 'notification', method: msg.method, params: msg.params };
  }
  const hasResult = 'result' in msg;
  const hasError = 'error' in msg;
  // Neither a request nor a response: what is missing is the method (as the server reports it).
  if (!hasResult && !hasError) throw new ProtocolError('message has no "method" (request) and no "result" or "error" (response)', '/method');
  if (hasResult && hasError) throw new ProtocolError('response must carry exactly one of "result" and "error"');
  if (!('id' in msg)) throw new ProtocolError('response has no "id"', '/id');
  if (hasError) {
    only(['jsonrpc', 'id', 'error']);
    if (msg.id !== null && !isRequestId(msg.id)) throw new ProtocolError('"id" must be a string, an integer or null', '/id');
    const e = msg.error;
    if (!isObject(e)) throw new ProtocolError('"error" must be an object', '/error');
    for (const k of Object.keys(e)) {
      if (!['code', 'message', 'data'].includes(k)) throw new ProtocolError(`unexpected member "${k}" in error`, `/error/${k}`);
    }
    if (!isInt(e.code)) throw new ProtocolError('"error.code" must be an integer', '/error/code');
    if (typeof e.message !== 'string') throw new ProtocolError('"error.message" must be a string', '/error/message');
    if ('data' in e && !isObject(e.data)) throw new ProtocolError('"error.data" must be an object', '/error/data');
    return { kind: 'error', id: msg.id, error: e };
  }
  only(['jsonrpc', 'id', 'result']);
  if (!isRequestId(msg.id)) throw new ProtocolError('a successful response needs a string or integer "id"', '/id');
  return { kind: 'result', id: msg.id, result: msg.result };
}

/** JSON text of a request (id given) or notification (id undefined). */
export function encodeRequest(id, method, params) {
  if (typeof method !== 'string' || method === '') throw new ProtocolError('method must be a non-empty string');
  const msg = { jsonrpc: '2.0', method };
  if (params !== undefined) msg.params = params;
  if (id !== undefined) msg.id = id;
  return JSON.stringify(msg);
}

/** The websocket URL for this page: same host, /ws, passing ?token= from the page URL. */
export function websocketUrl(loc = window.location) {
  const proto = loc.protocol === 'https:' ? 'wss:' : 'ws:';
  const token = new URLSearchParams(loc.search).get('token');
  return `${proto}//${loc.host}/ws${token ? `?token=${encodeURIComponent(token)}` : ''}`;
}

/**
 * JSON-RPC client over one websocket.
 *
 * call() returns a promise of the result; binary frames whose header names a
 * request id are attached to that call's answer ({result, frame}) when the call
 * was made with {frame: true}; frames naming a subscription go to the handler
 * registered with onSubscription().
 */
export class RpcClient {
  constructor(url, { timeoutMs = 30000 } = {}) {
    this.url = url;
    this.timeoutMs = timeoutMs;
    this.ws = null;
    this.nextId = 1;
    this.pending = new Map(); // id -> {resolve, reject, method, timer, wantFrame, frame}
    this.subscriptions = new Map(); // subscription id -> handler(header, payload)
    this.notificationHandlers = new Map(); // method -> handler(params)
    this.onclose = null; // (event) => void, after an open connection closed
    this.onprotocolerror = null; // (error) => void
    this.bytesIn = 0;
  }

  /** Open the socket; resolves once open, rejects if it fails to open. */
  connect() {
    return new Promise((resolve, reject) => {
      let opened = false;
      const ws = new WebSocket(this.url);
      ws.binaryType = 'arraybuffer';
      this.ws = ws;
      ws.onopen = () => { opened = true; resolve(); };
      ws.onerror = () => { if (!opened) reject(new Error(`cannot connect to ${this.url}`)); };
      ws.onclose = (ev) => {
        this._failAll(`connection closed${ev.code ? ` (code ${ev.code}${ev.reason ? ': ' + ev.reason : ''})` : ''}`);
        if (!opened) { reject(new Error(`cannot connect to ${this.url} (code ${ev.code})`)); return; }
        if (this.ws === ws && this.onclose) this.onclose(ev);
      };
      ws.onmessage = (ev) => this._receive(ev.data);
    });
  }

  get connected() { return this.ws !== null && this.ws.readyState === WebSocket.OPEN; }

  close() {
    const ws = this.ws;
    this.ws = null;
    if (ws) ws.close(1000, 'client closed');
    this._failAll('connection closed by the client');
  }

  /**
   * Call a method.
   * @param {string} method
   * @param {object} params
   * @param {{timeoutMs?: number, frame?: boolean}} opts frame: resolve with {result, frame}
   */
  call(method, params = {}, { timeoutMs = this.timeoutMs, frame = false } = {}) {
    if (!this.connected) return Promise.reject(new RpcError({ code: -1, message: 'not connected to the server' }, method));
    const id = this.nextId++;
    const text = encodeRequest(id, method, params);
    return new Promise((resolve, reject) => {
      const entry = { resolve, reject, method, wantFrame: frame, frame: null, timer: null };
      entry.timer = setTimeout(() => {
        this.pending.delete(id);
        reject(new RpcError({ code: -2, message: `no answer after ${Math.round(timeoutMs / 1000)} s` }, method));
      }, timeoutMs);
      this.pending.set(id, entry);
      this.ws.send(text);
    });
  }

  /** Send a notification (no answer expected). */
  notify(method, params = {}) {
    if (this.connected) this.ws.send(encodeRequest(undefined, method, params));
  }

  onSubscription(subscription, handler) { this.subscriptions.set(String(subscription), handler); }
  offSubscription(subscription) { this.subscriptions.delete(String(subscription)); }
  onNotification(method, handler) { this.notificationHandlers.set(method, handler); }

  _failAll(reason) {
    for (const [id, p] of this.pending) {
      clearTimeout(p.timer);
      p.reject(new RpcError({ code: -3, message: reason }, p.method));
      this.pending.delete(id);
    }
  }

  _protocolError(err) {
    if (this.onprotocolerror) this.onprotocolerror(err);
    else console.error(err);
  }

  _receive(data) {
    if (typeof data === 'string') {
      this.bytesIn += data.length;
      let msg;
      try {
        msg = parseTextMessage(data);
      } catch (e) {
        this._protocolError(e);
        return;
      }
      this._dispatch(msg);
      return;
    }
    this.bytesIn += data.byteLength;
    let frame;
    try {
      frame = parseBinaryFrame(data);
    } catch (e) {
      this._protocolError(e);
      return;
    }
    const { header, payload } = frame;
    if (header.request !== undefined && header.request !== null) {
      const p = this.pending.get(header.request);
      if (p) p.frame = { header, payload };
      else this._protocolError(new ProtocolError(`binary frame for unknown request ${header.request}`));
      return;
    }
    if (header.subscription !== undefined && header.subscription !== null) {
      const h = this.subscriptions.get(String(header.subscription));
      // Frames of a subscription we just cancelled may still be on the wire: drop quietly.
      if (h) h(header, payload);
      return;
    }
    this._protocolError(new ProtocolError(`binary message of type ${header.type} is not routed to anything`));
  }

  _dispatch(msg) {
    if (msg.kind === 'notification' || msg.kind === 'request') {
      const h = this.notificationHandlers.get(msg.method);
      if (h) h(msg.params);
      return;
    }
    const p = this.pending.get(msg.id);
    if (!p) {
      if (msg.kind === 'error') {
        // An error with id null answers a message the server could not parse.
        this._protocolError(new RpcError(msg.error));
      } else {
        this._protocolError(new ProtocolError(`response for unknown request id ${msg.id}`));
      }
      return;
    }
    this.pending.delete(msg.id);
    clearTimeout(p.timer);
    if (msg.kind === 'error') p.reject(new RpcError(msg.error, p.method));
    else if (p.wantFrame) p.resolve({ result: msg.result, frame: p.frame });
    else p.resolve(msg.result);
  }
}
