// Scene edits on their way to the server: the scheduler that coalesces them and keeps at
// most one scene.update in flight, and the merge rule for partial render patches.

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);

/** `b` over `a` as scene.update merges render options: field by field, `interactive` and `material` one level deeper. */
export function mergeRender(a, b) {
  const out = { ...a, ...b };
  for (const k of ['interactive', 'material']) if (isObject(a[k]) && isObject(b[k])) out[k] = { ...a[k], ...b[k] };
  // render.illumination nests one level more (ao, soft_shadows, shadow_rays merge field by field).
  if (isObject(a.illumination) && isObject(b.illumination)) {
    const ill = { ...a.illumination, ...b.illumination };
    for (const k of ['ao', 'soft_shadows', 'shadow_rays']) {
      if (isObject(a.illumination[k]) && isObject(b.illumination[k])) ill[k] = { ...a.illumination[k], ...b.illumination[k] };
    }
    out.illumination = ill;
  }
  return out;
}

/**
 * Coalesces scene edits: patches pushed between animation frames merge (latest
 * wins per key; `render` per field, see mergeRender), and a new scene.update goes
 * out only when the previous one was answered. `send(patch)` returns a promise.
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
    let prev = this.pending || {};
    // A preset chosen after an edit replaces the edited TF and render options: in one
    // scene.update an explicit tf/render would win over the preset's (contract), so drop them.
    if (patch.preset !== undefined) {
      const { tf, render, ...rest } = prev;
      prev = rest;
    }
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

  /** True when an edit of scene part `part` waits to go out (its answer would be stale). */
  waiting(part) { return Boolean(this.pending && this.pending[part] !== undefined); }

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
