// Scrolling angle plots: each panel draws one angle component for the left (red) and
// right (green) side from a subject's ring buffer, over the last windowS seconds of the
// stream's own time. NaN samples (null values) leave gaps, and so does a pause in the
// stream (more than MAX_JOIN_S between samples). A step of more than 180° between two
// samples (a rotation crossing ±180°) is unwrapped by 360° in the plot only: the curve
// stays continuous, the readout shows the value as received (Nexus's convention).
// Target bands (feedback.js bandsFor) are shaded in the side's colour. However many
// samples the window holds (60 s at 1 kHz: 60,000), at most one column of pixels' worth
// is drawn: each pixel column draws the min and max of its samples (peaks are kept).

import { ANGLE_NAMES } from './store.js';
import { COLORS, fitCanvas } from './figure.js';

// Joint name -> its components: the clinical name and what a positive value means, per
// side where the sides differ (docs/angles.md).
export const COMPONENTS = {
  Head: [
    { name: 'tilt (x)', plus: '+ backward' },
    { name: 'lateral tilt (y)', plus: 'L: + right · R: + left' },
    { name: 'rotation (z)', plus: 'L: + right · R: + left' },
  ],
  Thorax: [
    { name: 'tilt (x)', plus: '+ forward' },
    { name: 'lateral tilt (y)', plus: 'L: + right · R: + left' },
    { name: 'rotation (z)', plus: 'L: + right · R: + left' },
  ],
  Neck: [
    { name: 'flexion (x)', plus: '+ forward' },
    { name: 'lateral flexion (y)', plus: 'L: + left · R: + right' },
    { name: 'rotation (z)', plus: 'L: + left · R: + right' },
  ],
  Spine: [
    { name: 'flexion (x)', plus: '+ forward' },
    { name: 'lateral flexion (y)', plus: 'L: + left · R: + right' },
    { name: 'rotation (z)', plus: 'L: + left · R: + right' },
  ],
  Shoulder: [
    { name: 'flexion (x)', plus: '+ flexion' },
    { name: 'abduction (y)', plus: '+ abduction' },
    { name: 'rotation (z)', plus: '+ internal' },
  ],
  Elbow: [
    { name: 'flexion (x)', plus: '+ flexion' },
    { name: 'y (always 0)', plus: '' },
    { name: 'z (always 0)', plus: '' },
  ],
  Wrist: [
    { name: 'ulnar deviation (x)', plus: '+ ulnar' },
    { name: 'extension (y)', plus: '+ extension' },
    { name: 'rotation (z)', plus: '+ internal' },
  ],
};

// The value to plot for `v` after the plotted value `prev`: v ± 360°·k, whichever is
// nearest prev (v itself when prev is not a number).
export function unwrapDeg(prev, v) {
  if (!Number.isFinite(prev)) return v;
  return v - 360 * Math.round((v - prev) / 360);
}

const MAX_JOIN_S = 0.25;

export const DEFAULT_PLOTS = ['Elbow.0', 'Shoulder.0', 'Shoulder.1', 'Head.2'];

export function channelOf(side, joint, component) {
  const a = ANGLE_NAMES.indexOf(`${side}${joint}Angles`);
  return a < 0 ? -1 : a * 3 + component;
}

