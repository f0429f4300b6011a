#!/usr/bin/env python3
"""A minimal transhumus module in Python (pyzmq, a real libzmq peer).

It does what every module of the mesh does, in any language: PUSH a JSON patch `[host, {fields}]` to the
trajectory's PULL socket, SUBSCRIBE to its PUB socket and read the JSON state `{"<host>": {...},
"trajectory": "<name>"}` back. Here it sets a field of its own on one AGV and waits until the published
state carries it.

    python3 proto/examples/client.py --main 127.0.0.1 --host 3 --field demo_note --value '"hello"'

On an authenticated bus (CURVE) give the client its key pair and the trajectory's public key, both as
written by `transhumus keygen` (a few lines of TOML), e.g.

    python3 proto/examples/client.py --key keys/my-module.key --server-key keys/trajectory.pub

Exit code 0 when the value came back, 1 on time-out, 2 on bad arguments or key files.
"""

import argparse
import json
import sys
import time
import tomllib

import zmq


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--main", default="127.0.0.1", help="host running trajectory")
    parser.add_argument("--pull-port", type=int, default=1337, help="trajectory PULL port")
    parser.add_argument("--pub-port", type=int, default=1338, help="trajectory PUB port")
    parser.add_argument("--host", type=int, default=3, help="AGV host id to patch")
    parser.add_argument("--field", default="python_client", help="field to set")
    parser.add_argument("--value", default='"hello from pyzmq"', help="JSON value to set")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the echo")
    parser.add_argument("--key", help="this client's key pair file (CURVE bus)")
    parser.add_argument("--server-key", help="the trajectory's public key file (CURVE bus)")
    args = parser.parse_args()
    value = json.loads(args.value)
    if (args.key is None) != (args.server_key is None):
        parser.error("--key and --server-key go together")

    context = zmq.Context()
    push = context.socket(zmq.PUSH)
    sub = context.socket(zmq.SUB)
    if args.key:
        with open(args.key, "rb") as f:
            own = tomllib.load(f)
        with open(args.server_key, "rb") as f:
            server = tomllib.load(f)
        for socket in (push, sub):
            # CURVE client: our key pair, and the only server key we trust.
            socket.curve_publickey = own["public"].encode()
            socket.curve_secretkey = own["secret"].encode()
            socket.curve_serverkey = server["public"].encode()
    push.setsockopt(zmq.LINGER, 1000)
    push.connect(f"tcp://{args.main}:{args.pull_port}")
    sub.setsockopt_string(zmq.SUBSCRIBE, "")
    sub.connect(f"tcp://{args.main}:{args.pub_port}")

    deadline = time.monotonic() + args.timeout
    last_push = 0.0
    while time.monotonic() < deadline:
        # Re-push now and then: the first one may go out before the connection is up.
        if time.monotonic() - last_push > 0.5:
            try:
                # Never block: a PUSH socket with no peer yet (or one the bus refused) would wait.
                push.send_json([args.host, {args.field: value}], zmq.NOBLOCK)
            except zmq.Again:
                pass
            last_push = time.monotonic()
        if sub.poll(100):
            state = sub.recv_json()
            agv = state.get(str(args.host), {})
            if agv.get(args.field) == value:
                print(json.dumps({"host": args.host, "trajectory": state.get("trajectory"),
                                  args.field: agv[args.field], "x": agv.get("x"), "y": agv.get("y")}))
                close(context, push, sub)
                return 0
    print(f"no echo of {args.field} for host {args.host} within {args.timeout} s", file=sys.stderr)
    # Nothing came back, so whatever is still queued will not be delivered: drop it, or the context
    # would wait for it forever (a CURVE bus refuses a plaintext peer's handshake).
    push.setsockopt(zmq.LINGER, 0)
    close(context, push, sub)
    return 1


def close(context, *sockets) -> None:
    for socket in sockets:
        socket.close()
    context.term()


if __name__ == "__main__":
    sys.exit(main())
