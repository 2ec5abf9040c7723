// The display protocol's bytes: msgpack maps, numpy arrays as {dtype, shape, data}, and the
// Session's rules taken from the server's /vocabulary.json (protocol/display/vocabulary.py), so
// the table of who may send what when is written once, in Python.
import { decode, encode } from "@msgpack/msgpack";

export class ProtocolError extends Error {
  constructor(code, message) {
    super(`${code}: ${message}`);
    this.code = code;
  }
}

const TYPED = {
  float32: Float32Array, float64: Float64Array, uint8: Uint8Array, uint16: Uint16Array,
  uint32: Uint32Array, int8: Int8Array, int16: Int16Array, int32: Int32Array,
  int64: BigInt64Array,
};

function halfToFloat(bytes, n) {
  const out = new Float32Array(n);
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  for (let i = 0; i < n; i++) {
    const h = view.getUint16(2 * i, true);
    const s = h & 0x8000 ? -1 : 1;
    const e = (h >> 10) & 0x1f;
    const f = h & 0x3ff;
    out[i] = e === 0 ? s * 2 ** -14 * (f / 1024)
      : e === 31 ? (f ? NaN : s * Infinity) : s * 2 ** (e - 15) * (1 + f / 1024);
  }
  return out;
}

/** A wire array as {data: a typed array (float16 widened to float32), shape}. */
export function wireArray(value, path) {
  if (!value || typeof value !== "object" || !(value.data instanceof Uint8Array)
      || !Array.isArray(value.shape)) {
    throw new ProtocolError("bad_array", `${path}: expected an array map {dtype, shape, data}`);
  }
  const n = value.shape.reduce((a, b) => a * b, 1);
  if (value.dtype === "float16") {
    if (value.data.byteLength !== 2 * n) throw new ProtocolError("bad_array", `${path}: size`);
    return { data: halfToFloat(value.data, n), shape: value.shape };
  }
  const T = TYPED[value.dtype];
  if (!T) throw new ProtocolError("bad_array", `${path}: unknown dtype ${value.dtype}`);
  if (value.data.byteLength !== n * T.BYTES_PER_ELEMENT) {
    throw new ProtocolError("bad_array", `${path}: ${value.data.byteLength} bytes for ${n}`);
  }
  // msgpack hands out views into the message: a typed array needs its own alignment
  const bytes = value.data.byteOffset % T.BYTES_PER_ELEMENT === 0 ? value.data : value.data.slice();
  let data = new T(bytes.buffer, bytes.byteOffset, n);
  if (T === BigInt64Array) data = Float64Array.from(data, Number);
  return { data, shape: value.shape };
}

/** One end of a connection (the client's), with the server's state/direction table. */
export class Session {
  constructor(side, vocabulary) {
    this.side = side;
    this.peer = side === "client" ? "server" : "client";
    this.vocabulary = vocabulary;
    this.state = "new";
    this.unknownTypes = 0;
    this.rejected = 0;
  }

  get isOpen() { return this.state === "open"; }

  allows(kind) { return this.vocabulary.may_send[this.side][this.state].includes(kind); }

  send(message) {
    this.advance(this.side, message.type);
    return encode(message);
  }

  receive(data) {
    let message;
    try {
      if (!(data instanceof ArrayBuffer || data instanceof Uint8Array)) {
        throw new ProtocolError("not_binary", "text frames are not accepted");
      }
      const bytes = data instanceof Uint8Array ? data : new Uint8Array(data);
      if (bytes.byteLength > this.vocabulary.max_message_bytes) {
        throw new ProtocolError("too_large", `${bytes.byteLength} bytes`);
      }
      try {
        message = decode(bytes);
      } catch (exc) {
        throw new ProtocolError("bad_msgpack", String(exc).slice(0, 200));
      }
      if (!message || typeof message !== "object" || Array.isArray(message)) {
        throw new ProtocolError("not_a_map", "expected a map with a 'type'");
      }
      if (typeof message.type !== "string") {
        throw new ProtocolError("missing_type", "no string 'type' key");
      }
      if (!this.vocabulary.types.all.includes(message.type)) {
        this.unknownTypes += 1; // a newer peer's message: skipped, as the Python side does
        return null;
      }
      this.advance(this.peer, message.type);
    } catch (exc) {
      this.rejected += 1;
      throw exc;
    }
    return message;
  }

  advance(sender, kind) {
    if (!this.vocabulary.types[sender].includes(kind)) {
      const other = sender === "client" ? "server" : "client";
      throw new ProtocolError("unexpected", `${kind} is a ${other} message`);
    }
    if (!this.vocabulary.may_send[sender][this.state].includes(kind)) {
      throw new ProtocolError("unexpected", `${kind} is not allowed in state ${this.state}`);
    }
    if (kind === "hello") this.state = "greeted";
    else if (kind === "welcome") this.state = "open";
  }
}
