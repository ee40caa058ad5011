// The biofeedback display: wires the WebSocket, the subject store, the 3D figure and the
// plots. Incoming messages only update the store; one requestAnimationFrame loop draws the
// newest frame of the selected subject and the plots, independent of the incoming rate.
// URL options: ?subject=NAME (start on it), ?ws=URL (another server),
// ?plots=Elbow.0,Shoulder.1 (panels), ?window=10 (seconds), ?markers=1 (also draw the raw
// markers: subscribes to the "markers" part), ?rate=60 (display rate: the server sends at
// most that many frames a second, max_rate_hz; by default 120 once a stream comes faster
// than 300 Hz for 1 s, so a 1 kHz one is not parsed frame by frame; ?rate=full: every frame; the cues
// still show the server's verdicts, computed on every frame), ?cues=1 (cues only), ?sound=1.

import { Store } from './store.js';
import { Connection, defaultUrl } from './connection.js';
import {
  Camera, drawLab, drawFigure, drawGizmo, labCentroid, frontYaw, fitCanvas,
} from './figure.js';
import { PlotPanel, DEFAULT_PLOTS, COMPONENTS } from './plots.js';
import { ApiPoller, httpBase } from './api.js';
import { Beeper, CueBoard, TargetPanel, bandsFor } from './feedback.js';

const params = new URLSearchParams(window.location.search);
const $ = (id) => document.getElementById(id);
const store = new Store();
const camera = new Camera();

const view = {
  selected: params.get('subject'),
  userChose: params.has('subject'),
  cameraFor: null, // subject the camera was last aimed at
  userMoved: false,
  subjectsShown: '',
  displayFrames: 0,
  fpsTimes: [],
  lastStatusText: 0,
  drawn: null,
  drawnFrame: null,
  connState: 'closed',
};

// -- connection ------------------------------------------------------------------------
const wantMarkers = params.get('markers') === '1';
// Display rate: ?rate=N caps at once; by default the page takes every frame until a stream
// comes faster than AUTO_CAP_ABOVE_HZ, then resubscribes at DEFAULT_DISPLAY_RATE_HZ (the
// server thins by arrival time, so a cap would also thin a 100 Hz stream's bunched frames).
const DEFAULT_DISPLAY_RATE_HZ = 120;
const AUTO_CAP_ABOVE_HZ = 300;
const AUTO_CAP_READINGS = 5;  // consecutive status readings (200 ms apart): not one burst
const rateParam = params.get('rate');
const autoCap = rateParam === null;
const displayRateHz = Number(rateParam) > 0 ? Number(rateParam) : 0;
const subscribe = wantMarkers || displayRateHz ? { type: 'subscribe' } : null;
if (wantMarkers) subscribe.parts = ['joints', 'segments', 'angles', 'markers'];
if (displayRateHz) subscribe.max_rate_hz = displayRateHz;
view.displayRateHz = displayRateHz || null;
// Called with the selected subject's incoming rate; once capped, stays capped (reconnects too).
function capDisplayRate(rateHz) {
  if (!autoCap || view.displayRateHz) return;
  view.fastReadings = rateHz > AUTO_CAP_ABOVE_HZ ? (view.fastReadings || 0) + 1 : 0;
  if (view.fastReadings < AUTO_CAP_READINGS) return;
  view.displayRateHz = DEFAULT_DISPLAY_RATE_HZ;
  connection.subscribe = { ...(subscribe || { type: 'subscribe' }), max_rate_hz: DEFAULT_DISPLAY_RATE_HZ };
  if (connection.ws && connection.state === 'open') connection.ws.send(JSON.stringify(connection.subscribe));
}
const connection = new Connection(params.get('ws') || defaultUrl(), {
  onMessage: (msg, now) => store.handle(msg, now),
  onBadMessage: (text) => {
    ++store.badMessages;
    store.errors.push(`unreadable message: ${text}`);
    if (store.errors.length > 20) store.errors.shift();
  },
  onState: (state) => {
    view.connState = state;
  },
  subscribe,
});

const api = new ApiPoller(httpBase(connection.url), 2000, params.get('token'));

// -- biofeedback: cues, sound, the therapist panel, cues-only mode ----------------------
const beeper = new Beeper();
const cues = new CueBoard($('cues'), beeper);
const targetPanel = new TargetPanel(
  { form: $('target-form'), list: $('target-list'), status: $('target-status') },
  httpBase(connection.url), () => view.selected,
);
$('sound').addEventListener('change', (e) => beeper.enable(e.target.checked));
if (params.get('sound') === '1') {
  $('sound').checked = true;
  beeper.enable(true);
}
function setCuesOnly(on) {
  document.body.classList.toggle('cues-only', on);
  if (on && document.documentElement.requestFullscreen && !document.fullscreenElement) {
    document.documentElement.requestFullscreen().catch(() => {});
  }
}
$('cuesonly').addEventListener('click', () => setCuesOnly(true));
document.addEventListener('keydown', (e) => {
  if (e.key === 'Escape') setCuesOnly(false);
});
document.addEventListener('fullscreenchange', () => {
  if (!document.fullscreenElement) document.body.classList.remove('cues-only');
});
if (params.get('cues') === '1') document.body.classList.add('cues-only');

