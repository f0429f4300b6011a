#!/usr/bin/env python3
"""Minimal websocket reader for the stack test (standard library only: no pip on the CI path).

    ws_watch.py URL MODE TIMEOUT [BASELINE.json]

Connects to the dashboard's /ws, reads `state` messages and prints one JSON summary line on success
(exit 0), or a reason on stderr (exit 1) when TIMEOUT seconds pass.
  MODE moved:  until every AGV of the `site` message moved at least 5 cm from its first pose;
               prints {"agvs": {host: {x, y, explored, last_seen_agv, granier, gm}}}.
  MODE fresh:  after a restart of the trajectory: takes the first live state (bus age < 0.5 s) as a
               snapshot, then waits until every AGV's last_seen_agv (sim), granier (its replay) and gm
               (normaliser) changed from it; fails at once if explored is ever below BASELINE (a `moved`
               summary taken at least one state-file save before the restart): the maps were lost.
  MODE up / down:  until every AGV's is_up is true / false (is-up's pushes reach the trajectory).
  MODE pianos: an offroad site: until every piano of the `site` message (offroad.pianos) moved at least
               20 cm with is_up true and wheel orders, and the room carries the wind, the visitors and
               the planner's view; prints {"agvs": {host: {x, y, wheels, is_up}}, "wind": {...}}.
"""
import base64, json, os, socket, sys, time, urllib.parse


def connect(url):
    u = urllib.parse.urlparse(url)
    sock = socket.create_connection((u.hostname, u.port or 80), timeout=5)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET {u.path or '/'} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = sock.recv(4096)
        if not chunk:
            raise ConnectionError("closed during handshake")
        head += chunk
    status = head.split(b"\r\n", 1)[0]
    if b" 101 " not in status:
        raise ConnectionError(f"handshake refused: {status!r}")
    return sock, head.split(b"\r\n\r\n", 1)[1]


def messages(sock, buf):
    def need(n):
        nonlocal buf
        while len(buf) < n:
            chunk = sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            buf += chunk
    parts = []
    while True:
        need(2)
        fin, op, n = buf[0] & 0x80, buf[0] & 0x0F, buf[1] & 0x7F
        off = 2
        if n == 126:
            need(4); n = int.from_bytes(buf[2:4], "big"); off = 4
        elif n == 127:
            need(10); n = int.from_bytes(buf[2:10], "big"); off = 10
        if buf[1] & 0x80:  # masked (servers do not mask; skip the key if one does)
            off += 4
        need(off + n)
        payload, buf = buf[off:off + n], buf[off + n:]
        if op == 0x8:
            raise ConnectionError("server closed the websocket")
        if op == 0x9:  # ping -> pong (masked, as a client must)
            mask = os.urandom(4)
            sock.sendall(bytes([0x8A, 0x80 | len(payload)]) + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
            continue
        if op in (0x1, 0x0):
            parts.append(payload)
            if fin:
                yield json.loads(b"".join(parts)); parts = []


def summary(agvs):
    keys = ("x", "y", "explored", "last_seen_agv", "granier", "gm", "is_up")
    return {h: {k: s.get(k) for k in keys} for h, s in agvs.items()}


def main():
    url, mode, timeout = sys.argv[1], sys.argv[2], float(sys.argv[3])
    base = json.load(open(sys.argv[4]))["agvs"] if len(sys.argv) > 4 else None
    deadline = time.monotonic() + timeout
    hosts, first, last, snap, why = None, {}, None, None, "no state message"
    while time.monotonic() < deadline:
        try:
            sock, buf = connect(url)
            sock.settimeout(max(1.0, deadline - time.monotonic()))
            for msg in messages(sock, buf):
                if msg.get("type") == "site":
                    if mode == "pianos":
                        hosts = sorted(str(p["host"]) for p in (msg.get("offroad") or {}).get("pianos", []))
                        if not hosts:
                            why = "the site message has no offroad pianos"; hosts = None; continue
                    else:
                        hosts = sorted(str(a["host"]) for a in msg["agvs"])
                if msg.get("type") != "state" or hosts is None or time.monotonic() > deadline:
                    if time.monotonic() > deadline:
                        break
                    continue
                agvs = {h: s for h, s in msg["agvs"].items() if h in hosts}
                if sorted(agvs) != hosts:
                    why = f"state lacks hosts: has {sorted(agvs)}, site has {hosts}"; continue
                last = summary(agvs)
                if mode == "pianos":
                    room = msg.get("room") or {}
                    for h, s in agvs.items():
                        first.setdefault(h, (s["x"], s["y"]))
                    lacking = [k for k in ("wind", "visitors", "offroad") if k not in room]
                    still = [h for h, s in agvs.items()
                             if not s.get("is_up") or s.get("wheels") is None
                             or ((s["x"] - first[h][0]) ** 2 + (s["y"] - first[h][1]) ** 2) ** 0.5 < 0.2]
                    if not lacking and not still:
                        print(json.dumps({"agvs": {h: {k: s.get(k) for k in ("x", "y", "wheels", "is_up")}
                                                   for h, s in agvs.items()}, "wind": room["wind"]}))
                        return 0
                    why = f"pianos not rolling yet: {still}; room lacks {lacking}"
                elif mode == "moved":
                    # Driven: moved 5 cm, or turned 0.05 rad (with s1 = 0 a tree stands still but
                    # keeps turning with omega = 2 s2 - 1: the mesh is alive, eq. D-2 says so).
                    for h, s in agvs.items():
                        first.setdefault(h, (s["x"], s["y"], s.get("a")))
                    def driven(h, s):
                        x0, y0, a0 = first[h]
                        if ((s["x"] - x0) ** 2 + (s["y"] - y0) ** 2) ** 0.5 >= 0.05:
                            return True
                        a = s.get("a")
                        return a is not None and a0 is not None and abs(a - a0) >= 0.05
                    still = [h for h, s in agvs.items() if not driven(h, s)]
                    if not still:
                        print(json.dumps({"agvs": last})); return 0
                    why = f"not moved yet: {still}"
                elif mode in ("up", "down"):
                    want = mode == "up"
                    wrong = [h for h, s in agvs.items() if s.get("is_up") is not want]
                    if not wrong and msg.get("age") is not None and msg["age"] < 2:
                        print(json.dumps({"agvs": last})); return 0
                    why = f"is_up not {want} for {wrong} (bus age {msg.get('age')})"
                else:
                    if snap is None:
                        if msg.get("age") is not None and msg["age"] < 0.5:
                            snap = last
                        continue
                    for h, s in agvs.items():
                        if s["explored"] + 1e-9 < base[h]["explored"]:
                            print(f"ws_watch: host {h} explored {s['explored']} < {base[h]['explored']} "
                                  "before the restart: the map was lost", file=sys.stderr)
                            return 2
                    missing = []
                    if msg.get("age") is None or msg["age"] > 2:
                        missing.append(f"bus age {msg.get('age')}")
                    for h, s in agvs.items():
                        for field, module in (("last_seen_agv", "sim"), ("granier", f"granier-{h}"),
                                              ("gm", "normaliser")):
                            if s.get(field) == snap[h][field]:
                                missing.append(f"{module} (host {h} {field} unchanged)")
                    if not missing:
                        print(json.dumps({"agvs": last})); return 0
                    why = "waiting for: " + ", ".join(missing)
        except (OSError, ConnectionError, ValueError) as e:
            why = f"websocket: {e}"
            time.sleep(0.5)
    print(f"ws_watch: timed out after {timeout:.0f} s; {why}; last: {json.dumps(last)}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
