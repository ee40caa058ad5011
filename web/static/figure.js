// The 3D stick figure: an orbit camera (perspective, Z up, as the lab), the lab floor grid
// and axes, and the figure drawn from one kinematics frame's joints and segments. Lengths
// in millimetres. Only the head outline and the trunk line are drawing constants (the
// stream has no head size or trunk length); every other point drawn is streamed data.

const HEAD_RADIUS_MM = 90; // schematic head outline
const TRUNK_LENGTH_MM = 420; // schematic trunk line down the thorax -Z
const AXIS_LENGTH_MM = 70; // segment axis triads
const GRID_STEP_MM = 500;
const GRID_HALF_CELLS = 6;

export const COLORS = {
  left: '#ff5a5a',
  right: '#4cd97b',
  centre: '#e8e8f0',
  axes: ['#ff4040', '#40e040', '#4080ff'],
  grid: 'rgba(160,170,190,0.22)',
  shadow: 'rgba(110,120,150,0.28)',
  marker: 'rgba(200,200,210,0.8)',
};

// Sizes a canvas's backing store to its CSS box at devicePixelRatio dpr; returns its 2D
// context (scaled to CSS pixels) and the CSS width W and height H.
export function fitCanvas(canvas, dpr) {
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
  const ctx = canvas.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  return { ctx, W: w / dpr, H: h / dpr };
}

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => {
  const n = Math.hypot(a[0], a[1], a[2]);
  return n > 0 ? scale(a, 1 / n) : [0, 0, 0];
};

// Orbit camera around a target point: yaw about lab Z, pitch above the horizontal.
export class Camera {
  constructor() {
    this.resetView();
    this.target = [0, 0, 1000];
    this.fovY = (40 * Math.PI) / 180;
    this.near = 50;
    this.width = 1;
    this.height = 1;
    this.update();
  }

  resetView() {
    this.yaw = (-60 * Math.PI) / 180;
    this.pitch = (15 * Math.PI) / 180;
    this.distance = 2800;
  }

  orbit(dxPx, dyPx) {
    this.yaw -= dxPx * 0.008;
    this.pitch = Math.max(-1.45, Math.min(1.45, this.pitch + dyPx * 0.008));
  }

  zoom(factor) {
    this.distance = Math.max(400, Math.min(30000, this.distance * factor));
  }

  // Recomputes the view basis; call after changing yaw, pitch, distance, target or size.
  update() {
    const cp = Math.cos(this.pitch);
    const dir = [cp * Math.cos(this.yaw), cp * Math.sin(this.yaw), Math.sin(this.pitch)];
    this.eye = add(this.target, scale(dir, this.distance));
    this.forward = scale(dir, -1);
    this.right = norm(cross(this.forward, [0, 0, 1]));
    this.up = cross(this.right, this.forward);
    this.focal = (0.5 * this.height) / Math.tan(this.fovY / 2);
  }

  toCamera(p) {
    const d = sub(p, this.eye);
    return [dot(d, this.right), dot(d, this.up), dot(d, this.forward)];
  }

  cameraToScreen(c) {
    return [this.width / 2 + (this.focal * c[0]) / c[2], this.height / 2 - (this.focal * c[1]) / c[2]];
  }

  // Screen [x, y] of a lab point, or null behind the near plane.
  project(p) {
    const c = this.toCamera(p);
    return c[2] < this.near ? null : this.cameraToScreen(c);
  }

  // Screen endpoints of a lab segment clipped to the near plane, or null.
  projectLine(a, b) {
    let ca = this.toCamera(a);
    let cb = this.toCamera(b);
    if (ca[2] < this.near && cb[2] < this.near) return null;
    if (ca[2] < this.near || cb[2] < this.near) {
      const t = (this.near - ca[2]) / (cb[2] - ca[2]);
      const cut = add(ca, scale(sub(cb, ca), t));
      if (ca[2] < this.near) ca = cut;
      else cb = cut;
    }
    return [this.cameraToScreen(ca), this.cameraToScreen(cb)];
  }
}

function line(ctx, cam, a, b, color, width = 2, dash = null) {
  if (!a || !b) return false;
  const s = cam.projectLine(a, b);
  if (!s) return false;
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.setLineDash(dash || []);
  ctx.beginPath();
  ctx.moveTo(s[0][0], s[0][1]);
  ctx.lineTo(s[1][0], s[1][1]);
  ctx.stroke();
  return true;
}

function dotAt(ctx, cam, p, color, radiusPx) {
  const s = p && cam.project(p);
  if (!s) return null;
  ctx.fillStyle = color;
  ctx.beginPath();
  ctx.arc(s[0], s[1], radiusPx, 0, 2 * Math.PI);
  ctx.fill();
  return s;
}

