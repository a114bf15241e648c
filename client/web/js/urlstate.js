// The shareable view in the URL hash: base64url JSON of {dataset, camera, tf | preset, render,
// lights, clip}. Reading a link, writing it shortly after each settled edit, and noticing when
// the person pastes another one.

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

const WRITE_DELAY_MS = 300; // after the last settled edit: a drag does not rewrite history each frame

/**
 * The view link of this page. `state()` gives the view to write; `onLink(state)` is called
 * when the person opens another link in the same tab; `onBadLink(message)` when one cannot be read.
 */
export class ViewLink {
  constructor({ state, onLink, onBadLink, loc = window.location }) {
    this.state = state;
    this.onLink = onLink;
    this.onBadLink = onBadLink;
    this.loc = loc;
    this.lastHash = null;
    this.timer = null;
    window.addEventListener('hashchange', () => this._changed());
  }

  /** The state in the URL now, or null (none, or unreadable: then onBadLink is told why). */
  read() {
    const hash = this.loc.hash;
    if (!hash || hash.length < 2) return null;
    try {
      return decodeHashState(hash);
    } catch (e) {
      this.onBadLink(`The view in this link could not be read (${e.message}); showing the default view.`);
      return null;
    }
  }

  /** Write the current view into the URL now (replacing, so Back leaves the viewer). */
  write() {
    clearTimeout(this.timer);
    const state = this.state();
    if (!state) return;
    const hash = '#' + encodeHashState(state);
    this.lastHash = hash;
    if (this.loc.hash !== hash) history.replaceState(null, '', hash);
  }

  writeSoon() {
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.write(), WRITE_DELAY_MS);
  }

  get href() { return this.loc.href; }

  _changed() {
    if (this.loc.hash === this.lastHash) return;
    const state = this.read();
    if (state) this.onLink(state);
  }
}

const clone = (v) => JSON.parse(JSON.stringify(v));
const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);

/**
 * The fields of `render` that differ from the server's defaults (server.hello defaults.render):
 * what a link needs to carry. A link then follows the server's defaults for everything else.
 */
export function renderDiff(render, defaults) {
  if (!render) return undefined;
  if (!defaults) return clone(render);
  const out = {};
  for (const [k, v] of Object.entries(render)) {
    if (k === 'interactive' || k === 'material') {
      const d = defaults[k] || {};
      const sub = Object.fromEntries(Object.entries(v || {}).filter(([kk, vv]) => !same(vv, d[kk])));
      if (Object.keys(sub).length) out[k] = sub;
    } else if (!same(v, defaults[k])) {
      out[k] = clone(v);
    }
  }
  return out;
}