// -- controls --------------------------------------------------------------------------
const subjectSelect = $('subject');
subjectSelect.addEventListener('change', () => {
  view.selected = subjectSelect.value;
  view.userChose = true;
});

function subjectNames() {
  const names = new Set([...store.subjects.keys(), ...api.subjects.keys()]);
  if (view.selected) names.add(view.selected);
  return [...names].sort();
}

function refreshSubjects() {
  const names = subjectNames();
  const key = names.map((n) => `${n}:${store.subjects.has(n)}`).join(',');
  if (key === view.subjectsShown) return;
  view.subjectsShown = key;
  subjectSelect.replaceChildren(...names.map((n) => {
    const o = document.createElement('option');
    o.value = n;
    o.textContent = store.subjects.has(n) ? n : `${n} (not streaming)`;
    return o;
  }));
  if (view.selected) subjectSelect.value = view.selected;
}

const plotsEl = $('plots');
const plotChoices = (params.get('plots') || DEFAULT_PLOTS.join(','))
  .split(',')
  .filter((c) => /^[A-Za-z]+\.[0-2]$/.test(c) && c.split('.')[0] in COMPONENTS);
const panels = (plotChoices.length ? plotChoices : DEFAULT_PLOTS).map((c) => new PlotPanel(plotsEl, c));
const windowSelect = $('window');
if (params.has('window')) windowSelect.value = params.get('window');
if (!windowSelect.value) windowSelect.value = '10';
const showAxes = $('axes');

// -- camera interaction (mouse and touch through pointer events) --------------------------
const canvas = $('figure');
const pointers = new Map();
let pinchDistance = null;
canvas.addEventListener('pointerdown', (e) => {
  canvas.setPointerCapture(e.pointerId);
  pointers.set(e.pointerId, [e.clientX, e.clientY]);
  pinchDistance = null;
});
canvas.addEventListener('pointermove', (e) => {
  const prev = pointers.get(e.pointerId);
  if (!prev) return;
  const cur = [e.clientX, e.clientY];
  pointers.set(e.pointerId, cur);
  if (pointers.size === 1) {
    camera.orbit(cur[0] - prev[0], cur[1] - prev[1]);
    view.userMoved = true;
  } else if (pointers.size === 2) {
    const [a, b] = [...pointers.values()];
    const d = Math.hypot(a[0] - b[0], a[1] - b[1]);
    if (pinchDistance) camera.zoom(pinchDistance / d);
    pinchDistance = d;
  }
});
const release = (e) => {
  pointers.delete(e.pointerId);
  pinchDistance = null;
};
canvas.addEventListener('pointerup', release);
canvas.addEventListener('pointercancel', release);
canvas.addEventListener('wheel', (e) => {
  e.preventDefault();
  camera.zoom(Math.exp(e.deltaY * 0.001));
}, { passive: false });
canvas.addEventListener('dblclick', () => {
  view.cameraFor = null; // re-aim at the subject's front on the next frame
  view.userMoved = false;
  camera.resetView();
});

// -- drawing ---------------------------------------------------------------------------
// Until the viewer chooses, the view follows the first subject that streams, and moves
// on to another streaming subject once that one has been silent for 3 s.
function selectedSubject(nowMs) {
  if (!view.userChose) {
    const current = view.selected ? store.subjects.get(view.selected) : null;
    if (!current && store.firstStreaming) {
      view.selected = store.firstStreaming;
    } else if (current && !(nowMs - current.lastArrivalMs <= 3000)) {
      for (const s of store.subjects.values()) {
        if (nowMs - s.lastArrivalMs < 1000) {
          view.selected = s.name;
          break;
        }
      }
    }
  }
  return view.selected ? store.subjects.get(view.selected) ?? null : null;
}

