// Frame statistics for the overlay: fps, server render/encode time, bytes, round-trip
// latency of scene edits, and frames dropped on the way.

const ms = (v) => (Number.isFinite(v) ? `${v.toFixed(1)} ms` : '–');

export function fmtBytes(n) {
  if (!Number.isFinite(n)) return '–';
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KiB`;
  if (n < 1024 ** 3) return `${(n / 1024 / 1024).toFixed(1)} MiB`;
  return `${(n / 1024 ** 3).toFixed(2)} GiB`;
}

export class FrameStats {
  /** @param {(id: string) => HTMLElement} el lookup of the overlay's fields */
  constructor(el) {
    this.el = el;
    this.framesDrawn = 0;
    this.serverDropped = 0;
    this.clientDropped = 0;
    this.lastSeq = -1;
    this.last = null; // header of the frame on screen
    this.latencyMs = null;
    this.times = [];
    this.probes = []; // scene.update sends waiting for their first frame: {t0, afterSeq, version?}
  }

  /** A new subscription: seq and the server's dropped count start again. */
  newStream() {
    this.lastSeq = -1;
    this.serverDropped = 0;
  }

  /** Start timing an edit; the returned probe gets .version once scene.update answers. */
  probe() {
    const p = { t0: performance.now(), afterSeq: this.lastSeq };
    this.probes.push(p);
    if (this.probes.length > 8) this.probes.shift();
    return p;
  }

  /** A frame arrived (before decoding). */
  arrived(header) {
    const now = performance.now();
    // The server counts the frames it superseded for a slow reader (header.dropped, cumulative);
    // without that field, gaps in seq are the best estimate.
    if (Number.isInteger(header.dropped)) this.serverDropped = header.dropped;
    else if (this.lastSeq >= 0 && header.seq > this.lastSeq + 1) this.serverDropped += header.seq - this.lastSeq - 1;
    if (header.seq > this.lastSeq) this.lastSeq = header.seq;
    // Latency: the first frame after an edit, by scene version when the header has one.
    const version = header.version;
    this.probes = this.probes.filter((p) => {
      const done = Number.isInteger(version) && p.version !== undefined ? version >= p.version : header.seq > p.afterSeq;
      if (done) this.latencyMs = now - p.t0;
      return !done;
    });
  }

  /** A frame was replaced by a newer one before it could be drawn. */
  skipped() { this.clientDropped += 1; }

  /** A frame is on screen: update the overlay. */
  drawn(header, bytes) {
    const now = performance.now();
    this.framesDrawn += 1;
    this.last = header;
    this.times.push(now);
    while (this.times.length && now - this.times[0] > 1000) this.times.shift();
    const fps = this.times.length > 1 ? ((this.times.length - 1) * 1000) / (now - this.times[0]) : 0;
    const set = (id, text, title) => {
      const e = this.el(id);
      e.textContent = text;
      if (title !== undefined) e.title = title;
    };
    set('stat-fps', fps ? fps.toFixed(1) : '–', 'frames drawn per second over the last second');
    set('stat-render', ms(header.render_ms));
    set('stat-encode', ms(header.encode_ms));
    set('stat-bytes', `${fmtBytes(bytes)} ${header.width}×${header.height}`);
    set('stat-latency', this.latencyMs === null ? '–' : `${this.latencyMs.toFixed(0)} ms`,
      'from sending an edit to the first frame that shows it');
    set('stat-dropped', String(this.serverDropped + this.clientDropped),
      `${this.serverDropped} superseded on the server, ${this.clientDropped} skipped while decoding`);
    set('stat-quality', header.quality || '–');
  }
}