function niceStep(span) {
  const raw = span / 4;
  const p = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

export class PlotPanel {
  // container: element to fill; choice: "Joint.component" (e.g. "Elbow.0").
  constructor(container, choice, onChange = () => {}) {
    this.root = document.createElement('div');
    this.root.className = 'plot';
    const bar = document.createElement('div');
    bar.className = 'plot-bar';
    this.select = document.createElement('select');
    this.select.setAttribute('aria-label', 'angle to plot');
    for (const [joint, comps] of Object.entries(COMPONENTS)) {
      const group = document.createElement('optgroup');
      group.label = `${joint}Angles`;
      comps.forEach((c, i) => {
        const o = document.createElement('option');
        o.value = `${joint}.${i}`;
        o.textContent = `${joint} ${c.name}`;
        group.appendChild(o);
      });
      this.select.appendChild(group);
    }
    this.select.value = choice;
    this.sign = document.createElement('span');
    this.sign.className = 'sign';
    const showSign = () => {
      const { joint, component } = this.choice();
      this.sign.textContent = COMPONENTS[joint]?.[component]?.plus ?? '';
    };
    showSign();
    this.select.addEventListener('change', () => {
      showSign();
      onChange();
    });
    const readout = document.createElement('span');
    readout.className = 'readout';
    this.values = ['left', 'right'].map((cls) => {
      const span = document.createElement('span');
      span.className = cls;
      readout.appendChild(span);
      return span;
    });
    bar.append(this.select, this.sign, readout);
    this.canvas = document.createElement('canvas');
    this.root.append(bar, this.canvas);
    container.appendChild(this.root);
    this.points = 0;
  }

  choice() {
    const [joint, comp] = this.select.value.split('.');
    return { joint, component: Number(comp) };
  }

  // Draws the panel from ring (or an empty panel when ring is null); returns the number
  // of finite samples drawn.
  // bands: [{low, high, side: 'L' | 'R'}] to shade.
  draw(ring, windowS, dpr, bands = []) {
    const { ctx, W, H } = fitCanvas(this.canvas, dpr);
    ctx.clearRect(0, 0, W, H);
    const left = 44;
    const right = W - 8;
    const top = 6;
    const bottom = H - 18;
    const { joint, component } = this.choice();
    const channels = [['L', COLORS.left], ['R', COLORS.right]].map(([side, color]) => ({
      side, color, ch: channelOf(side, joint, component),
    }));

    let count = 0;
    let lo = Infinity;
    let hi = -Infinity;
    let tEnd = NaN;
    let first = 0;
    // Per side: the plotted (unwrapped) values of the samples in the window, in buffers
    // kept between frames (no per-frame allocation at 1 kHz).
    const need = ring ? ring.length : 0;
    if (!this.plotted || this.plotted[0].length < need) {
      this.plotted = [new Float64Array(need * 2 || 1), new Float64Array(need * 2 || 1)];
    }
    const plotted = this.plotted;
    if (ring && ring.length) {
      tEnd = ring.lastTime();
      // Oldest sample still inside the window (times increase within the ring).
      let a = 0;
      let b = ring.length - 1;
      while (a < b) {
        const m = (a + b) >> 1;
        if (ring.t[ring.slot(m)] < tEnd - windowS) a = m + 1;
        else b = m;
      }
      first = a;
      channels.forEach(({ ch }, c) => {
        let prev = NaN;
        for (let i = first; i < ring.length; ++i) {
          const v = ring.value(ring.slot(i), ch);
          if (!Number.isFinite(v)) {
            plotted[c][i - first] = NaN;
            continue;
          }
          prev = unwrapDeg(prev, v);
          plotted[c][i - first] = prev;
          lo = Math.min(lo, prev);
          hi = Math.max(hi, prev);
        }
      });
    }
    if (!(hi >= lo)) {
      lo = -10;
      hi = 10;
    }
    for (const b of bands) {
      lo = Math.min(lo, b.low);
      hi = Math.max(hi, b.high);
    }
    if (hi - lo < 10) {
      const mid = (hi + lo) / 2;
      lo = mid - 5;
      hi = mid + 5;
    }
    const step = niceStep(hi - lo);
    lo = Math.floor(lo / step) * step;
    hi = Math.ceil(hi / step) * step;
    const yOf = (v) => bottom - ((v - lo) / (hi - lo)) * (bottom - top);
    const xOf = (t) => right - ((tEnd - t) / windowS) * (right - left);

    // Grid and labels.
    ctx.font = '11px sans-serif';
    ctx.fillStyle = '#9aa0b4';
    ctx.strokeStyle = 'rgba(160,170,190,0.18)';
    ctx.lineWidth = 1;
    ctx.setLineDash([]);
    ctx.textAlign = 'right';
    for (let v = lo; v <= hi + step / 2; v += step) {
      const y = yOf(v);
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(right, y);
      ctx.stroke();
      ctx.fillText(`${Math.round(v * 100) / 100}°`, left - 4, y + 4);
    }
    ctx.textAlign = 'center';
    const tStep = windowS > 20 ? 5 : windowS > 8 ? 2 : 1;
    for (let s = 0; s <= windowS; s += tStep) {
      const x = right - (s / windowS) * (right - left);
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, bottom);
      ctx.stroke();
      ctx.fillText(s === 0 ? '0 s' : `-${s}`, x, H - 4);
    }
    ctx.textAlign = 'left';

    for (const b of bands) {
      ctx.fillStyle = b.side === 'L' ? 'rgba(255,90,90,0.16)' : 'rgba(76,217,123,0.16)';
      const y0 = yOf(b.high);
      ctx.fillRect(left, y0, right - left, Math.max(1, yOf(b.low) - y0));
    }
    this.bands = bands.length; // shaded in this drawing (the page's status object)

    const latest = [];
    let vertices = 0;
    if (ring && ring.length) {
      channels.forEach(({ ch, color }, c) => {
        ctx.strokeStyle = color;
        ctx.lineWidth = 1.6;
        ctx.beginPath();
        let pen = false;
        let prevT = NaN;
        let last = NaN;
        // The pixel column being gathered: its samples' min and max plotted values.
        let col = NaN;
        let cMin = 0;
        let cMax = 0;
        const flush = () => {
          if (Number.isNaN(col)) return;
          ctx.lineTo(col, yOf(cMin));
          if (cMax !== cMin) ctx.lineTo(col, yOf(cMax));
          vertices += cMax !== cMin ? 2 : 1;
          col = NaN;
        };
        for (let i = first; i < ring.length; ++i) {
          const s = ring.slot(i);
          const v = ring.value(s, ch);
          if (!Number.isFinite(v)) {
            flush();
            pen = false;
            last = NaN;
            continue;
          }
          const t = ring.t[s];
          const x = Math.round(xOf(t));
          const p = plotted[c][i - first];
          if (pen && t - prevT <= MAX_JOIN_S) {
            if (x === col) {
              cMin = Math.min(cMin, p);
              cMax = Math.max(cMax, p);
            } else {
              flush();
              col = x;
              cMin = p;
              cMax = p;
            }
          } else {
            flush();
            ctx.moveTo(x, yOf(p));
            ++vertices;
            col = x;
            cMin = p;
            cMax = p;
          }
          pen = true;
          prevT = t;
          last = v;
          ++count;
        }
        flush();
        ctx.stroke();
        latest.push(last);
      });
    }
    // One decimal, and never "-0.0" (|| 0 turns a rounded -0 into 0).
    const fmt = (v) => (Number.isFinite(v) ? `${(Math.round(v * 10) / 10 || 0).toFixed(1)}°` : '—');
    ['L', 'R'].forEach((side, i) => {
      const text = `${side} ${fmt(latest[i])}`;
      if (this.values[i].textContent !== text) this.values[i].textContent = text;
    });
    this.points = count;
    this.vertices = vertices;
    return count;
  }
}
