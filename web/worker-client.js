// The main thread's side of the worker protocol (messages.js): spawns the module worker, sends typed
// requests, turns `done` / `error` replies into settled promises and hands events to a callback. Cancel is
// terminate + respawn: pending requests reject with a CancelledError and nothing from the old worker is
// delivered afterwards.

import { EVENT } from './messages.js';

export class CancelledError extends Error {
  constructor() {
    super('cancelled');
    this.name = 'CancelledError';
  }
}

export class WorkerClient {
  /**
   * @param {URL | string} url the worker script (a module)
   * @param {(event: object) => void} onEvent progress / model / example / reconstruction events, and
   *   { type: 'error', id: null, message } for errors outside any request
   */
  constructor(url, onEvent) {
    this.url = url;
    this.onEvent = onEvent;
    this.worker = null;
    this.nextId = 1;
    /** @type {Map<number, { resolve: Function, reject: Function }>} */
    this.pending = new Map();
    /** How many workers were started (1 for the first). */
    this.generation = 0;
  }

  /** Starts a worker (terminating the current one, if any). */
  spawn() {
    this.terminate();
    const worker = new Worker(this.url, { type: 'module' });
    this.generation += 1;
    this.worker = worker;
    worker.addEventListener('message', (e) => {
      if (this.worker === worker) this.#receive(e.data);
    });
    worker.addEventListener('error', (e) => {
      if (this.worker !== worker) return;
      e.preventDefault();
      const message = e.message ? e.message.replace(/^Uncaught (Error: )?/, '') : 'the worker script (worker.js) could not be started';
      this.#failAll(new Error(message));
      this.onEvent({ type: EVENT.error, id: null, message });
    });
    worker.addEventListener('messageerror', () => {
      if (this.worker === worker) this.onEvent({ type: EVENT.error, id: null, message: 'a message from the worker could not be read' });
    });
  }

  /** Stops the worker at once; its pending requests reject with CancelledError. */
  terminate() {
    if (!this.worker) return;
    this.worker.terminate();
    this.worker = null;
    this.#failAll(new CancelledError());
  }

  /** Whether any request is waiting for its reply. */
  get busy() {
    return this.pending.size > 0;
  }

  /**
   * Sends a request; resolves with `done.result`, rejects with an Error carrying the worker's message.
   * @param {string} type one of messages.js REQUEST
   * @param {object} payload
   * @param {Transferable[]} transfer buffers given to the worker
   */
  call(type, payload = {}, transfer = []) {
    if (!this.worker) return Promise.reject(new Error('the worker is not running'));
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      this.worker.postMessage({ ...payload, type, id }, transfer);
    });
  }

  /** Posts a message that wants no reply (e.g. REQUEST.recycle); nothing happens without a worker. */
  send(type, payload = {}, transfer = []) {
    this.worker?.postMessage({ ...payload, type }, transfer);
  }

  #failAll(error) {
    const pending = [...this.pending.values()];
    this.pending.clear();
    for (const p of pending) p.reject(error);
  }

  #receive(message) {
    if (message.type === EVENT.done || (message.type === EVENT.error && message.id !== null)) {
      const p = this.pending.get(message.id);
      if (!p) return;
      this.pending.delete(message.id);
      if (message.type === EVENT.done) p.resolve(message.result);
      else p.reject(new Error(message.message));
      return;
    }
    this.onEvent(message);
  }
}
