// JSON-RPC 2.0 over one websocket plus the binary frame codec of proto/README.md.
//
// The codec functions (encodeBinaryFrame, parseBinaryFrame, parseTextMessage,
// encodeRequest) are pure: no socket, so tests can feed them the proto/vectors
// directly. RpcClient is the thin I/O layer on top.

const MAX_HEADER_BYTES = 64 * 1024; // as the server (net/framing.py): headers are a few hundred bytes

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
  if (Object.hasOwn(BINARY_HEADERS, header.type)) checkHeader(header, header.type);
  else throw new ProtocolError(`binary header "type" must be one of ${Object.keys(BINARY_HEADERS).join(', ')}, got ${JSON.stringify(header.type)}`, '/type');
  return { header, payload: bytes.subarray(4 + n) };
}

/** envelope.json#/$defs/object_id (server-issued ids) and #/$defs/id (request ids: a string or an integer). */
export const ID_RULES = Object.freeze({
  object_id: Object.freeze({ charset: 'A-Za-z0-9_.:-', minLength: 1, maxLength: 64 }),
  request_id: Object.freeze({ maxLength: 128 }),
});
const OBJECT_ID = new RegExp(`^[${ID_RULES.object_id.charset}]{${ID_RULES.object_id.minLength},${ID_RULES.object_id.maxLength}}$`);
const REQUEST_ID_MAX = ID_RULES.request_id.maxLength;
const isObjectId = (v) => typeof v === 'string' && OBJECT_ID.test(v);
const isRequestId = (v) => (typeof v === 'string' && v.length <= REQUEST_ID_MAX) || isInt(v);
const isNumber = (v) => typeof v === 'number' && Number.isFinite(v);

/**
 * The binary headers of proto/schemas/binary.json, by hand: which fields each has, which are
 * required, exactly-one-of groups, and each field's kind and bounds. A test
 * (tests/test_browser.py, test_binary_header_layout_matches_schema) compares this table with
 * the schema, so a field added there fails until it is added here.
 * Kinds: object_id, request_id, integer, number, string, enum (values), const (value).
 */
export const BINARY_HEADERS = Object.freeze({
  frame: Object.freeze({
    required: ['type', 'scene', 'seq', 'format', 'width', 'height', 'channels', 'dtype', 'render_ms', 'encode_ms', 'quality'],
    exactlyOne: [['request', 'subscription']],
    additional: true,
    fields: {
      type: { kind: 'const', value: 'frame' },
      request: { kind: 'request_id' },
      subscription: { kind: 'object_id' },
      scene: { kind: 'object_id' },
      seq: { kind: 'integer', minimum: 0 },
      version: { kind: 'integer', minimum: 0 },
      format: { kind: 'enum', values: ['jpeg', 'png', 'exr', 'raw'] },
      width: { kind: 'integer', minimum: 1 },
      height: { kind: 'integer', minimum: 1 },
      channels: { kind: 'integer', minimum: 1, maximum: 4 },
      dtype: { kind: 'string' },
      render_ms: { kind: 'number', minimum: 0 },
      encode_ms: { kind: 'number', minimum: 0 },
      quality: { kind: 'enum', values: ['interactive', 'still'] },
      dropped: { kind: 'integer', minimum: 0 },
    },
  }),
  thumbnail: Object.freeze({
    required: ['format', 'height', 'job', 'rank', 'request', 'type', 'width'],
    exactlyOne: [],
    additional: false,
    fields: {
      type: { kind: 'const', value: 'thumbnail' },
      request: { kind: 'request_id' },
      job: { kind: 'object_id' },
      rank: { kind: 'integer', minimum: 1 },
      format: { kind: 'const', value: 'png' },
      width: { kind: 'integer', minimum: 1 },
      height: { kind: 'integer', minimum: 1 },
    },
  }),
  upload: Object.freeze({
    required: ['type', 'upload', 'offset'],
    exactlyOne: [],
    additional: false,
    fields: {
      type: { kind: 'const', value: 'upload' },
      upload: { kind: 'object_id' },
      offset: { kind: 'integer', minimum: 0 },
    },
  }),
});

/** Why `v` does not fit field spec `f`, or '' when it does. */
function fieldProblem(v, f) {
  const bounds = () => {
    if (f.minimum !== undefined && v < f.minimum) return `at least ${f.minimum}`;
    if (f.maximum !== undefined && v > f.maximum) return `at most ${f.maximum}`;
    return '';
  };
  switch (f.kind) {
    case 'const': return v === f.value ? '' : JSON.stringify(f.value);
    case 'object_id': return isObjectId(v) ? '' : 'an id (1 to 64 of A-Z a-z 0-9 _ . : -)';
    case 'request_id': return isRequestId(v) ? '' : `a request id (a string of at most ${REQUEST_ID_MAX} characters, or an integer)`;
    case 'string': return typeof v === 'string' ? '' : 'a string';
    case 'integer': if (!isInt(v)) return 'an integer'; return bounds() ? `an integer ${bounds()}` : '';
    case 'number': if (!isNumber(v)) return 'a number'; return bounds() ? `a number ${bounds()}` : '';
    case 'enum': return f.values.includes(v) ? '' : `one of ${f.values.join(', ')}`;
    default: return `of unknown kind ${f.kind}`;
  }
}

/** Check a binary header against its layout in BINARY_HEADERS. */
function checkHeader(h, type) {
  const layout = BINARY_HEADERS[type];
  for (const group of layout.exactlyOne) {
    if (group.filter((k) => h[k] !== undefined).length !== 1) {
      throw new ProtocolError(`${type} header must name exactly one of ${group.map((k) => `"${k}"`).join(' and ')}`);
    }
  }
  for (const k of layout.required) {
    if (h[k] === undefined) throw new ProtocolError(`${type} header has no "${k}"`, `/${k}`);
  }
  for (const [k, v] of Object.entries(h)) {
    const f = layout.fields[k];
    if (!f) {
      if (!layout.additional) throw new ProtocolError(`${type} header has an unknown field "${k}"`, `/${k}`);
      continue;
    }
    const problem = fieldProblem(v, f);
    if (problem) throw new ProtocolError(`${type} "${k}" must be ${problem}, got ${JSON.stringify(v)}`, `/${k}`);
  }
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
      if (!isRequestId(msg.id)) throw new ProtocolError(`"id" must be a string (at most ${REQUEST_ID_MAX} characters) or an integer`, '/id');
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

  /** Bytes handed to the socket and not yet sent (an upload waits on it instead of queueing all its chunks). */
  get bufferedAmount() { return this.ws ? this.ws.bufferedAmount : 0; }

  /** Send a binary message (an upload chunk): header object and payload bytes. */
  sendBinary(header, payload) {
    if (!this.connected) throw new RpcError({ code: -1, message: 'not connected to the server' }, 'upload');
    this.ws.send(encodeBinaryFrame(header, payload));
  }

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
   * @param {{timeoutMs?: number, frame?: boolean, onId?: (id: number) => void}} opts frame: resolve with
   *   {result, frame}; onId gets the request id (volume.cancel {request} names a pending call by it)
   */
  call(method, params = {}, { timeoutMs = this.timeoutMs, frame = false, onId = null } = {}) {
    if (!this.connected) return Promise.reject(new RpcError({ code: -1, message: 'not connected to the server' }, method));
    const id = this.nextId++;
    if (onId) onId(id);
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