function drawScene(subject, nowMs, dtS) {
  const dpr = window.devicePixelRatio || 1;
  const { ctx, W, H } = fitCanvas(canvas, dpr);
  ctx.fillStyle = '#14161f';
  ctx.fillRect(0, 0, W, H);
  camera.width = W;
  camera.height = H;

  const k = subject?.latest ?? null;
  const centre = k ? labCentroid(k) : null;
  if (k && view.cameraFor !== subject.name && centre) {
    // First frame of this subject: look at it from its front, snap the target.
    camera.target = centre;
    const yaw = frontYaw(k);
    if (yaw !== null && !view.userMoved) camera.yaw = yaw;
    view.cameraFor = subject.name;
  } else if (centre && $('follow').checked) {
    const a = Math.min(1, dtS * 4);
    camera.target = camera.target.map((v, i) => v + (centre[i] - v) * a);
    // Until the viewer rotates the view, keep turning slowly to face the subject's front.
    const yaw = view.userMoved ? null : frontYaw(k);
    if (yaw !== null) {
      const turn = Math.atan2(Math.sin(yaw - camera.yaw), Math.cos(yaw - camera.yaw));
      camera.yaw += turn * Math.min(1, dtS * 1.5);
    }
  }
  camera.update();
  drawLab(ctx, camera);
  view.drawn = null;
  if (k) {
    view.drawn = drawFigure(ctx, camera, k, { showAxes: showAxes.checked, markers: subject.markers });
    view.drawnFrame = k.frame;
  }
  drawGizmo(ctx, camera, 40, H - 40, 26);

  ctx.fillStyle = '#c8ccd8';
  ctx.font = '14px sans-serif';
  if (view.connState !== 'open' && !k) {
    ctx.fillText(`Connecting to ${connection.url}…`, 16, 26);
  } else if (!subject && !view.selected) {
    ctx.fillText('Waiting for a subject to stream…', 16, 26);
  } else if (!k) {
    ctx.fillText(`${view.selected}: no kinematics yet`, 16, 26);
  } else if (nowMs - subject.lastArrivalMs > 1500) {
    ctx.fillText(`${subject.name}: no frame for ${((nowMs - subject.lastArrivalMs) / 1000).toFixed(0)} s`, 16, 26);
  } else if (view.drawn && view.drawn.count === 0) {
    ctx.fillText(`${subject.name}: no joint computable in this frame`, 16, 26);
  }
}

// Fixed decimals, never "-0" (a value that rounds to zero shows as 0; `|| 0` turns -0 into 0).
const fmtNum = (v, digits = 0) => (v === null || v === undefined || !Number.isFinite(v)
  ? '—' : (Math.round(v * 10 ** digits) / 10 ** digits || 0).toFixed(digits));

function updateStatusText(subject, nowMs) {
  const k = subject?.latest;
  const sum = subject ? subject.meter.summary(nowMs) : null;
  if (sum) capDisplayRate(sum.rateHz);
  const cal = subject?.calibration;
  const fps = view.fpsTimes.length > 1
    ? ((view.fpsTimes.length - 1) * 1000) / (view.fpsTimes[view.fpsTimes.length - 1] - view.fpsTimes[0]) : 0;
  const set = (id, text) => {
    const el = $(id);
    if (el.textContent !== text) el.textContent = text;
  };
  set('conn', view.connState === 'open' ? 'connected'
    : `${view.connState}${connection.reconnects ? ` (retry ${connection.reconnects})` : ''}`);
  $('conn').className = `badge ${view.connState}`;
  set('state', k?.state ?? '—');
  set('progression', k?.progression ?? (cal?.progression ?? '—'));
  set('frame', k?.frame === null || k?.frame === undefined ? '—' : String(k.frame));
  set('rate', sum ? `${fmtNum(sum.rateHz, 1)} Hz` : '—');
  set('fps', `${fmtNum(fps, 0)} fps`);
  set('latency', sum && sum.latencyMeanUs !== null
    ? `${fmtNum(k?.latencyUs)} µs (mean ${fmtNum(sum.latencyMeanUs)}, max ${fmtNum(sum.latencyMaxUs)})` : '—');
  set('dropped', `${store.dropped.total}`);
  const c = view.selected ? api.counters.get(view.selected) : null;
  set('serverdrops', c ? `late ${c.late ?? '—'} · lost ${c.lost ?? '—'} · invalid ${c.invalid ?? '—'}` : '—');
  set('headoffset', cal && Number.isFinite(cal.head_offset_rad)
    ? `${fmtNum(cal.head_offset_rad, 4)} rad${cal.head_offset_applied ? ' (applied)' : ''}` : '—');
  set('errors', store.errors.length ? store.errors[store.errors.length - 1] : '');
  showCalibrationWarnings(cal);
}

// The locked calibration's quality warnings (code and sentence), shown until the next
// calibration message replaces them.
function calibrationWarnings(cal) {
  const w = cal?.locked ? cal?.quality?.warnings : null;
  return Array.isArray(w) ? w.filter((x) => x && typeof x.code === 'string') : [];
}

