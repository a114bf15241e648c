// Canvas geometry the curve editors share (tfeditor.js, gradientopacity.js): where a canvas's
// drawing area is on screen, the plot inside its padding, and an event's position in it.

/** The canvas's drawing area in CSS px: inside its border, where the bitmap is shown 1:1. */
export function canvasBox(canvas) {
  const r = canvas.getBoundingClientRect();
  return { left: r.left + canvas.clientLeft, top: r.top + canvas.clientTop, width: canvas.clientWidth, height: canvas.clientHeight };
}

/** The plot area inside `pad` ({l, r, t, b} CSS px), at least 1 px each way. */
export function plotArea(canvas, pad) {
  const r = canvasBox(canvas);
  return { x0: pad.l, y0: pad.t, w: Math.max(1, r.width - pad.l - pad.r), h: Math.max(1, r.height - pad.t - pad.b) };
}

/** A pointer event's position in CSS px from the drawing area's top left. */
export function eventPos(canvas, e) {
  const r = canvasBox(canvas);
  return [e.clientX - r.left, e.clientY - r.top];
}
