#!/usr/bin/env python3
"""A hub client written from docs/protocol.md and docs/hub.md alone.

It uses nothing of mimu but the `mimu` program: the framing, the hello, the
requests, the binary data layout and the HTTP API are coded here from the
documents, so that a document that drifts from the hub fails this test
(CTest `docs_client`). Usage: docs_client.py <path to mimu>.
"""
import http.client
import json
import math
import os
import re
import secrets
import socket
import struct
import subprocess
import sys
import tempfile
import time

HELLO, REQUEST, REPLY, ERROR, DATA = 0x01, 0x02, 0x03, 0x04, 0x10


def fail(msg):
    print(f"docs_client: FAIL: {msg}")
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)


class Conn:
    """Framing: u32 little-endian length of type + payload, then u8 type."""

    def __init__(self, port):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        self.buf = b""

    def send(self, mtype, payload):
        self.sock.sendall(struct.pack("<IB", len(payload) + 1, mtype) + payload)

    def send_json(self, mtype, obj):
        self.send(mtype, json.dumps(obj).encode())

    def _need(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                return False
            self.buf += chunk
        return True

    def recv(self):
        """(type, payload), or None once the hub has closed."""
        if not self._need(5):
            return None
        length, mtype = struct.unpack_from("<IB", self.buf)
        check(1 <= length <= 16 * 1024 * 1024, f"frame length {length} out of the documented range")
        if not self._need(4 + length):
            return None
        payload = self.buf[5 : 4 + length]
        self.buf = self.buf[4 + length :]
        return mtype, payload

    def request(self, rid, op, **fields):
        self.send_json(REQUEST, dict(id=rid, op=op, **fields))
        while True:  # data may arrive before the reply
            m = self.recv()
            check(m is not None, f"hub closed the connection instead of answering {op}")
            if m[0] == REPLY:
                r = json.loads(m[1])
                check(r.get("id") == rid and r.get("op") == op, f"reply {r} does not answer {op}")
                return r
            check(m[0] in (DATA, 0x11, 0x12), f"unexpected message type {m[0]:#x}")


def parse_data(payload):
    """The 32-byte header, then per node its 24-byte header and its values."""
    sub, stream, zero, count, tick, hub_ns, rate, lost = struct.unpack_from("<IBBHQqfI", payload)
    check(zero == 0, "byte 5 of the data header is not 0")
    size = {1: 36, 2: 36, 3: 20}[stream]
    check(len(payload) == 32 + count * (24 + size),
          f"data payload of {len(payload)} bytes, documented {32 + count * (24 + size)}")
    nodes, off = [], 32
    for _ in range(count):
        index, status, bits, counter, zero2, dev_ns, recv_ns = struct.unpack_from("<HBBHHqq", payload, off)
        check(zero2 == 0, "bytes 6-7 of a node header are not 0")
        off += 24
        if stream == 3:
            values = struct.unpack_from("<4fI", payload, off)
        else:
            values = struct.unpack_from("<9f", payload, off)
        off += size
        nodes.append(dict(index=index, status=status, bits=bits, counter=counter, values=values))
    return dict(sub=sub, stream=stream, tick=tick, rate=rate, lost=lost, nodes=nodes)


def http_request(port, method, path, body=None, token=None, host="127.0.0.1"):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    headers = {"Host": host}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    data = None
    if body is not None:
        data = json.dumps(body).encode()
        headers["Content-Type"] = "application/json"
    c.request(method, path, body=data, headers=headers)
    r = c.getresponse()
    text = r.read().decode(errors="replace")
    c.close()
    return r.status, text


def main():
    mimu = sys.argv[1]
    work = tempfile.mkdtemp(prefix="mimu_docs_client_")
    token = secrets.token_hex(16)
    token_file = os.path.join(work, "token")
    with open(token_file, "w") as f:
        f.write(token + "\n")
    os.chmod(token_file, 0o600)
    hub = subprocess.Popen([mimu, "hub", "--port", "0", "--token-file", token_file, "--duration", "60"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        port = None
        deadline = time.time() + 60
        while time.time() < deadline and port is None:
            line = hub.stdout.readline()
            if not line:
                break
            m = re.search(r"listening on [^\s:]+:(\d+)", line)
            if m:
                port = int(m.group(1))
        check(port, "the hub never printed 'listening on ADDRESS:PORT'")
        run(port, token)
    finally:
        hub.terminate()
        try:
            hub.wait(timeout=10)
        except subprocess.TimeoutExpired:
            hub.kill()
            fail("the hub did not stop within 10 s of SIGTERM")
    print("docs_client: OK")


def run(port, token):
    # Hello with the token: authorized, the nodes listed.
    c = Conn(port)
    c.send_json(HELLO, {"protocol": "mimu-hub", "version": 1, "client": "docs_client", "token": token})
    m = c.recv()
    check(m and m[0] == HELLO, "no hello back")
    hello = json.loads(m[1])
    check(hello.get("protocol") == "mimu-hub" and hello.get("version") == 1, f"hello {hello}")
    check(hello.get("authorized") is True, "the right token did not authorize")
    n = len(hello["nodes"])
    check(n >= 1 and all({"index", "name", "model", "serial"} <= set(x) for x in hello["nodes"]),
          f"hello nodes {hello['nodes']}")

    st = c.request(1, "status")
    check(st["ok"] is True and "ticks" in st and len(st["nodes"]) == n, f"status {st}")
    check(st["server"]["clients"] >= 1, "status does not count this client")
    check(c.request(2, "ping")["ok"] is True, "ping")

    # set_rate answers once applied: a status after it shows the new rate.
    r = c.request(3, "set_rate", rate=200)
    check(r["ok"] and r.get("applied") is True and r.get("rate") == 200, f"set_rate {r}")
    check(c.request(4, "status")["rate_hz"] == 200, "status after set_rate shows the old rate")

    # Orientation stream: unit quaternions, ticks increasing, counters advancing.
    sub = c.request(6, "subscribe", stream="orientation")
    check(sub["ok"], f"subscribe {sub}")
    frames = []
    while len(frames) < 50:
        m = c.recv()
        check(m is not None, "hub closed during the stream")
        if m[0] == DATA:
            frames.append(parse_data(m[1]))
    check(all(f["stream"] == 3 and f["sub"] == sub["subscription"] for f in frames), "stream/subscription")
    ticks = [f["tick"] for f in frames]
    check(all(b > a for a, b in zip(ticks, ticks[1:])), "ticks do not increase")
    check(abs(frames[-1]["rate"] - 200) < 1e-3, f"node rate {frames[-1]['rate']} after set_rate 200")
    for f in frames:
        for node in f["nodes"]:
            w, x, y, z, _flags = node["values"]
            check(abs(math.sqrt(w * w + x * x + y * y + z * z) - 1) < 1e-3, "quaternion not unit")
    advanced = sum(1 for a, b in zip(frames[0]["nodes"], frames[-1]["nodes"]) if a["counter"] != b["counter"])
    check(advanced == n, "node sample counters do not advance")
    check(c.request(7, "unsubscribe", subscription=sub["subscription"])["ok"], "unsubscribe")

    # Raw stream: specific force near gravity on average (a walking person).
    raw = c.request(8, "subscribe", stream="raw", nodes=[0])
    norms = []
    while len(norms) < 200:
        m = c.recv()
        check(m is not None, "hub closed during the raw stream")
        if m[0] == DATA:
            f = parse_data(m[1])
            if f["sub"] != raw["subscription"]:
                continue
            check(len(f["nodes"]) == 1 and f["nodes"][0]["index"] == 0, "nodes filter ignored")
            ax, ay, az = f["nodes"][0]["values"][3:6]
            norms.append(math.sqrt(ax * ax + ay * ay + az * az))
    mean = sum(norms) / len(norms)
    check(6 < mean < 14, f"mean |acc| {mean:.2f} m/s^2 is not near gravity")

    # A read-only connection: a changing request is refused, the connection stays.
    ro = Conn(port)
    ro.send_json(HELLO, {"protocol": "mimu-hub", "version": 1})
    m = ro.recv()
    check(m and json.loads(m[1]).get("authorized") is False, "a hello without token is authorized")
    r = ro.request(1, "stop")
    check(r["ok"] is False, "stop without a token was accepted")
    check(ro.request(2, "ping")["ok"], "the refused request closed the connection")

    # Malformed framing: a length of 0 gets an error message, then the close.
    bad_conn = Conn(port)
    bad_conn.sock.sendall(struct.pack("<I", 0))
    m = bad_conn.recv()
    check(m is not None and m[0] == ERROR and "error" in json.loads(m[1]), "length 0 not answered by error")
    check(bad_conn.recv() is None, "the hub kept a connection after a malformed message")

    # An unknown op is malformed input too: an error message, then the close.
    op_conn = Conn(port)
    op_conn.send_json(HELLO, {"protocol": "mimu-hub", "version": 1})
    check(op_conn.recv()[0] == HELLO, "no hello back")
    op_conn.send_json(REQUEST, {"id": 1, "op": "no_such_op"})
    m = op_conn.recv()
    check(m is not None and m[0] == ERROR and "no_such_op" in json.loads(m[1])["error"],
          "an unknown op is not answered by an error naming it")
    check(op_conn.recv() is None, "the hub kept a connection after an unknown op")

    # HTTP on the same port.
    code, text = http_request(port, "GET", "/api/status")
    check(code == 200 and json.loads(text)["ok"] is True, f"GET /api/status {code}")
    code, text = http_request(port, "PUT", "/api/config", {"rte": 100}, token=token)
    check(code == 400 and "rte" in text, f"an unknown config key gave {code} {text}")
    code, _ = http_request(port, "POST", "/api/config", {"rate": 100})
    check(code == 401, f"POST /api/config without a token gave {code}")
    code, text = http_request(port, "POST", "/api/config", {"rate": 100}, token=token)
    check(code == 200, f"POST /api/config with the token gave {code} {text}")
    code, _ = http_request(port, "GET", "/api/config", host="evil.example")
    check(code == 421, f"a foreign Host gave {code}")
    code, _ = http_request(port, "GET", "/api/stream?hz=0")
    check(code == 400, f"hz=0 gave {code}")

    # Server-Sent Events: three events with one quaternion per node.
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall(b"GET /api/stream?hz=10 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    data, events = b"", []
    deadline = time.time() + 10
    while len(events) < 3 and time.time() < deadline:
        data += s.recv(65536)
        events = [e for e in data.split(b"\n\n") if b"data: " in e and e.endswith(b"}")]
    check(data.startswith(b"HTTP/1.1 200"), "SSE stream not 200")
    check(len(events) >= 3, "fewer than 3 SSE events in 10 s")
    ev = json.loads(events[1].split(b"data: ", 1)[1])
    check(len(ev["nodes"]) == n and len(ev["imu"][0]) == 9 and "tick" in ev, f"SSE event {ev}")
    s.close()


if __name__ == "__main__":
    main()
