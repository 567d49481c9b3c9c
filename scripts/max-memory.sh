#!/usr/bin/env bash
# How close `--max-memory` holds a render to its budget: for each scene, the smallest budget
# (whole MiB, found by bisection) at which `render SCENE --width W --height W` succeeds, and
# the process's peak resident memory there and without a budget (GNU time's %M).
#
#   scripts/max-memory.sh [--size W] [--threads T] SCENE...
#
# SCENE is anything `isocast render` takes (data scenes need ISOCAST_DATA). The difference
# between peak and budget is what the budget does not count: the frame buffers, the program
# itself and its threads' stacks. Needs a release build (`cargo build --release`) and GNU time
# (Debian's `time` package). Exit status 2 on bad usage or when either is missing.
set -euo pipefail
size=512 threads=2
while [ $# -gt 0 ]; do
  case $1 in
    --size) size=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    -*) echo "unknown option $1" >&2; exit 2 ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || { echo "usage: scripts/max-memory.sh [--size W] [--threads T] SCENE..." >&2; exit 2; }
bin="$(dirname "$0")/../target/release/isocast"
[ -x "$bin" ] || { echo "no $bin: run cargo build --release first" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "no /usr/bin/time: apt-get install time" >&2; exit 2; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
args() { echo render "$1" --width "$size" --height "$size" --threads "$threads" --out "$out/x.png"; }
run() { "$bin" $(args "$1") "${@:2}"; }
peak() { /usr/bin/time -f %M -o "$out/rss" "$bin" $(args "$1") "${@:2}" >/dev/null 2>&1 && echo $(($(cat "$out/rss") / 1024)); }
printf '%-28s %10s %10s %10s\n' scene budget_MiB peak_MiB free_MiB
for s in "$@"; do
  run "$s" >/dev/null 2>"$out/err" || { echo "$s: $(cat "$out/err")" >&2; exit 2; }
  lo=0 hi=1
  while ! run "$s" --max-memory "$hi" >/dev/null 2>&1; do lo=$hi; hi=$((hi * 2)); done
  while [ $((hi - lo)) -gt 1 ]; do
    mid=$(((lo + hi) / 2))
    if run "$s" --max-memory "$mid" >/dev/null 2>&1; then hi=$mid; else lo=$mid; fi
  done
  printf '%-28s %10s %10s %10s\n' "$s" "$hi" "$(peak "$s" --max-memory "$hi")" "$(peak "$s")"
done
