// Subject state fed by the server's messages: the newest kinematics frame of each subject
// (for the figure), a bounded ring of every frame's angles (for the plots), rates,
// latencies and drop counters. Plain data; the page's only thread touches it.

import { ANGLE_NAMES, JOINT_NAMES, SEGMENT_NAMES } from './names.js';
import { parseFeedback, parseTargets } from './feedback.js';

export { ANGLE_NAMES, JOINT_NAMES, SEGMENT_NAMES };
export const CHANNELS = ANGLE_NAMES.length * 3;
export const RING_CAPACITY = 8192;
// The longest plot window (s): a full ring whose oldest sample is newer than this doubles,
// so the buffer ends up sized by the stream's rate x the window (up to MAX_RING_CAPACITY).
export const MAX_WINDOW_S = 60;
export const MAX_RING_CAPACITY = 1 << 17;

// [x, y, z] when v is an array of three finite numbers, else null (occluded, not computed).
export function vec3(v) {
  if (!Array.isArray(v) || v.length !== 3) return null;
  const [x, y, z] = v;
  return Number.isFinite(x) && Number.isFinite(y) && Number.isFinite(z) ? [x, y, z] : null;
}

function segment(s) {
  if (!s || typeof s !== 'object') return null;
  const origin = vec3(s.origin);
  const axes = Array.isArray(s.axes) && s.axes.length === 3 ? s.axes.map(vec3) : null;
  if (!origin || !axes || axes.some((a) => a === null)) return null;
  return { origin, axes };
}

function finiteOrNull(x) {
  return typeof x === 'number' && Number.isFinite(x) ? x : null;
}

// The validated content of one kinematics message: every unusable value becomes null.
export function parseKinematics(msg) {
  const joints = {};
  const segments = {};
  const src = (o) => (o && typeof o === 'object' ? o : {});
  for (const name of JOINT_NAMES) joints[name] = vec3(src(msg.joints)[name]);
  for (const name of SEGMENT_NAMES) segments[name] = segment(src(msg.segments)[name]);
  return {
    frame: finiteOrNull(msg.frame),
    time: finiteOrNull(msg.time),
    state: typeof msg.state === 'string' ? msg.state : null,
    progression: typeof msg.progression === 'string' ? msg.progression : null,
    latencyUs: finiteOrNull(msg.latency_us),
    joints,
    segments,
    angles: src(msg.angles),
  };
}

// Fixed-capacity ring of (time, CHANNELS floats); NaN marks a null value. Oldest samples
// are overwritten once it is full.
export class Ring {
  constructor(capacity = RING_CAPACITY, channels = CHANNELS) {
    this.capacity = capacity;
    this.channels = channels;
    this.t = new Float64Array(capacity);
    this.v = new Float32Array(capacity * channels).fill(NaN);
    this.head = 0; // next write slot
    this.length = 0;
  }

  clear() {
    this.head = 0;
    this.length = 0;
  }

  // A larger ring with the same samples, oldest first.
  resize(capacity) {
    const t = new Float64Array(capacity);
    const v = new Float32Array(capacity * this.channels).fill(NaN);
    const n = Math.min(this.length, capacity);
    for (let i = 0; i < n; ++i) {
      const s = this.slot(this.length - n + i);
      t[i] = this.t[s];
      v.set(this.v.subarray(s * this.channels, (s + 1) * this.channels), i * this.channels);
    }
    this.capacity = capacity;
    this.t = t;
    this.v = v;
    this.length = n;
    this.head = n % capacity;
  }

  // Slot of the i-th oldest sample (0 <= i < length).
  slot(i) {
    return (this.head - this.length + i + this.capacity) % this.capacity;
  }

  lastTime() {
    return this.length ? this.t[this.slot(this.length - 1)] : NaN;
  }

  push(t, angles) {
    const s = this.head;
    this.t[s] = t;
    const base = s * this.channels;
    for (let a = 0; a < ANGLE_NAMES.length; ++a) {
      // A null angle, or a null component of one, is stored as NaN: a gap in the plot.
      const raw = angles[ANGLE_NAMES[a]];
      const ok = Array.isArray(raw) && raw.length === 3;
      for (let c = 0; c < 3; ++c) {
        const x = ok ? raw[c] : NaN;
        this.v[base + a * 3 + c] = typeof x === 'number' && Number.isFinite(x) ? x : NaN;
      }
    }
    this.head = (s + 1) % this.capacity;
    if (this.length < this.capacity) ++this.length;
  }

  value(slot, channel) {
    return this.v[slot * this.channels + channel];
  }
}

// Arrival times and latencies over a sliding window, for the computed rate.
class RateMeter {
  constructor(windowMs = 1000, capacity = 4096) {
    this.windowMs = windowMs;
    this.times = new Float64Array(capacity);
    this.latencies = new Float64Array(capacity);
    this.head = 0;
    this.length = 0;
  }

  add(nowMs, latencyUs) {
    this.times[this.head] = nowMs;
    this.latencies[this.head] = latencyUs ?? NaN;
    this.head = (this.head + 1) % this.times.length;
    if (this.length < this.times.length) ++this.length;
  }

