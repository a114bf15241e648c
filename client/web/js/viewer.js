// The frame canvas: sizes itself in device pixels, decodes and draws server
// frames, and turns mouse / touch input into orbit, pan and zoom gestures.

const MIME = { jpeg: 'image/jpeg', png: 'image/png', webp: 'image/webp' };

/** Decode a frame payload into something drawImage accepts. */
export async function decodeFrame(header, payload) {
  if (header.format === 'raw') return rawToImageData(header, payload);
  const type = MIME[header.format];
  if (!type) throw new Error(`cannot display frames in format ${header.format}`);
  return createImageBitmap(new Blob([payload], { type }));
}

/** Raw frames: little-endian float32 premultiplied linear RGBA, rows top to bottom. */
function rawToImageData(header, payload) {
  const { width, height } = header;
  const n = width * height * 4;
  if (payload.byteLength < n * 4) throw new Error(`raw frame of ${payload.byteLength} bytes is too short for ${width}×${height}`);
  const copy = payload.slice(0, n * 4); // aligned copy for the Float32Array view
  const f = new Float32Array(copy.buffer, copy.byteOffset, n);
  const out = new ImageData(width, height);
  const srgb = (c) => (c <= 0.0031308 ? 12.92 * c : 1.055 * c ** (1 / 2.4) - 0.055);
  for (let i = 0; i < n; i += 4) {
    const a = f[i + 3];
    for (let k = 0; k < 3; k++) {
      const c = a > 0 ? Math.min(1, Math.max(0, f[i + k] / a)) : 0;
      out.data[i + k] = Math.round(255 * srgb(c));
    }
    out.data[i + 3] = Math.round(255 * Math.min(1, Math.max(0, a)));
  }
  return out;
}

/** Keep receiving a pointer's moves outside the canvas; a pointer that already ended cannot be captured. */
function capture(el, pointerId) {
  try {
    el.setPointerCapture(pointerId);
  } catch (e) {
    // InvalidStateError: no active pointer with this id (lifted already, or a synthetic event).
  }
}

