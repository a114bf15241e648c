// tf.sample requests of the TF editor, coalesced: a drag asks for the newest curve only.

/**
 * Keeps at most one tf.sample in flight: a request made while one is out replaces any waiting
 * one, so a drag asks for the newest curve only. `onSample(result, tf)` gets each answer.
 */
export class TfSampler {
  constructor(sample, onSample, onError) {
    this.sample = sample;
    this.onSample = onSample;
    this.onError = onError;
    this.waiting = null;
    this.inFlight = false;
  }

  request(tf, n) {
    this.waiting = { tf, n };
    if (!this.inFlight) this._next();
  }

  get idle() { return !this.inFlight && !this.waiting; }

  async _next() {
    const job = this.waiting;
    this.waiting = null;
    if (!job) return;
    this.inFlight = true;
    try {
      const res = await this.sample(job.tf, job.n);
      if (!this.waiting) this.onSample(res, job.tf); // a newer TF is on its way: skip this curve
    } catch (e) {
      this.onError(e);
    } finally {
      this.inFlight = false;
      this._next();
    }
  }
}
