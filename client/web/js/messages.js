// The visible message area: errors stay until dismissed, notes fade; nothing fails silently.

/** Visible message area: errors stay until dismissed, info fades. Repeats are counted, not stacked. */
export class Messages {
  constructor(box) { this.box = box; this.items = new Map(); }

  show(text, level = 'error', { timeoutMs = level === 'error' ? 0 : 4000, key = text } = {}) {
    let item = this.items.get(key);
    if (item) {
      item.count += 1;
      item.el.querySelector('.count').textContent = `×${item.count}`;
      item.el.querySelector('.text').textContent = text;
    } else {
      const el = document.createElement('div');
      el.className = `msg ${level}`;
      el.setAttribute('role', level === 'error' ? 'alert' : 'status');
      const t = document.createElement('span');
      t.className = 'text';
      t.textContent = text;
      const c = document.createElement('span');
      c.className = 'count';
      const close = document.createElement('button');
      close.type = 'button';
      close.setAttribute('aria-label', 'Dismiss message');
      close.textContent = '×';
      close.addEventListener('click', () => this.dismiss(key));
      el.append(t, c, close);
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

/** The text shown for a failure: the context, the server's message and code, and its error id. */
export function describeError(e, context) {
  const code = e && e.code !== undefined && typeof e.code === 'number' && e.name === 'RpcError' ? ` (code ${e.code})` : '';
  const extra = e && e.data && e.data.error_id ? ` [error id ${e.data.error_id}]` : '';
  const text = e && e.message ? e.message : String(e);
  return `${context}: ${text}${code}${extra}`;
}
