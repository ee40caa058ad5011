#!/usr/bin/env python3
"""The range of every angle component in pigstream JSON Lines (pigstream-process or
pigstream-record output): min, max and the frames that had a value, per file and over
all files. docs/angles.md's ranges were computed with it.

    python3 pigstream_angle_ranges.py [--markdown] FILE.jsonl...

Standard library only. Angles are taken as written (Nexus's conventions, unwrapped by
360 degrees where Nexus does so); null components are skipped.
"""
import argparse
import json
import math
import sys

COMPONENTS = ("x", "y", "z")


def ranges(lines):
    """{angle name: [(min, max, count) per component]} over kinematics lines."""
    out = {}
    for line in lines:
        line = line.strip()
        if not line:
            continue
        try:
            msg = json.loads(line)
        except ValueError:
            continue
        if not isinstance(msg, dict) or msg.get("type") != "kinematics":
            continue
        for name, value in (msg.get("angles") or {}).items():
            if not isinstance(value, list) or len(value) != 3:
                continue
            slots = out.setdefault(name, [[math.inf, -math.inf, 0] for _ in COMPONENTS])
            for slot, v in zip(slots, value):
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                    slot[0] = min(slot[0], v)
                    slot[1] = max(slot[1], v)
                    slot[2] += 1
    return out


def merge(into, more):
    for name, slots in more.items():
        target = into.setdefault(name, [[math.inf, -math.inf, 0] for _ in COMPONENTS])
        for t, s in zip(target, slots):
            t[0], t[1], t[2] = min(t[0], s[0]), max(t[1], s[1]), t[2] + s[2]


def text(slot):
    lo, hi, n = slot
    return "—" if n == 0 else f"{lo:.1f} … {hi:.1f}"


def main(argv=None):
    p = argparse.ArgumentParser(prog="pigstream_angle_ranges",
                                description="Ranges of the angle components in JSON Lines.")
    p.add_argument("files", nargs="+")
    p.add_argument("--markdown", action="store_true", help="one Markdown table over all files")
    args = p.parse_args(argv)
    total = {}
    for path in args.files:
        try:
            with open(path, encoding="utf-8") as f:
                r = ranges(f)
        except OSError as e:
            print(f"pigstream_angle_ranges: error: cannot open '{path}': {e.strerror}",
                  file=sys.stderr)
            return 2
        merge(total, r)
        if not args.markdown:
            for name in sorted(r):
                print(path, name, " ".join(f"{c}={text(s)} ({s[2]})"
                                          for c, s in zip(COMPONENTS, r[name])))
    if args.markdown:
        print("| angle | x (deg) | y (deg) | z (deg) |")
        print("|---|---|---|---|")
        for name in sorted(total):
            print(f"| {name} | " + " | ".join(text(s) for s in total[name]) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