function showCalibrationWarnings(cal) {
  const warnings = calibrationWarnings(cal);
  const q = cal?.locked ? cal?.quality : null;
  const summary = !q ? '—' : `${q.frames_used ?? '?'} frames, ${warnings.length
    ? `${warnings.length} warning${warnings.length === 1 ? '' : 's'}` : 'no warnings'}`;
  const el = $('calquality');
  if (el.textContent !== summary) el.textContent = summary;
  const list = $('calwarnings');
  const key = JSON.stringify(warnings);
  if (list.dataset.key === key) return;
  list.dataset.key = key;
  list.replaceChildren(...warnings.map((w) => {
    const li = document.createElement('li');
    const code = document.createElement('code');
    code.textContent = w.code;
    li.append(code, `: ${typeof w.message === 'string' ? w.message : ''}`);
    return li;
  }));
  list.hidden = warnings.length === 0;
}

function publishStatus(subject, plotPoints) {
  const k = subject?.latest ?? null;
  const sum = subject ? subject.meter.summary(performance.now()) : null;
  const status = {
    connected: view.connState === 'open',
    connection: view.connState,
    url: connection.url,
    connects: connection.connects,
    reconnects: connection.reconnects,
    messages: store.messages,
    badMessages: store.badMessages,
    frames: store.kinematics,
    subjects: [...store.subjects.keys()],
    subject: subject?.name ?? null,
    subjectFrames: subject?.frames ?? 0,
    lastFrame: k?.frame ?? null,
    state: k?.state ?? null,
    progression: k?.progression ?? null,
    calibrationWarnings: calibrationWarnings(subject?.calibration).map((w) => w.code),
    rateHz: sum ? sum.rateHz : 0,
    latencyUs: k?.latencyUs ?? null,
    dropped: { ...store.dropped },
    server: view.selected ? api.counters.get(view.selected) ?? null : null,
    apiPolls: api.polls,
    apiFailures: api.failures,
    errors: [...store.errors],
    displayFrames: view.displayFrames,
    drawMs: view.drawMs ?? null,
    camera: { yaw: camera.yaw, pitch: camera.pitch, distance: camera.distance, target: camera.target },
    figure: view.drawn ? {
      frame: view.drawnFrame,
      count: view.drawn.count,
      bbox: view.drawn.bbox,
      centroid: view.drawn.centroid,
      screen: view.drawn.screen,
      lab: view.drawn.lab,
    } : null,
    plot: {
      samples: subject ? subject.ring.length : 0,
      capacity: subject ? subject.ring.capacity : 0,
      points: plotPoints,
      vertices: panels.map((p) => p.vertices ?? 0),
      bands: panels.map((p) => p.bands ?? 0),
      spanS: subject && subject.ring.length
        ? subject.ring.lastTime() - subject.ring.t[subject.ring.slot(0)] : 0,
      panels: panels.map((p) => p.select.value),
    },
    targets: subject ? subject.targets.map((t) => t.name) : [],
    cues: cues.states(),
    cueLeaves: cues.leaves,
    cueFilled: cues.filledNames(),
    beeps: beeper.beeps,
    cuesOnly: document.body.classList.contains('cues-only'),
    smoothed: subject?.smoothed ?? null,
    filled: subject ? [...subject.filled] : [],
    targetRequests: targetPanel.requests,
    displayRateHz: view.displayRateHz,  // null: every frame
  };
  window.pigstreamStatus = Object.freeze(status);
}

let lastMs = performance.now();
function frame(nowMs) {
  const dtS = Math.min(0.25, (nowMs - lastMs) / 1000);
  lastMs = nowMs;
  ++view.displayFrames;
  view.fpsTimes.push(nowMs);
  while (view.fpsTimes.length > 2 && nowMs - view.fpsTimes[0] > 1000) view.fpsTimes.shift();

  const t0 = performance.now();
  refreshSubjects();
  const subject = selectedSubject(performance.now());
  if (subject && subjectSelect.value !== subject.name) subjectSelect.value = subject.name;
  drawScene(subject, nowMs, dtS);
  const dpr = window.devicePixelRatio || 1;
  const windowS = Number(windowSelect.value) || 10;
  const targets = subject ? subject.targets : [];
  const plotPoints = panels.map((p) => {
    const { joint, component } = p.choice();
    const bands = ['L', 'R'].flatMap((side) => bandsFor(targets, side, joint, component)
      .map((b) => ({ low: b.low, high: b.high, side })));
    return p.draw(subject ? subject.ring : null, windowS, dpr, bands);
  });
  cues.update(targets, subject ? subject.feedback : new Map(), subject?.filledOutputs);
  targetPanel.show(targets);
  if (nowMs - view.lastStatusText > 200) {
    view.lastStatusText = nowMs;
    updateStatusText(subject, nowMs);
  }
  // Smoothed cost of one drawn frame (figure, plots, status), for the status object.
  view.drawMs = view.drawMs === undefined ? performance.now() - t0
    : view.drawMs * 0.95 + (performance.now() - t0) * 0.05;
  publishStatus(subject, plotPoints);
  requestAnimationFrame(frame);
}

connection.start();
api.start(() => view.selected);
requestAnimationFrame(frame);
