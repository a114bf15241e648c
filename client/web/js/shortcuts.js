// Keyboard shortcuts of the page and the dialog that lists them ("?"), plus the stats overlay
// toggle (remembered per browser). Keys act when no text field, slider or list has the focus,
// so typing a number never orbits the view.

const STATS_KEY = 'volserve.stats-hidden';

/** The shortcuts as the help lists them; `keys` match KeyboardEvent.key. Arrow/+/− live on the view (viewer.js). */
export const SHORTCUTS = [
  { keys: ['?'], what: 'show or hide this list' },
  { keys: ['r'], what: 'reset the view to the one the server framed' },
  { keys: ['o'], what: 'switch perspective / orthographic' },
  { keys: ['c'], what: 'crop-box handles in the view on or off' },
  { keys: ['i'], what: 'statistics overlay on or off' },
  { keys: ['u'], what: 'upload a volume of your own' },
  { keys: ['t'], what: 'preset thumbnails on or off' },
  { keys: ['p'], what: 'save a PNG screenshot' },
  { keys: ['l'], what: 'copy a link to this view' },
  { keys: ['Escape'], what: 'close this list or a menu' },
];
/** Keys of the focused view itself (viewer.js); listed, not handled here. */
export const VIEW_KEYS = [
  { keys: ['←', '→', '↑', '↓'], what: 'orbit (Shift: faster)' },
  { keys: ['+', '−'], what: 'zoom' },
  { keys: ['drag'], what: 'orbit; right-drag or Shift-drag pans; wheel or pinch zooms' },
];

// Fields where letters are text (sliders, checkboxes and buttons take no letters: shortcuts work there).
const TEXT_INPUTS = new Set(['text', 'number', 'search', 'email', 'url', 'password', 'tel']);
const typing = (el) => el && (el.isContentEditable || el.tagName === 'SELECT' || el.tagName === 'TEXTAREA'
  || (el.tagName === 'INPUT' && TEXT_INPUTS.has(el.type)));

export class Shortcuts {
  /** @param {{actions: Object<string, () => void>, statsBox: HTMLElement, statsButton?: HTMLElement, helpButton?: HTMLElement}} deps */
  constructor({ actions, statsBox, statsButton, helpButton }) {
    this.actions = actions;
    this.statsBox = statsBox;
    this.statsButton = statsButton;
    this.dialog = this._build();
    document.body.append(this.dialog);
    let hidden = false;
    try { hidden = localStorage.getItem(STATS_KEY) === '1'; } catch (e) { /* private mode */ }
    this.setStats(!hidden);
    if (statsButton) statsButton.addEventListener('click', () => this.setStats(this.statsBox.hidden));
    if (helpButton) helpButton.addEventListener('click', () => this.toggleHelp());
    document.addEventListener('keydown', (e) => this._key(e));
  }

  _build() {
    const d = document.createElement('dialog');
    d.id = 'shortcuts';
    d.className = 'shortcuts';
    const h = document.createElement('h3');
    h.textContent = 'Keyboard shortcuts';
    const table = (rows) => {
      const dl = document.createElement('dl');
      for (const r of rows) {
        const dt = document.createElement('dt');
        dt.append(...r.keys.map((k) => Object.assign(document.createElement('kbd'), { textContent: k === 'Escape' ? 'Esc' : k })));
        const dd = document.createElement('dd');
        dd.textContent = r.what;
        dl.append(dt, dd);
      }
      return dl;
    };
    const sub = document.createElement('h4');
    sub.textContent = 'On the view (click it first)';
    const close = Object.assign(document.createElement('button'), { type: 'button', textContent: 'Close' });
    close.addEventListener('click', () => d.close());
    d.append(h, table(SHORTCUTS), sub, table(VIEW_KEYS), close);
    return d;
  }

  toggleHelp(open = !this.dialog.open) {
    if (open) this.dialog.showModal(); else this.dialog.close();
  }

  /** Show or hide the statistics overlay; remembered in this browser. */
  setStats(show) {
    this.statsBox.hidden = !show;
    if (this.statsButton) this.statsButton.setAttribute('aria-pressed', String(show));
    try { localStorage.setItem(STATS_KEY, show ? '0' : '1'); } catch (e) { /* private mode */ }
  }

  _key(e) {
    if (e.ctrlKey || e.metaKey || e.altKey || typing(document.activeElement)) return;
    if (e.key === '?') { e.preventDefault(); this.toggleHelp(); return; }
    if (this.dialog.open) return; // the dialog handles Escape itself
    if (e.key === 'i') { this.setStats(this.statsBox.hidden); return; }
    const act = this.actions[e.key];
    if (act) { e.preventDefault(); act(); }
  }
}