export class FrameViewer {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{onGesture: (g) => void, onGestureEnd: () => void}} handlers
   *   g is {kind: 'orbit'|'pan', dx, dy} or {kind: 'zoom', factor}
   */
  constructor(canvas, { onGesture, onGestureEnd }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d', { alpha: false });
    this.onGesture = onGesture;
    this.onGestureEnd = onGestureEnd;
    this.maxSide = 1024; // cap on the streamed frame size: bandwidth and server time
    this.maxPixels = Infinity;
    this.maxDpr = 2;
    this.pointers = new Map(); // pointerId -> {x, y}
    this.mode = null; // 'orbit' | 'pan' | 'pinch'
    this.pinch = null;
    this.wheelTimer = null;
    this.hasFrame = false;
    this._bind();
    this.clear();
  }

  /** Canvas size in device pixels (capped), from its CSS box. Returns true when it changed. */
  fit() {
    const rect = this.canvas.getBoundingClientRect();
    const dpr = Math.min(window.devicePixelRatio || 1, this.maxDpr);
    let w = Math.max(16, Math.round(rect.width * dpr));
    let h = Math.max(16, Math.round(rect.height * dpr));
    const s = Math.min(1, this.maxSide / Math.max(w, h), Math.sqrt(this.maxPixels / (w * h)));
    w = Math.max(16, Math.floor(w * s));
    h = Math.max(16, Math.floor(h * s));
    if (w === this.canvas.width && h === this.canvas.height) return false;
    this.canvas.width = w;
    this.canvas.height = h;
    this.clear();
    return true;
  }

  get size() { return { width: this.canvas.width, height: this.canvas.height }; }

  clear() {
    this.ctx.fillStyle = '#000';
    this.ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
    this.hasFrame = false;
  }

  /** Draw a decoded frame scaled to the canvas (interactive frames may be smaller). */
  draw(image) {
    const { width, height } = this.canvas;
    this.ctx.imageSmoothingEnabled = true;
    this.ctx.imageSmoothingQuality = 'high';
    if (image instanceof ImageData) {
      if (image.width === width && image.height === height) {
        this.ctx.putImageData(image, 0, 0);
      } else {
        const tmp = new OffscreenCanvas(image.width, image.height);
        tmp.getContext('2d').putImageData(image, 0, 0);
        this.ctx.drawImage(tmp, 0, 0, width, height);
      }
    } else {
      this.ctx.fillStyle = '#000';
      this.ctx.fillRect(0, 0, width, height);
      this.ctx.drawImage(image, 0, 0, width, height);
    }
    this.hasFrame = true;
  }

  /** Pixel deltas in CSS pixels are scaled to device pixels so gestures feel the same at any DPR. */
  _cssToCanvas() {
    const rect = this.canvas.getBoundingClientRect();
    return rect.height > 0 ? this.canvas.height / rect.height : 1;
  }

  _bind() {
    const c = this.canvas;
    c.addEventListener('contextmenu', (e) => e.preventDefault());
    c.addEventListener('pointerdown', (e) => {
      capture(c, e.pointerId);
      c.focus({ preventScroll: true });
      this.pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      if (this.pointers.size === 1) {
        this.mode = (e.button === 2 || e.button === 1 || e.shiftKey || e.ctrlKey) ? 'pan' : 'orbit';
      } else if (this.pointers.size === 2) {
        this.mode = 'pinch';
        this.pinch = this._pinchState();
      }
      e.preventDefault();
    });
    c.addEventListener('pointermove', (e) => {
      const p = this.pointers.get(e.pointerId);
      if (!p) return;
      const k = this._cssToCanvas();
      if (this.mode === 'pinch') {
        p.x = e.clientX; p.y = e.clientY;
        const now = this._pinchState();
        if (this.pinch && now.dist > 0 && this.pinch.dist > 0) {
          this.onGesture({ kind: 'zoom', factor: this.pinch.dist / now.dist });
          this.onGesture({ kind: 'pan', dx: (now.cx - this.pinch.cx) * k, dy: (now.cy - this.pinch.cy) * k });
        }
        this.pinch = now;
        return;
      }
      const dx = (e.clientX - p.x) * k;
      const dy = (e.clientY - p.y) * k;
      p.x = e.clientX; p.y = e.clientY;
      if (dx === 0 && dy === 0) return;
      this.onGesture({ kind: this.mode === 'pan' ? 'pan' : 'orbit', dx, dy });
    });
    const end = (e) => {
      if (!this.pointers.has(e.pointerId)) return;
      this.pointers.delete(e.pointerId);
      if (this.pointers.size === 1 && this.mode === 'pinch') {
        // Lifting one finger of a pinch continues as a one-finger orbit from where it is.
        this.mode = 'orbit';
        this.pinch = null;
        return;
      }
      if (this.pointers.size === 0) {
        this.mode = null;
        this.pinch = null;
        this.onGestureEnd();
      }
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      // deltaMode 1 is lines (Firefox), roughly 16 px each.
      const px = e.deltaMode === 1 ? e.deltaY * 16 : e.deltaY;
      this.onGesture({ kind: 'zoom', factor: Math.exp(px * 0.0015) });
      clearTimeout(this.wheelTimer);
      this.wheelTimer = setTimeout(() => this.onGestureEnd(), 200);
    }, { passive: false });
    c.addEventListener('keydown', (e) => {
      const step = e.shiftKey ? 40 : 10;
      const g = {
        ArrowLeft: { kind: 'orbit', dx: -step, dy: 0 },
        ArrowRight: { kind: 'orbit', dx: step, dy: 0 },
        ArrowUp: { kind: 'orbit', dx: 0, dy: -step },
        ArrowDown: { kind: 'orbit', dx: 0, dy: step },
        '+': { kind: 'zoom', factor: 0.9 },
        '=': { kind: 'zoom', factor: 0.9 },
        '-': { kind: 'zoom', factor: 1.1 },
      }[e.key];
      if (!g) return;
      e.preventDefault();
      this.onGesture(g);
      clearTimeout(this.wheelTimer);
      this.wheelTimer = setTimeout(() => this.onGestureEnd(), 250);
    });
  }

  _pinchState() {
    const pts = [...this.pointers.values()].slice(0, 2);
    if (pts.length < 2) return { dist: 0, cx: 0, cy: 0 };
    return {
      dist: Math.hypot(pts[0].x - pts[1].x, pts[0].y - pts[1].y),
      cx: (pts[0].x + pts[1].x) / 2,
      cy: (pts[0].y + pts[1].y) / 2,
    };
  }
}
