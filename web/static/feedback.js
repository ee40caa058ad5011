// Biofeedback in the display (docs/biofeedback.md): the subject's targets (the server's
// `targets` messages), the cues (one large tile per target, coloured by the server's own
// verdict in the newest frame's `feedback`: the page never decides in band or not), an
// optional Web Audio cue when a target is left, the therapist panel (add, edit, remove
// through the control API), and the bands the plots shade.

import { ANGLE_NAMES, JOINT_NAMES } from './names.js';

// Every output a target may name: angle components and joint centres in the thorax frame.
export const OUTPUT_CHOICES = [
  ...ANGLE_NAMES.flatMap((a) => ['x', 'y', 'z'].map((c) => `${a}.${c}`)),
  ...JOINT_NAMES.flatMap((j) => ['x', 'y', 'z'].map((c) => `${j}.thorax.${c}`)),
];

const finite = (x) => (typeof x === 'number' && Number.isFinite(x) ? x : null);

// The targets of a `targets` message, validated.
export function parseTargets(msg) {
  const list = Array.isArray(msg?.targets) ? msg.targets : [];
  return list.filter((t) => t && typeof t.name === 'string' && typeof t.output === 'string')
    .map((t) => ({
      name: t.name, output: t.output, low: finite(t.low), high: finite(t.high), holdS: finite(t.hold_s),
    }));
}

// A frame's `feedback` object: name -> {inBand (true/false/null), distance, heldS, value, holdMet,
// left (the server's count of leaves, made on every frame, so one between two drawn frames counts)}.
export function parseFeedback(fb) {
  const out = new Map();
  if (!fb || typeof fb !== 'object') return out;
  for (const [name, v] of Object.entries(fb)) {
    if (!v || typeof v !== 'object') continue;
    out.set(name, {
      inBand: typeof v.in_band === 'boolean' ? v.in_band : null,
      distance: finite(v.distance),
      heldS: finite(v.held_s),
      value: finite(v.value),
      holdMet: typeof v.hold_met === 'boolean' ? v.hold_met : null,
      left: Number.isInteger(v.left) ? v.left : null,
    });
  }
  return out;
}

// The bands of `targets` on the angle `${side}${joint}Angles` component (0 x, 1 y, 2 z).
export function bandsFor(targets, side, joint, component) {
  const output = `${side}${joint}Angles.${'xyz'[component]}`;
  return (targets || []).filter((t) => t.output === output && t.low !== null && t.high !== null);
}

const fmt = (v, d = 1) => (v === null ? '—' : (Math.round(v * 10 ** d) / 10 ** d || 0).toFixed(d));
const unitOf = (output) => (output.includes('.thorax.') ? 'mm' : '°');

// A short tone through Web Audio (created on the first user gesture that enables it).
export class Beeper {
  constructor() {
    this.enabled = false;
    this.ctx = null;
    this.beeps = 0;
  }

  enable(on) {
    this.enabled = on;
    if (on && !this.ctx && typeof AudioContext !== 'undefined') this.ctx = new AudioContext();
  }

  beep(freqHz = 440, seconds = 0.15) {
    if (!this.enabled) return;
    ++this.beeps;
    if (!this.ctx) return;
    const osc = this.ctx.createOscillator();
    const gain = this.ctx.createGain();
    osc.frequency.value = freqHz;
    gain.gain.setValueAtTime(0.2, this.ctx.currentTime);
    gain.gain.exponentialRampToValueAtTime(0.001, this.ctx.currentTime + seconds);
    osc.connect(gain).connect(this.ctx.destination);
    osc.start();
    osc.stop(this.ctx.currentTime + seconds);
  }
}

// The output a target's value comes from, as `filled.outputs` names it: LElbowAngles, LWJC.
const outputOf = (target) => target.output.split('.')[0];

// One tile per target: name, value (large), band, and what to do. Colour: in band (green),
// out of band (amber, with the signed distance), no value (grey). A value the server
// computed from a gap-filled marker (the frame's `filled.outputs`) is marked "filled".

export class CueBoard {
  constructor(container, beeper) {
    this.root = container;
    this.beeper = beeper;
    this.tiles = new Map();
    this.lastInBand = new Map();
    this.lastLeft = new Map();
    this.leaves = 0;
    this.key = '';
  }

