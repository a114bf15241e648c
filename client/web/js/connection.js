// The connection's life cycle: open the websocket, say server.hello, and when the link
// drops, retry with exponential backoff. The rest of the page sees `onOpen(rpc, hello)` for
// every (re)connection and `onLost(reason)` when one ends.

import { RpcClient, websocketUrl } from './rpc.js';

const CLIENT_NAME = 'volserve-web/1';
const RECONNECT_MIN_MS = 500;
const RECONNECT_MAX_MS = 10000;

export class Connection {
  /**
   * @param {{onOpen: (rpc: RpcClient, hello: object) => Promise<void>, onLost: (reason: string, retryMs: number) => void,
   *          onStatus: (state: 'connecting'|'open'|'closed', text: string) => void,
   *          onProtocolError: (e: Error) => void, onError: (e: Error) => void, url?: string}} handlers
   *   onError gets a failure of server.hello or of onOpen (the connection stays up).
   */
  constructor({ onOpen, onLost, onStatus, onProtocolError, onError, url = websocketUrl() }) {
    this.onOpen = onOpen;
    this.onLost = onLost;
    this.onStatus = onStatus;
    this.onProtocolError = onProtocolError;
    this.onError = onError;
    this.url = url;
    this.rpc = null;
    this.hello = null;
    this.delay = RECONNECT_MIN_MS;
    this.timer = null;
    this.connecting = false;
    this.everConnected = false;
    this.reconnects = 0;
  }

  async connect() {
    if (this.connecting) return;
    this.connecting = true;
    clearTimeout(this.timer);
    this.onStatus('connecting', 'connecting…');
    const rpc = new RpcClient(this.url);
    try {
      await rpc.connect();
    } catch (e) {
      this.connecting = false;
      this._retry(e.message);
      return;
    }
    if (this.everConnected) this.reconnects += 1;
    this.everConnected = true;
    this.rpc = rpc;
    rpc.onclose = (ev) => this._lost(ev);
    rpc.onprotocolerror = (e) => this.onProtocolError(e);
    try {
      this.hello = await rpc.call('server.hello', { client: CLIENT_NAME });
      this.onStatus('open', `connected · ${this.hello.server || 'volserve'} · protocol ${this.hello.protocol}`);
      this.delay = RECONNECT_MIN_MS;
      await this.onOpen(rpc, this.hello);
    } catch (e) {
      this.onError(e);
    } finally {
      this.connecting = false;
    }
  }

  _lost(ev) {
    this.rpc = null;
    this._retry(`connection lost (code ${ev.code}${ev.reason ? ': ' + ev.reason : ''})`);
  }

  _retry(reason) {
    const ms = this.delay;
    this.onStatus('closed', `disconnected — retrying in ${(ms / 1000).toFixed(1)} s`);
    this.onLost(reason, ms);
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.connect(), ms);
    this.delay = Math.min(RECONNECT_MAX_MS, this.delay * 2);
  }
}
