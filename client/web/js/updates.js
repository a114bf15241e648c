// Shareable view state in the URL hash (base64url JSON), and the update
// scheduler that keeps at most one scene.update in flight.

/** base64url (RFC 4648 §5, no padding) of the UTF-8 JSON of `obj`. */
export function encodeHashState(obj) {
  const bytes = new TextEncoder().encode(JSON.stringify(obj));
  let bin = '';
  for (const b of bytes) bin += String.fromCharCode(b);
  return btoa(bin).replace(/\+/g, '-').replace(/\//g, '_').replace(/=+$/, '');
}

/** Inverse of encodeHashState; throws on anything that is not base64url JSON of an object. */
export function decodeHashState(text) {
  const s = text.replace(/^#/, '').replace(/^state=/, '');
  const b64 = s.replace(/-/g, '+').replace(/_/g, '/') + '==='.slice((s.length + 3) % 4);
  const bin = atob(b64);
  const bytes = Uint8Array.from(bin, (ch) => ch.charCodeAt(0));
  const obj = JSON.parse(new TextDecoder('utf-8', { fatal: true }).decode(bytes));
  if (obj === null || typeof obj !== 'object' || Array.isArray(obj)) throw new Error('view state must be a JSON object');
  return obj;
}

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);

/** `b` over `a` as scene.update merges render options: field by field, `interactive` and `material` one level deeper. */
export function mergeRender(a, b) {
  const out = { ...a, ...b };
  for (const k of ['interactive', 'material']) if (isObject(a[k]) && isObject(b[k])) out[k] = { ...a[k], ...b[k] };
  return out;
}

/**
 * Coalesces scene edits: patches pushed between animation frames merge (latest
 * wins per key; `render` per field, see mergeRender), and a new scene.update goes
 * out only when the previous one was answered. `send(patch)` returns a promise;
 * `onSent(patch, promise)` observes.
 */
export class UpdateScheduler {
  constructor(send, { raf = (f) => requestAnimationFrame(f) } = {}) {
    this.send = send;
    this.raf = raf;
    this.pending = null;
    this.inFlight = false;
    this.scheduled = false;
    this.generation = 0;
  }

  push(patch) {
    const prev = this.pending || {};
    const next = { ...prev, ...patch };
    // The server merges `render` field by field, so partial render patches merge here too
    // (a crop edit must not drop a step change still waiting to go out).
    if (isObject(prev.render) && isObject(patch.render)) next.render = mergeRender(prev.render, patch.render);
    this.pending = next;
    this._schedule();
  }

  /** Drop what has not been sent (e.g. the scene is being re-created). */
  reset() {
    this.pending = null;
    this.inFlight = false;
    this.generation += 1; // an answer to an update sent before the reset must not touch the new state
  }

  get idle() { return !this.pending && !this.inFlight; }

  _schedule() {
    if (this.scheduled || this.inFlight || !this.pending) return;
    this.scheduled = true;
    this.raf(() => {
      this.scheduled = false;
      this._flush();
    });
  }

  _flush() {
    if (this.inFlight || !this.pending) return;
    const patch = this.pending;
    this.pending = null;
    this.inFlight = true;
    const gen = this.generation;
    let p;
    try {
      p = Promise.resolve(this.send(patch));
    } catch (e) {
      p = Promise.reject(e);
    }
    p.catch(() => {}).finally(() => {
      if (gen !== this.generation) return;
      this.inFlight = false;
      this._schedule();
    });
  }
}
