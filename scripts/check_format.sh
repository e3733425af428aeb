#!/usr/bin/env bash
# Fails when a tracked C/C++ file is not clang-format clean (.clang-format);
# `clang-format-14 -i FILE` fixes one. Run from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."
fmt=$(command -v clang-format-14 || command -v clang-format)
bad=0
while IFS= read -r f; do
  if ! "$fmt" --dry-run --Werror "$f" >/dev/null 2>&1; then
    echo "not clang-format clean: $f (fix: $fmt -i $f)"
    bad=$((bad + 1))
  fi
done < <(git ls-files '*.cpp' '*.hpp' '*.h' ':!:web/node_modules/*')
n=$(git ls-files '*.cpp' '*.hpp' '*.h' | wc -l)
echo "clang-format: $n files checked, $bad not clean"
[ "$bad" -eq 0 ]
