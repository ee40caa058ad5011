// The WebSocket to the server's /ws: connects, reconnects with exponential backoff
// (0.25 s doubling to 5 s, reset once a connection opens), optionally sends a subscribe
// message first, and hands every JSON object received to onMessage.

// The page's ?token= (a server started with --token) is passed on to /ws.
export function defaultUrl(loc = window.location) {
  const scheme = loc.protocol === 'https:' ? 'wss:' : 'ws:';
  const token = new URLSearchParams(loc.search).get('token');
  return `${scheme}//${loc.host}/ws${token ? `?token=${encodeURIComponent(token)}` : ''}`;
}

export class Connection {
  // onMessage(obj, nowMs); onBadMessage(text); onState(state) with state one of
  // 'connecting', 'open', 'closed'.
  constructor(url, { onMessage, onBadMessage = () => {}, onState = () => {}, subscribe = null }) {
    this.url = url;
    this.onMessage = onMessage;
    this.onBadMessage = onBadMessage;
    this.onState = onState;
    this.subscribe = subscribe;
    this.state = 'closed';
    this.connects = 0;
    this.reconnects = 0;
    this.delayMs = 250;
    this.ws = null;
    this.timer = null;
  }

  start() {
    this.open();
  }

  setState(state) {
    this.state = state;
    this.onState(state);
  }

  open() {
    this.timer = null;
    this.setState('connecting');
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (err) {
      this.onBadMessage(`cannot open ${this.url}: ${err.message}`);
      this.retry();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      ++this.connects;
      this.delayMs = 250;
      this.setState('open');
      if (this.subscribe) ws.send(JSON.stringify(this.subscribe));
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data !== 'string') return;
      const now = performance.now();
      // One JSON object per message; tolerate several newline-separated ones.
      for (const line of ev.data.split('\n')) {
        if (!line.trim()) continue;
        let obj;
        try {
          obj = JSON.parse(line);
        } catch {
          this.onBadMessage(line.slice(0, 80));
          continue;
        }
        this.onMessage(obj, now);
      }
    };
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.setState('closed');
      this.retry();
    };
    ws.onerror = () => {}; // onclose follows and schedules the retry
  }

  retry() {
    if (this.timer) return;
    ++this.reconnects;
    const delay = this.delayMs;
    this.delayMs = Math.min(this.delayMs * 2, 5000);
    this.timer = setTimeout(() => this.open(), delay);
  }
}