// A circle of radius r about centre c in the plane spanned by unit vectors u and v.
function circle(ctx, cam, c, u, v, r, color, width = 2) {
  const n = 32;
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.setLineDash([]);
  ctx.beginPath();
  let pen = false;
  for (let i = 0; i <= n; ++i) {
    const a = (2 * Math.PI * i) / n;
    const s = cam.project(add(c, add(scale(u, r * Math.cos(a)), scale(v, r * Math.sin(a)))));
    if (!s) {
      pen = false;
      continue;
    }
    if (pen) ctx.lineTo(s[0], s[1]);
    else ctx.moveTo(s[0], s[1]);
    pen = true;
  }
  ctx.stroke();
}

// A sphere's outline (its projection is a circle about the projected centre).
function sphere(ctx, cam, c, r, fill, stroke) {
  const cc = cam.toCamera(c);
  if (cc[2] < cam.near + r) return;
  const s = cam.cameraToScreen(cc);
  ctx.fillStyle = fill;
  ctx.strokeStyle = stroke;
  ctx.lineWidth = 2;
  ctx.setLineDash([]);
  ctx.beginPath();
  ctx.arc(s[0], s[1], (cam.focal * r) / cc[2], 0, 2 * Math.PI);
  ctx.fill();
  ctx.stroke();
}

function label(ctx, cam, p, text, color) {
  const s = cam.project(p);
  if (!s) return;
  ctx.fillStyle = color;
  ctx.font = '12px sans-serif';
  ctx.fillText(text, s[0] + 4, s[1] - 4);
}

// Lab floor (Z = 0) grid around the target and the lab axes at the origin.
export function drawLab(ctx, cam) {
  const cx = Math.round(cam.target[0] / GRID_STEP_MM) * GRID_STEP_MM;
  const cy = Math.round(cam.target[1] / GRID_STEP_MM) * GRID_STEP_MM;
  const half = GRID_HALF_CELLS * GRID_STEP_MM;
  for (let i = -GRID_HALF_CELLS; i <= GRID_HALF_CELLS; ++i) {
    const o = i * GRID_STEP_MM;
    line(ctx, cam, [cx + o, cy - half, 0], [cx + o, cy + half, 0], COLORS.grid, 1);
    line(ctx, cam, [cx - half, cy + o, 0], [cx + half, cy + o, 0], COLORS.grid, 1);
  }
  const names = ['X', 'Y', 'Z'];
  for (let k = 0; k < 3; ++k) {
    const tip = [0, 0, 0];
    tip[k] = 500;
    line(ctx, cam, [0, 0, 0], tip, COLORS.axes[k], 2);
    label(ctx, cam, tip, names[k], COLORS.axes[k]);
  }
}

// A small axes gizmo in the corner showing the lab directions from the current view.
export function drawGizmo(ctx, cam, x, y, size) {
  const names = ['X', 'Y', 'Z'];
  for (let k = 0; k < 3; ++k) {
    const e = [0, 0, 0];
    e[k] = 1;
    const sx = dot(e, cam.right);
    const sy = dot(e, cam.up);
    ctx.strokeStyle = COLORS.axes[k];
    ctx.lineWidth = 2;
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.moveTo(x, y);
    ctx.lineTo(x + sx * size, y - sy * size);
    ctx.stroke();
    ctx.fillStyle = COLORS.axes[k];
    ctx.font = '11px sans-serif';
    ctx.fillText(names[k], x + sx * size * 1.15 - 3, y - sy * size * 1.15 + 4);
  }
}

// The points of the figure (lab coordinates; null when not streamed this frame).
export function figurePoints(k) {
  const seg = k.segments;
  const origin = (name) => (seg[name] ? seg[name].origin : null);
  const j = k.joints;
  return {
    TRXO: origin('Thorax'),
    HEDO: origin('Head'),
    LSJC: j.LSJC ?? origin('LClavicle'),
    RSJC: j.RSJC ?? origin('RClavicle'),
    LEJC: j.LEJC ?? origin('LHumerus'),
    REJC: j.REJC ?? origin('RHumerus'),
    LWJC: j.LWJC ?? origin('LRadius'),
    RWJC: j.RWJC ?? origin('RRadius'),
    LHO: origin('LHand'),
    RHO: origin('RHand'),
  };
}

