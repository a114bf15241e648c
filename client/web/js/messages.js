// The visible message area: errors stay until dismissed, notes fade; nothing fails silently.
// An error reads as words for people (what failed, what the server said, without JSON
// pointers and method names); the protocol's code, field path, reason and error id sit in a
// details line under it for whoever reports the problem.

/** What each JSON-RPC code means, in words (proto/README.md, Errors); negative local codes are the page's own. */
const MEANINGS = {
  '-32700': 'the server could not read a message from the page',
  '-32600': 'the page sent something the server does not accept as a request',
  '-32601': 'the server does not know this request (is it an older version?)',
  '-32602': 'a value was refused',
  '-32603': 'the server hit an internal error',
  '-32001': 'it no longer exists on the server (it belonged to an earlier connection)',
  '-32002': 'a limit of the server was reached',
  '-32003': "that path is outside the server's data folder",
  '-32004': "there is no such file in the server's data folder",
  '-32005': 'the server could not read the volume',
  '-32006': 'the server could not render the picture',
  '-32007': 'the upload was incomplete or its file could not be read',
  '-32008': 'it was cancelled',
  '-1': 'the page is not connected to the server',
  '-2': 'the server did not answer in time',
  '-3': 'the connection to the server closed',
};

const isRpc = (e) => e && typeof e.code === 'number' && e.name === 'RpcError';

/** A field's JSON pointer as words: /params/render/step -> "render step", /params/lights/0/color -> "lights 1 color". */
export function fieldWords(path) {
  if (typeof path !== 'string' || !path.startsWith('/')) return '';
  return path.split('/').slice(1).filter((p) => p !== 'params')
    .map((p) => (/^\d+$/.test(p) ? String(Number(p) + 1) : p.replace(/~1/g, '/').replace(/~0/g, '~').replace(/_/g, ' ')))
    .join(' ');
}

/** The server's message with the field it names in words instead of a JSON pointer, without "(at /path)". */
function plain(e) {
  let text = isRpc(e) && typeof e.rpcMessage === 'string' ? e.rpcMessage : (e && e.message ? e.message : String(e));
  const lead = text.match(/^(\/[\w/~.-]*):\s*/);
  text = text.replace(/^\/[\w/~.-]*:\s*/, '').replace(/\s*\(at \/[^)]*\)\s*$/, '').trim();
  const path = (isRpc(e) && e.data && e.data.path) || (lead && lead[1]);
  const words = fieldWords(path);
  // Named where it says which value was wrong: a refused value, or a field inside a part (render step).
  const says = isRpc(e) && (e.code === -32602 || words.includes(' '));
  if (says && words && !text.toLowerCase().includes(words.toLowerCase())) text = `${words}: ${text}`;
  if (isRpc(e) && e.data && e.data.limit) {
    text = text.replace(/\s*\(server\.hello lists the limits\)/, '');
  }
  return text;
}

export class Messages {
  constructor(box) { this.box = box; this.items = new Map(); }

  /**
   * Show a message; the same text again counts up instead of stacking.
   * @param {{timeoutMs?: number, key?: string, details?: string|null}} opts details: the small print
   */
  show(text, level = 'error', { timeoutMs = level === 'error' ? 0 : 4000, key = text, details = null } = {}) {
    let item = this.items.get(key);
    if (item) {
      item.count += 1;
      item.el.querySelector('.count').textContent = `×${item.count}`;
      item.el.querySelector('.text').textContent = text;
    } else {
      const el = document.createElement('div');
      el.className = `msg ${level}`;
      el.setAttribute('role', level === 'error' ? 'alert' : 'status');
      const body = document.createElement('div');
      body.className = 'body';
      const t = document.createElement('span');
      t.className = 'text';
      t.textContent = text;
      body.append(t);
      if (details) {
        const d = document.createElement('details');
        d.className = 'details';
        const [summary, ...rest] = details.split('\n');
        const s = document.createElement('summary');
        s.textContent = summary;
        d.append(s);
        if (rest.length) {
          const pre = document.createElement('pre');
          pre.textContent = rest.join('\n');
          d.append(pre);
        }
        body.append(d);
      }
      const c = document.createElement('span');
      c.className = 'count';
      const close = document.createElement('button');
      close.type = 'button';
      close.setAttribute('aria-label', 'Dismiss message');
      close.textContent = '×';
      close.addEventListener('click', () => this.dismiss(key));
      el.append(body, c, close);
      this.box.append(el);
      item = { el, count: 1, timer: null };
      this.items.set(key, item);
      while (this.items.size > 6) this.dismiss(this.items.keys().next().value);
    }
    clearTimeout(item.timer);
    if (timeoutMs > 0) item.timer = setTimeout(() => this.dismiss(key), timeoutMs);
  }

  dismiss(key) {
    const item = this.items.get(key);
    if (!item) return;
    clearTimeout(item.timer);
    item.el.remove();
    this.items.delete(key);
  }

  get errorCount() { return this.box.querySelectorAll('.msg.error').length; }
}

/** The words shown for a failure: what failed (context) and what the server said, or what the code means. */
export function describeError(e, context) {
  const said = plain(e);
  const meaning = isRpc(e) ? MEANINGS[String(e.code)] : '';
  const text = said || meaning || 'something went wrong';
  return context ? `${context}: ${text}` : text;
}

/**
 * The details line of a failure, or null for one that is not the server's: "code −32602 · a value
 * was refused" first (always visible), then method, field, reason, limit and error id.
 */
export function errorDetails(e) {
  if (!isRpc(e)) return null;
  const meaning = MEANINGS[String(e.code)];
  const lines = [`code ${e.code}${meaning ? ` · ${meaning}` : ''}`];
  const d = e.data || {};
  if (e.method) lines.push(`request: ${e.method}`);
  if (d.path) lines.push(`field: ${d.path}`);
  if (d.reason) lines.push(`reason: ${d.reason}`);
  if (d.limit) lines.push(`limit: ${d.limit} = ${d.max} (asked for ${d.value})`);
  if (d.error_id) lines.push(`error id: ${d.error_id} (in the server log)`);
  if (e.rpcMessage && plain(e) !== e.rpcMessage) lines.push(`server said: ${e.rpcMessage}`);
  return lines.join('\n');
}
