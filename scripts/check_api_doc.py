#!/usr/bin/env python3
"""docs/api.md has one entry per public header, and names no header that is gone.

Every header under include/mimu/ must appear as **path** (relative to
include/mimu/) in docs/api.md, so that a new header cannot go undocumented and a
moved one cannot leave a stale entry. Usage: check_api_doc.py <repo root>.
"""
import pathlib
import re
import sys


def main() -> int:
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    include = root / "include" / "mimu"
    doc_path = root / "docs" / "api.md"
    headers = {p.relative_to(include).as_posix() for p in include.rglob("*.h*")}
    doc = doc_path.read_text(encoding="utf-8")
    named = set(re.findall(r"\*\*([A-Za-z0-9_/]+\.hp?p?)\*\*", doc))
    missing = sorted(headers - named)
    stale = sorted(named - headers)
    for h in missing:
        print(f"{doc_path}: no entry for include/mimu/{h} (add a '- **{h}**: ...' paragraph)")
    for h in stale:
        print(f"{doc_path}: entry **{h}** names no header under include/mimu/")
    if missing or stale:
        return 1
    print(f"{doc_path}: {len(headers)} headers, each with an entry")
    return 0


if __name__ == "__main__":
    sys.exit(main())