  // {rateHz, latencyMeanUs, latencyMaxUs} over the window ending at nowMs.
  summary(nowMs) {
    const cap = this.times.length;
    let n = 0;
    let first = NaN;
    let last = NaN;
    let sum = 0;
    let count = 0;
    let max = -Infinity;
    for (let i = 0; i < this.length; ++i) {
      const s = (this.head - 1 - i + cap) % cap;
      const t = this.times[s];
      if (nowMs - t > this.windowMs) break;
      if (n === 0) last = t;
      first = t;
      ++n;
      const l = this.latencies[s];
      if (Number.isFinite(l)) {
        sum += l;
        ++count;
        if (l > max) max = l;
      }
    }
    let rateHz = 0;
    if (n >= 2 && last > first) rateHz = ((n - 1) * 1000) / (last - first);
    else if (n === 1) rateHz = 1000 / this.windowMs;
    return {
      rateHz,
      latencyMeanUs: count ? sum / count : null,
      latencyMaxUs: count ? max : null,
    };
  }
}

const NO_OUTPUTS = new Set();

export class Subject {
  constructor(name) {
    this.name = name;
    this.frames = 0;
    this.latest = null; // parsed newest kinematics frame
    this.calibration = null; // the newest calibration message
    this.markers = null; // the newest raw marker frame, when subscribed to "markers"
    this.ring = new Ring();
    this.meter = new RateMeter();
    this.sequences = 0; // times the plot buffer restarted (time went backwards)
    this.lastArrivalMs = NaN; // performance.now() when the newest frame arrived
    this.targets = []; // the newest targets message's (feedback.js parseTargets)
    this.feedback = new Map(); // the newest frame's verdicts (feedback.js parseFeedback)
    this.smoothed = null; // the newest frame's "smoothed" flag (null: smoothing off)
    this.filled = []; // markers the server filled in the newest frame
    this.filledOutputs = NO_OUTPUTS; // the outputs computed from them (Set of names)
  }

  addKinematics(msg, nowMs) {
    const k = parseKinematics(msg);
    this.latest = k;
    ++this.frames;
    this.lastArrivalMs = nowMs;
    this.meter.add(nowMs, k.latencyUs);
    const t = k.time ?? nowMs / 1000;
    const prev = this.ring.lastTime();
    if (Number.isFinite(prev) && t < prev) {
      // A new take, a loop or a reset: start the plot over rather than draw backwards.
      this.ring.clear();
      ++this.sequences;
    }
    if (this.ring.length === this.ring.capacity && this.ring.capacity < MAX_RING_CAPACITY
        && t - this.ring.t[this.ring.slot(0)] < MAX_WINDOW_S) {
      this.ring.resize(this.ring.capacity * 2);
    }
    this.ring.push(t, k.angles);
    this.feedback = parseFeedback(msg.feedback);
    this.smoothed = typeof msg.smoothed === 'boolean' ? msg.smoothed : null;
    this.filled = Array.isArray(msg.filled?.markers) ? msg.filled.markers : [];
    const outputs = msg.filled?.outputs;
    this.filledOutputs = Array.isArray(outputs) && outputs.length ? new Set(outputs) : NO_OUTPUTS;
  }
}

export class Store {
  constructor() {
    this.subjects = new Map();
    this.kinematics = 0;
    this.messages = 0;
    this.badMessages = 0;
    this.dropped = { count: 0, total: 0, reports: 0 };
    this.errors = [];
    this.subscribed = null;
    this.firstStreaming = null; // name of the first subject that streamed kinematics
  }

  subject(name) {
    let s = this.subjects.get(name);
    if (!s) {
      s = new Subject(name);
      this.subjects.set(name, s);
    }
    return s;
  }

  // Dispatches one server message (a parsed JSON value). Unknown types are skipped.
  handle(msg, nowMs) {
    ++this.messages;
    if (!msg || typeof msg !== 'object' || Array.isArray(msg)) {
      ++this.badMessages;
      return;
    }
    const name = typeof msg.subject === 'string' ? msg.subject : null;
    switch (msg.type) {
      case 'kinematics':
        if (!name) {
          ++this.badMessages;
          return;
        }
        this.subject(name).addKinematics(msg, nowMs);
        ++this.kinematics;
        if (this.firstStreaming === null) this.firstStreaming = name;
        break;
      case 'calibration':
        if (name) this.subject(name).calibration = msg;
        break;
      case 'targets':
        if (name) this.subject(name).targets = parseTargets(msg);
        break;
      case 'markers':
        if (name) {
          const s = this.subject(name);
          s.markers = {};
          for (const [m, p] of Object.entries(msg.markers || {})) s.markers[m] = vec3(p);
        }
        break;
      case 'dropped':
        this.dropped.count += finiteOrNull(msg.count) ?? 0;
        this.dropped.total = finiteOrNull(msg.total) ?? this.dropped.total;
        ++this.dropped.reports;
        break;
      case 'subscribed':
        this.subscribed = msg;
        break;
      case 'error':
        this.errors.push(String(msg.error ?? 'unknown error'));
        if (this.errors.length > 20) this.errors.shift();
        break;
      default:
        break;
    }
  }
}
