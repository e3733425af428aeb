#!/usr/bin/env python3
"""Fails when a layer of the mimu library includes a higher one.

The layers and what each may use come from the build itself: src/CMakeLists.txt
writes one line per layer target to <build>/layers.txt,

    <layer>: <folders under include/mimu and src> | <layers it links>

and this check allows a file in a layer's folder to include the headers of
that layer and of every layer it links, directly or through others. Headers
are named from the include root ("mimu/io/readers.hpp"); a private header of
the same folder is included by its bare name. A path that climbs out of its
folder ("../io/x.hpp", "../../bench/y.hpp") reaches past the targets' public
headers and is refused wherever it appears.

Usage: check_layers.py <build>/layers.txt <repository root>
       check_layers.py --mermaid <build>/layers.txt   (the target graph, for docs/architecture.md)
       check_layers.py --doc <build>/layers.txt <docs/architecture.md>   (fails when the doc's
                                                                        graph is not the build's)
"""

import re
import sys
from pathlib import Path

INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"')


def read_layers(table: Path):
    folders, deps = {}, {}
    for line in table.read_text().splitlines():
        if not line.strip():
            continue
        name, rest = line.split(":", 1)
        own, _, links = rest.partition("|")
        deps[name.strip()] = links.split()
        for f in own.split():
            folders[f] = name.strip()
    return folders, deps


def closure(layer, deps):
    seen, todo = {layer}, [layer]
    while todo:
        for d in deps.get(todo.pop(), []):
            if d not in seen:
                seen.add(d)
                todo.append(d)
    return seen


def layer_of(rel: str, folders):
    """The layer owning a path relative to include/mimu or src (longest folder match)."""
    best, best_len = None, -1
    for f, layer in folders.items():
        if (rel == f or rel.startswith(f + "/")) and len(f) > best_len:
            best, best_len = layer, len(f)
    return best


def mermaid(table: Path) -> str:
    _, deps = read_layers(table)
    lines = ["graph BT"]
    for layer, links in deps.items():
        for d in links:
            lines.append(f"  {layer} --> {d}")
    return "\n".join(lines) + "\n"


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--mermaid":
        sys.stdout.write(mermaid(Path(sys.argv[2])))
        return
    if len(sys.argv) == 4 and sys.argv[1] == "--doc":
        want = mermaid(Path(sys.argv[2]))
        doc = Path(sys.argv[3]).read_text()
        m = re.search(r"```mermaid\n(.*?)```", doc, re.S)
        if not m or m.group(1) != want:
            print(f"{sys.argv[3]}: its target graph is not the build's; regenerate it with\n"
                  f"  python3 scripts/check_layers.py --mermaid build/layers.txt\nexpected:\n{want}")
            sys.exit(1)
        print(f"{sys.argv[3]}: target graph matches the build")
        return
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    folders, deps = read_layers(Path(sys.argv[1]))
    root = Path(sys.argv[2])
    errors, checked = [], 0
    scanned = [(root / "include" / "mimu", True), (root / "src", False)]
    # The front ends may use every layer but still only through public headers.
    others = [root / d for d in ("apps", "bench", "tests", "plugins", "python", "fuzz", "firmware")]
    for base, _ in scanned:
        for path in sorted(base.rglob("*")):
            if path.suffix not in (".hpp", ".h", ".cpp"):
                continue
            rel = path.parent.relative_to(base).as_posix()
            layer = layer_of(rel, folders)
            if layer is None:
                errors.append(f"{path}: folder '{rel}' belongs to no layer in {sys.argv[1]}")
                continue
            allowed = closure(layer, deps)
            for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                checked += 1
                inc = m.group(1)
                where = f"{path.relative_to(root)}:{n}"
                if ".." in Path(inc).parts:
                    errors.append(f"{where}: '{inc}' climbs out of its folder; include the layer's "
                                  "public header as \"mimu/<layer>/<file>\"")
                    continue
                if not inc.startswith("mimu/"):
                    if not (path.parent / inc).exists():
                        errors.append(f"{where}: '{inc}' is neither a mimu header nor a private "
                                      "header of this folder")
                    continue
                target = layer_of(str(Path(inc).parent.relative_to("mimu").as_posix()), folders)
                if target is None:
                    errors.append(f"{where}: '{inc}' is in no layer")
                elif target not in allowed:
                    may = " ".join(sorted(allowed - {layer})) or "nothing else"
                    errors.append(f"{where}: layer '{layer}' includes '{inc}' of layer '{target}', "
                                  f"a layer it does not link (it may use: {may})")
    for base in others:
        for path in sorted(base.rglob("*")) if base.exists() else []:
            if path.suffix not in (".hpp", ".h", ".cpp") or "node_modules" in path.parts:
                continue
            for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                m = INCLUDE.match(line)
                if m and m.group(1).startswith("../") and "/src/" in ("/" + m.group(1)):
                    errors.append(f"{path.relative_to(root)}:{n}: '{m.group(1)}' reaches into a "
                                  "layer's private sources")
    for e in errors:
        print(e)
    print(f"layering: {checked} includes checked in {len(folders)} folders of {len(deps)} layers, "
          f"{len(errors)} breaches")
    sys.exit(1 if errors else 0)


if __name__ == "__main__":
    main()
