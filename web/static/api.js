// Polls the server's control API (same host as the WebSocket) every 2 s: the list of
// subjects (so subjects that exist but do not stream can be chosen) and the shown
// subject's counters (frames in, late, lost, invalid). Failures are counted and
// otherwise ignored: the display works from the WebSocket alone.

export function httpBase(wsUrl) {
  const u = new URL(wsUrl);
  u.protocol = u.protocol === 'wss:' ? 'https:' : 'http:';
  return `${u.protocol}//${u.host}`;
}

export class ApiPoller {
  // token: the server's --token (from the page's ?token=), sent as a bearer token.
  constructor(base, intervalMs = 2000, token = null) {
    this.base = base;
    this.headers = token ? { Authorization: `Bearer ${token}` } : {};
    this.intervalMs = intervalMs;
    this.subjects = new Map(); // name -> state, from GET /api/subjects
    this.counters = new Map(); // name -> counters object, from GET /api/subjects/{name}
    this.failures = 0;
    this.polls = 0;
    this.current = () => null;
  }

  async getJson(path) {
    const r = await fetch(`${this.base}${path}`, { cache: 'no-store', headers: this.headers });
    if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
    return r.json();
  }

  async poll() {
    ++this.polls;
    try {
      const list = await this.getJson('/api/subjects');
      this.subjects.clear();
      for (const s of Array.isArray(list?.subjects) ? list.subjects : []) {
        if (s && typeof s.name === 'string') this.subjects.set(s.name, String(s.state ?? ''));
      }
      const name = this.current();
      if (name && this.subjects.has(name)) {
        const detail = await this.getJson(`/api/subjects/${encodeURIComponent(name)}`);
        if (detail && typeof detail.counters === 'object') this.counters.set(name, detail.counters);
      }
    } catch {
      ++this.failures;
    }
  }

  // current(): the name of the subject shown (or null).
  start(current) {
    this.current = current;
    const tick = async () => {
      await this.poll();
      setTimeout(tick, this.intervalMs);
    };
    tick();
  }
}