  // targets: parseTargets(); feedback: parseFeedback() of the newest frame; filledOutputs:
  // the Set of output names its `filled.outputs` lists.
  update(targets, feedback, filledOutputs = new Set()) {
    const key = targets.map((t) => `${t.name}|${t.output}|${t.low}|${t.high}|${t.holdS}`).join(',');
    if (key !== this.key) {
      this.key = key;
      this.tiles.clear();
      this.lastLeft.clear();
      this.root.replaceChildren(...targets.map((t) => {
        const tile = document.createElement('div');
        tile.className = 'cue none';
        tile.dataset.target = t.name;
        const name = document.createElement('div');
        name.className = 'cue-name';
        name.textContent = t.name;
        const value = document.createElement('div');
        value.className = 'cue-value';
        const band = document.createElement('div');
        band.className = 'cue-band';
        const u = unitOf(t.output);
        band.textContent = `${t.output}: ${fmt(t.low)}–${fmt(t.high)}${u}`;
        const hint = document.createElement('div');
        hint.className = 'cue-hint';
        tile.append(name, value, band, hint);
        this.tiles.set(t.name, { tile, value, hint, target: t });
        return tile;
      }));
      this.root.hidden = targets.length === 0;
    }
    for (const [name, { tile, value, hint, target }] of this.tiles) {
      const v = feedback.get(name);
      const state = !v || v.inBand === null ? 'none' : v.inBand ? 'in' : 'out';
      const filled = state !== 'none' && filledOutputs.has(outputOf(target));
      const cls = `cue ${state}${v?.holdMet ? ' held' : ''}${filled ? ' filled' : ''}`;
      if (tile.className !== cls) tile.className = cls;
      const u = unitOf(target.output);
      const valueText = v && v.value !== null ? `${fmt(v.value)}${u}` : '—';
      if (value.textContent !== valueText) value.textContent = valueText;
      let hintText = 'no value';
      if (state === 'in') {
        hintText = target.holdS !== null
          ? `${v.holdMet ? 'held' : 'hold'} ${fmt(v.heldS)} / ${fmt(target.holdS)} s` : 'in band';
      } else if (state === 'out') {
        hintText = v.distance > 0 ? `${fmt(v.distance)}${u} above` : `${fmt(-v.distance)}${u} below`;
      }
      if (filled) hintText += ' · from a filled marker';
      if (hint.textContent !== hintText) hint.textContent = hintText;
      // A leave is the server's: its `left` count went up since the last frame drawn (even
      // when the frames between, never drawn or never sent, went out and back in). A server
      // without the count: this page's own in-to-out change between two drawn frames.
      const count = v ? v.left : null;
      const lastCount = this.lastLeft.get(name);
      const was = this.lastInBand.get(name);
      const left = count !== null
        ? lastCount !== undefined && count > lastCount
        : was === true && state === 'out';
      if (left) {
        this.leaves += count !== null ? count - lastCount : 1;
        this.beeper?.beep();
      }
      if (count !== null) this.lastLeft.set(name, count);
      if (state !== 'none') this.lastInBand.set(name, state === 'in');
    }
  }

  // For the page's status object: the targets whose drawn value used a filled marker.
  filledNames() {
    return [...this.tiles].filter(([, { tile }]) => tile.classList.contains('filled')).map(([n]) => n);
  }

  // For the page's status object: name -> 'in' | 'out' | 'none'.
  states() {
    const out = {};
    for (const [name, { tile }] of this.tiles) out[name] = tile.className.split(' ')[1];
    return out;
  }
}

// The therapist panel: a form that PUTs one target (add or replace) and a list with
// edit and remove buttons. Every change goes through the control API; the page shows what
// the server then announces.
export class TargetPanel {
  constructor({ form, list, status }, base, currentSubject) {
    this.form = form;
    this.list = list;
    this.status = status;
    this.base = base;
    this.currentSubject = currentSubject;
    this.requests = 0;
    this.key = '';
    const output = form.elements.output;
    output.replaceChildren(...OUTPUT_CHOICES.map((o) => {
      const opt = document.createElement('option');
      opt.value = o;
      opt.textContent = o;
      return opt;
    }));
    output.value = 'LElbowAngles.x';
    form.addEventListener('submit', (e) => {
      e.preventDefault();
      this.save();
    });
  }

  say(text, bad = false) {
    this.status.textContent = text;
    this.status.classList.toggle('bad', bad);
  }

  async request(method, path, body) {
    const subject = this.currentSubject();
    if (!subject) {
      this.say('choose a subject first', true);
      return null;
    }
    ++this.requests;
    const url = `${this.base}/api/subjects/${encodeURIComponent(subject)}/targets${path}`;
    try {
      const r = await fetch(url, {
        method, headers: { 'Content-Type': 'application/json' }, body: body ? JSON.stringify(body) : undefined,
      });
      const answer = await r.json().catch(() => ({}));
      if (!r.ok) {
        this.say(answer.error || `HTTP ${r.status}`, true);
        return null;
      }
      return answer;
    } catch (err) {
      this.say(`cannot reach the server: ${err.message}`, true);
      return null;
    }
  }

  async save() {
    const f = this.form.elements;
    const name = f.name.value.trim();
    const hold = f.hold.value.trim();
    const body = {
      output: f.output.value, low: Number(f.low.value), high: Number(f.high.value),
      hold_s: hold === '' ? null : Number(hold),
    };
    const answer = await this.request('PUT', `/${encodeURIComponent(name)}`, body);
    if (answer) this.say(`target '${name}' saved`);
  }

  async remove(name) {
    const answer = await this.request('DELETE', `/${encodeURIComponent(name)}`);
    if (answer) this.say(`target '${name}' removed`);
  }

  edit(t) {
    const f = this.form.elements;
    f.name.value = t.name;
    f.output.value = t.output;
    f.low.value = t.low;
    f.high.value = t.high;
    f.hold.value = t.holdS ?? '';
  }

  show(targets) {
    const key = JSON.stringify(targets);
    if (key === this.key) return;
    this.key = key;
    this.list.replaceChildren(...targets.map((t) => {
      const li = document.createElement('li');
      const text = document.createElement('span');
      text.textContent = `${t.name}: ${t.output} ${fmt(t.low)}–${fmt(t.high)}`
        + `${t.holdS !== null ? `, hold ${fmt(t.holdS)} s` : ''}`;
      const edit = document.createElement('button');
      edit.type = 'button';
      edit.textContent = 'edit';
      edit.dataset.edit = t.name;
      edit.addEventListener('click', () => this.edit(t));
      const remove = document.createElement('button');
      remove.type = 'button';
      remove.textContent = 'remove';
      remove.dataset.remove = t.name;
      remove.addEventListener('click', () => this.remove(t.name));
      li.append(text, edit, remove);
      return li;
    }));
  }
}
