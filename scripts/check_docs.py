#!/usr/bin/env python3
"""Fails when README.md or docs/*.md name a `mimu` command or option that the
built CLI does not have, so that the docs cannot go stale silently.

Every `mimu ...` command line in a fenced code block or an inline code span
is read as: the subcommand (and a sub-subcommand such as `mimu body
calibrate`), then its options up to the end of the command (`&&`, `|`, `;`,
`)` or the span's end). Each subcommand must appear in `mimu --help`, each
option in the `--help` of the (sub)command it follows.

Usage: check_docs.py <path to the mimu binary> <repository root>
"""

import re
import shlex
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

CLI = None
SPAN = re.compile(r"`([^`\n]+)`")
FENCE = re.compile(r"^\s*```")
OPTION = re.compile(r"^--[a-z0-9][a-z0-9-]*")
ENDS = {"&&", "||", "|", ";", ")", "&"}


@lru_cache(maxsize=None)
def help_text(words):
    out = subprocess.run([CLI, *words, "--help"], capture_output=True, text=True, timeout=60)
    return out.returncode, out.stdout + out.stderr


@lru_cache(maxsize=None)
def subcommands(words):
    rc, text = help_text(words)
    if rc != 0:
        return frozenset()
    names, in_list = set(), False
    for line in text.splitlines():
        if line.strip().upper().startswith("SUBCOMMANDS"):
            in_list = True
            continue
        if in_list:
            m = re.match(r"^\s{2}([a-z][a-z0-9_-]*)\b", line)
            if m:
                names.add(m.group(1))
            elif line.strip() and not line.startswith(" "):
                in_list = False
    return frozenset(names)


def commands_in(text):
    """Yields (line number, token list) for each command line in the text."""
    in_fence = False
    for n, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        pieces = [line] if in_fence else SPAN.findall(line)
        for piece in pieces:
            if "mimu" not in piece:
                continue
            try:
                tokens = shlex.split(piece.replace("\\", " "), comments=False)
            except ValueError:
                tokens = piece.split()
            yield n, tokens


def check(tokens):
    errors = []
    i = 0
    while i < len(tokens):
        t = tokens[i]
        if not (t == "mimu" or t.endswith("/mimu")):
            i += 1
            continue
        words = ()
        j = i + 1
        while j < len(tokens):
            # "angles|bvh|sto" names alternatives: each must be a subcommand,
            # and the options after it are checked against the first.
            alts = tokens[j].split("|")
            if not all(a in subcommands(words) for a in alts):
                break
            words = words + (alts[0],)
            j += 1
        if not words:
            if j < len(tokens) and re.fullmatch(r"[a-z][a-z-]+", tokens[j]) and subcommands(()):
                errors.append(f"'mimu {tokens[j]}' is not a command of mimu")
            i = j
            continue
        _, text = help_text(words)
        while j < len(tokens) and tokens[j] not in ENDS:
            m = OPTION.match(tokens[j])
            if m and not re.search(r"(^|[\s,])" + re.escape(m.group(0)) + r"\b", text):
                errors.append(f"'mimu {' '.join(words)}' has no option {m.group(0)}")
            if tokens[j] == "mimu" or tokens[j].endswith("/mimu"):
                break
            j += 1
        i = j
    return errors


def main():
    global CLI
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    CLI = sys.argv[1]
    root = Path(sys.argv[2])
    files = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    failures, seen = [], 0
    for f in files:
        for n, tokens in commands_in(f.read_text()):
            seen += 1
            for e in check(tokens):
                failures.append(f"{f.relative_to(root)}:{n}: {e}")
    for e in failures:
        print(e)
    print(f"docs: {seen} command lines in {len(files)} files checked, {len(failures)} stale")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
