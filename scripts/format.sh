#!/usr/bin/env bash
# clang-format for the project's C++ sources.
#   scripts/format.sh                 check every tracked source (the repo.format test)
#   scripts/format.sh --fix [FILE..]  apply to the named files, or, with none named, to the
#                                     sources changed against HEAD (staged, unstaged, untracked)
# --fix never touches files nobody changed: several people edit one tree at a time, and a
# whole-tree reformat would mix whitespace into their unfinished diffs.
set -euo pipefail
cd "$(dirname "$0")/.."
is_source() { [[ "$1" == *.cpp || "$1" == *.hpp ]]; }
if [ "${1:-}" = "--fix" ]; then
  shift
  files=()
  if [ $# -gt 0 ]; then
    for f in "$@"; do
      [ -f "$f" ] || { echo "format: no such file: $f" >&2; exit 2; }
      is_source "$f" && files+=("$f")
    done
  else
    while IFS= read -r f; do
      [ -f "$f" ] && is_source "$f" && files+=("$f")
    done < <({ git diff --name-only HEAD; git ls-files --others --exclude-standard; } | sort -u)
  fi
  if [ ${#files[@]} -eq 0 ]; then
    echo "format: nothing to format"
    exit 0
  fi
  clang-format -i "${files[@]}"
  echo "format: formatted ${#files[@]} files"
  exit 0
fi
mapfile -t files < <(git ls-files '*.cpp' '*.hpp' 2>/dev/null || find . -name '*.cpp' -o -name '*.hpp')
clang-format --dry-run --Werror "${files[@]}"
echo "format: ${#files[@]} files clean"
