// The "Screenshot" panel: a still at a chosen size through scene.render, saved as PNG, within
// the server's image limits (server.hello limits.max_image_side, max_image_pixels). The server's
// PNG keeps the scene's transparency; the background choice composites it here over what the
// view shows (the stream's JPEG frames are the picture over black), white, a colour, or nothing.

import { fmtBytes } from './stats.js';

const $ = (id) => document.getElementById(id);
const MIN_SIDE = 16; // render.json: width and height are at least 16

export class ScreenshotPanel {
  /**
   * @param {{render: (size: {width: number, height: number}) => Promise<{result: object, frame: object}>,
   *          ready: () => Promise<boolean>, name: () => string,
   *          onInfo: (text: string) => void, onError: (e: Error|string, context?: string) => void}} deps
   *   ready waits until the latest edits went out; false when there is no scene.
   */
  constructor({ render, ready, name, onInfo, onError }) {
    Object.assign(this, { render, ready, name, onInfo, onError });
    this.maxSide = Infinity;
    this.maxPixels = Infinity;
    this.url = null;
    $('screenshot').addEventListener('click', () => this.take());
    $('shot-background').addEventListener('change', () => { $('shot-colour').hidden = $('shot-background').value !== 'custom'; });
  }

  /** The colour transparent parts become, or null to keep them transparent. */
  background() {
    const v = $('shot-background').value;
    if (v === 'transparent') return null;
    if (v === 'white') return '#ffffff';
    if (v === 'custom') return $('shot-colour').value;
    return '#000000'; // as on screen: the JPEG stream is the premultiplied picture over black
  }

  setLimits(caps) {
    this.maxSide = caps.limit('max_image_side');
    this.maxPixels = caps.limit('max_image_pixels');
    for (const id of ['shot-width', 'shot-height']) {
      if (Number.isFinite(this.maxSide)) $(id).max = String(this.maxSide);
      $(id).min = String(MIN_SIDE);
    }
  }

  /** Twice the view's size, shrunk to the server's limits. */
  fitTo({ width, height }) {
    const s = Math.min(1, this.maxSide / Math.max(2 * width, 2 * height), Math.sqrt(this.maxPixels / (4 * width * height)));
    $('shot-width').value = String(Math.max(MIN_SIDE, Math.floor(2 * width * s)));
    $('shot-height').value = String(Math.max(MIN_SIDE, Math.floor(2 * height * s)));
  }

  async take() {
    const w = Math.round(Number($('shot-width').value));
    const h = Math.round(Number($('shot-height').value));
    const max = this.maxSide;
    if (!(w >= MIN_SIDE && h >= MIN_SIDE && w <= max && h <= max)) {
      this.onError(`Screenshot size must be between ${MIN_SIDE} and ${max} pixels per side (got ${w}×${h}).`);
      return;
    }
    if (w * h > this.maxPixels) {
      this.onError(`Screenshot of ${w}×${h} has more than the server's ${this.maxPixels} pixels; make it smaller.`);
      return;
    }
    const btn = $('screenshot');
    btn.disabled = true;
    btn.textContent = 'Rendering…';
    try {
      if (!(await this.ready())) { this.onError('No scene to take a screenshot of yet.'); return; }
      const { result, frame } = await this.render({ width: w, height: h });
      if (!frame) throw new Error('the server answered without sending the image');
      const blob = await composite(new Blob([frame.payload], { type: 'image/png' }), this.background());
      if (this.url) URL.revokeObjectURL(this.url);
      this.url = URL.createObjectURL(blob);
      const a = $('shot-link');
      a.href = this.url;
      a.download = `volserve-${(this.name() || 'view').replace(/[^\w.-]+/g, '_')}-${w}x${h}.png`;
      a.hidden = false;
      a.textContent = `download again (${fmtBytes(blob.size)})`;
      a.click();
      this.onInfo(`Screenshot ${w}×${h} rendered in ${Number(result.render_ms || 0).toFixed(0)} ms.`);
    } catch (e) {
      this.onError(e, 'Screenshot failed');
    } finally {
      btn.disabled = false;
      btn.textContent = 'Save PNG';
    }
  }
}

/** The PNG over an opaque `colour` (a new PNG), or the PNG itself for null (transparent). */
export async function composite(png, colour) {
  if (!colour) return png;
  const bitmap = await createImageBitmap(png, { premultiplyAlpha: 'premultiply', colorSpaceConversion: 'none' });
  const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
  const g = canvas.getContext('2d');
  g.fillStyle = colour;
  g.fillRect(0, 0, bitmap.width, bitmap.height);
  g.drawImage(bitmap, 0, 0);
  bitmap.close();
  return canvas.convertToBlob({ type: 'image/png' });
}