// Draws one frame's figure (and its floor shadow, segment axes, raw markers). Returns
// what was drawn: screen and lab positions of the points, their bounding box and centroid.
export function drawFigure(ctx, cam, k, { showAxes = true, markers = null } = {}) {
  const p = figurePoints(k);
  const seg = k.segments;
  const bones = [
    ['TRXO', 'LSJC', COLORS.left], ['LSJC', 'LEJC', COLORS.left], ['LEJC', 'LWJC', COLORS.left],
    ['LWJC', 'LHO', COLORS.left],
    ['TRXO', 'RSJC', COLORS.right], ['RSJC', 'REJC', COLORS.right], ['REJC', 'RWJC', COLORS.right],
    ['RWJC', 'RHO', COLORS.right],
  ];
  const head = seg.Head;
  const thorax = seg.Thorax;
  const headCentre = head ? sub(head.origin, scale(head.axes[0], HEAD_RADIUS_MM)) : null;
  const neckBase = headCentre ? sub(headCentre, scale(head.axes[2], HEAD_RADIUS_MM)) : null;
  const trunkEnd = thorax ? sub(thorax.origin, scale(thorax.axes[2], TRUNK_LENGTH_MM)) : null;

  // Shadow on the floor first, so the figure draws over it.
  const flat = (q) => (q ? [q[0], q[1], 0] : null);
  for (const [a, b] of bones) line(ctx, cam, flat(p[a]), flat(p[b]), COLORS.shadow, 4);
  line(ctx, cam, flat(p.TRXO), flat(neckBase), COLORS.shadow, 4);

  if (markers) {
    for (const m of Object.values(markers)) dotAt(ctx, cam, m, COLORS.marker, 2.5);
  }

  line(ctx, cam, p.TRXO, trunkEnd, COLORS.centre, 3, [8, 6]);
  line(ctx, cam, p.TRXO, neckBase, COLORS.centre, 3);
  if (head) {
    const [hx, hy] = head.axes;
    sphere(ctx, cam, headCentre, HEAD_RADIUS_MM, 'rgba(232,232,240,0.12)', COLORS.centre);
    circle(ctx, cam, headCentre, hx, hy, HEAD_RADIUS_MM, 'rgba(232,232,240,0.55)', 1); // X-Y plane
    line(ctx, cam, head.origin, add(head.origin, scale(hx, 45)), COLORS.centre, 3); // facing
  }
  for (const [a, b, color] of bones) line(ctx, cam, p[a], p[b], color, 4);
  for (const side of ['L', 'R']) {
    const hand = seg[`${side}Hand`];
    if (hand) {
      const across = scale(hand.axes[1], 35);
      line(ctx, cam, sub(hand.origin, across), add(hand.origin, across),
        side === 'L' ? COLORS.left : COLORS.right, 3);
    }
  }
  if (showAxes) {
    for (const s of Object.values(seg)) {
      if (!s) continue;
      for (let k3 = 0; k3 < 3; ++k3) {
        line(ctx, cam, s.origin, add(s.origin, scale(s.axes[k3], AXIS_LENGTH_MM)), COLORS.axes[k3], 1.5);
      }
    }
  }

  const drawn = { screen: {}, lab: {}, count: 0, bbox: null, centroid: null };
  let minX = Infinity;
  let minY = Infinity;
  let maxX = -Infinity;
  let maxY = -Infinity;
  let sx = 0;
  let sy = 0;
  for (const [name, q] of Object.entries(p)) {
    const color = name.startsWith('L') ? COLORS.left : name.startsWith('R') ? COLORS.right : COLORS.centre;
    const s = dotAt(ctx, cam, q, color, 5);
    if (!s) continue;
    ctx.strokeStyle = '#101018';
    ctx.lineWidth = 1.5;
    ctx.stroke();
    drawn.screen[name] = [Math.round(s[0] * 10) / 10, Math.round(s[1] * 10) / 10];
    drawn.lab[name] = q;
    ++drawn.count;
    minX = Math.min(minX, s[0]);
    minY = Math.min(minY, s[1]);
    maxX = Math.max(maxX, s[0]);
    maxY = Math.max(maxY, s[1]);
    sx += s[0];
    sy += s[1];
  }
  if (drawn.count) {
    drawn.bbox = [minX, minY, maxX, maxY].map((v) => Math.round(v));
    drawn.centroid = [sx / drawn.count, sy / drawn.count].map((v) => Math.round(v * 10) / 10);
  }
  return drawn;
}

// Centroid of the figure's points in the lab, or null when none is present.
export function labCentroid(k) {
  const pts = Object.values(figurePoints(k)).filter((q) => q);
  if (!pts.length) return null;
  return scale(pts.reduce(add, [0, 0, 0]), 1 / pts.length);
}

// Yaw that looks at the subject from 40° to its right-front, from the thorax X axis.
export function frontYaw(k) {
  const t = k.segments.Thorax;
  if (!t) return null;
  const x = t.axes[0];
  if (Math.hypot(x[0], x[1]) < 1e-6) return null;
  return Math.atan2(x[1], x[0]) - (40 * Math.PI) / 180;
}
