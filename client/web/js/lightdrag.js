// Moving the selected light by dragging in the view with Alt held: a directional light (or a
// spot's beam) turns like a trackball under the pointer, a point, spot or area light slides in
// the view plane through its position, the pointer's pixel worth the world size of a pixel at
// the camera's target. Captures the drag before the orbit control sees it; while it moves the
// panel sends interactive updates, on release a still (the same edits as its own controls).

import { normalize, add } from './camera.js';
import { toView, fromView } from './lightsphere.js';

const r6 = (v) => Math.round(v * 1e6) / 1e6 + 0;

export class LightDrag {
  /**
   * @param {{stage: HTMLElement, view: HTMLElement, panel: object, camera: () => object}} deps
   *   panel: the LightsPanel (its selected light and _edit); camera: the OrbitCamera now.
   */
  constructor({ stage, view, panel, camera }) {
    this.view = view;
    this.panel = panel;
    this.camera = camera;
    this.drag = null;
    stage.addEventListener('pointerdown', (e) => this._down(e), true);
    stage.addEventListener('pointermove', (e) => this._move(e), true);
    stage.addEventListener('pointerup', (e) => this._up(e), true);
    stage.addEventListener('pointercancel', (e) => this._up(e), true);
  }

  _down(e) {
    if (!e.altKey || e.button !== 0 || e.target !== this.view || !this.panel.selected) return;
    e.preventDefault();
    e.stopPropagation();
    this.drag = { x: e.clientX, y: e.clientY };
    try { this.view.setPointerCapture(e.pointerId); } catch (_) { /* synthetic events */ }
  }

  _move(e) {
    if (!this.drag) return;
    e.preventDefault();
    e.stopPropagation();
    const dx = e.clientX - this.drag.x, dy = e.clientY - this.drag.y;
    this.drag = { x: e.clientX, y: e.clientY };
    this._apply(dx, dy, true);
  }

  _up(e) {
    if (!this.drag) return;
    e.preventDefault();
    e.stopPropagation();
    this.drag = null;
    this._apply(0, 0, false);
  }

  /** Turn or slide the selected light by (dx, dy) pixels. */
  _apply(dx, dy, interacting) {
    const cam = this.camera();
    const basis = cam.basis();
    this.panel._edit((l) => {
      if (Array.isArray(l.position)) {
        const s = cam.worldPerPixel(this.view.clientHeight || 1);
        const d = [dx * s, -dy * s, 0];   // view frame: x right, y up
        l.position = add(l.position, l.space === 'world' ? fromView(d, 'world', basis) : d).map(r6);
      } else if (Array.isArray(l.direction)) {
        // Where the light comes from, in the view frame, turned by the drag (0.01 rad per pixel).
        const from = normalize(toView(l.direction, l.space, basis).map((c) => -c));
        const turned = normalize(add(from, [dx * 0.01, -dy * 0.01, 0]));
        l.direction = normalize(fromView(turned.map((c) => -c), l.space, basis)).map(r6);
      }
    }, interacting);
  }
}
