#!/usr/bin/env python3
"""Validate transhumus frames against proto/schema/transhumus.schema.json (needs `pip install jsonschema`).

Reads one JSON frame per line on standard input (pushed `[host, {patch}]` or published `{...}`) and
prints `valid` or the first error for each. Exit code 1 if any frame is invalid.

    echo '[3, {"stop": true}]' | python3 proto/examples/validate.py
"""

import json
import pathlib
import sys

import jsonschema

SCHEMA = json.loads((pathlib.Path(__file__).resolve().parent.parent / "schema" / "transhumus.schema.json").read_text())


def main() -> int:
    validator = jsonschema.Draft202012Validator(SCHEMA)
    bad = 0
    for number, line in enumerate(sys.stdin, 1):
        line = line.strip()
        if not line:
            continue
        try:
            frame = json.loads(line)
        except json.JSONDecodeError as e:
            print(f"line {number}: not JSON: {e}")
            bad += 1
            continue
        errors = sorted(validator.iter_errors(frame), key=lambda e: list(e.path))
        if errors:
            print(f"line {number}: invalid: {errors[0].message} at {list(errors[0].path)}")
            bad += 1
        else:
            print(f"line {number}: valid")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
