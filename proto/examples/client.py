#!/usr/bin/env python3
"""A minimal transhumus module in Python (pyzmq, a real libzmq peer).

It does what every module of the mesh does, in any language: PUSH a JSON patch `[host, {fields}]` to the
trajectory's PULL socket, SUBSCRIBE to its PUB socket and read the JSON state `{"<host>": {...},
"trajectory": "<name>"}` back. Here it sets a field of its own on one AGV and waits until the published
state carries it.

    python3 proto/examples/client.py --main 127.0.0.1 --host 3 --field demo_note --value '"hello"'

Exit code 0 when the value came back, 1 on time-out.
"""

import argparse
import json
import sys
import time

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
    args = parser.parse_args()
    value = json.loads(args.value)

    context = zmq.Context()
    push = context.socket(zmq.PUSH)
    push.setsockopt(zmq.LINGER, 1000)
    push.connect(f"tcp://{args.main}:{args.pull_port}")
    sub = context.socket(zmq.SUB)
    sub.setsockopt_string(zmq.SUBSCRIBE, "")
    sub.connect(f"tcp://{args.main}:{args.pub_port}")

    deadline = time.monotonic() + args.timeout
    last_push = 0.0
    while time.monotonic() < deadline:
        # Re-push now and then: the first one may go out before the connection is up.
        if time.monotonic() - last_push > 0.5:
            push.send_json([args.host, {args.field: value}])
            last_push = time.monotonic()
        if sub.poll(100):
            state = sub.recv_json()
            agv = state.get(str(args.host), {})
            if agv.get(args.field) == value:
                print(json.dumps({"host": args.host, "trajectory": state.get("trajectory"),
                                  args.field: agv[args.field], "x": agv.get("x"), "y": agv.get("y")}))
                push.close()
                sub.close()
                context.term()
                return 0
    print(f"no echo of {args.field} for host {args.host} within {args.timeout} s", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
