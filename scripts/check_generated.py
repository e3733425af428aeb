#!/usr/bin/env python3
"""Fails when a generated block of a checked-in file differs from what the
command that generates it prints now, so that docs and stubs built from the
code (the filter parameter tables: `mimu params`) cannot go stale.

The block is the text between a line containing `<begin>` and a line
containing `<end>` (both kept). With --write the block is replaced instead.

Usage: check_generated.py [--write] <file> <begin> <end> -- <command...>
"""

import subprocess
import sys
from pathlib import Path


def main(argv):
    write = argv[:1] == ["--write"]
    if write:
        argv = argv[1:]
    if len(argv) < 5 or argv[3] != "--":
        print(__doc__, file=sys.stderr)
        return 2
    path, begin, end, command = Path(argv[0]), argv[1], argv[2], argv[4:]
    lines = path.read_text().splitlines(keepends=True)
    try:
        b = next(i for i, l in enumerate(lines) if begin in l)
        e = next(i for i, l in enumerate(lines) if i > b and end in l)
    except StopIteration:
        print(f"{path}: no block between '{begin}' and '{end}'", file=sys.stderr)
        return 1
    out = subprocess.run(command, capture_output=True, text=True, timeout=60)
    if out.returncode != 0:
        print(f"{' '.join(command)} failed ({out.returncode}):\n{out.stderr}", file=sys.stderr)
        return 1
    want = out.stdout if out.stdout.endswith("\n") else out.stdout + "\n"
    have = "".join(lines[b + 1 : e])
    if have == want:
        print(f"{path}: lines {b + 2}-{e} are what `{' '.join(command[1:])}` prints")
        return 0
    if write:
        path.write_text("".join(lines[: b + 1]) + want + "".join(lines[e:]))
        print(f"{path}: block rewritten")
        return 0
    import difflib

    diff = difflib.unified_diff(have.splitlines(True), want.splitlines(True),
                                f"{path} (checked in)", "generated now")
    sys.stderr.write("".join(diff))
    print(f"{path}: the block differs from `{' '.join(command)}`; run this script with --write",
          file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
