#!/usr/bin/env bash
# Renders every built-in scene and every data scene that is present with two isocast binaries
# and compares the image, depth and normal files byte for byte: the check that a refactoring
# left behaviour alone.
#
#   scripts/check-identical.sh OLD_BINARY NEW_BINARY [OUT_DIR]
#
# Data scenes are looked for as the binaries look for them (ISOCAST_DATA); where the OpenVDB
# dragon (dragon512.vdb) is there too, a one-field scene over it is added. Each scene is rendered
# with the default options and with every variant of traversal, refinement, normals and shadows
# that the renders differ by; `linear` only on the built-in scenes, where it takes seconds.
# PNG files count as identical when their pixels are (the encoder's compression setting may
# differ between the binaries); the PFM files must match byte for byte.
# Exit status 0 when every file matches, 1 when one differs (each is named), 2 on bad usage.
set -euo pipefail
if [ $# -lt 2 ] || [ ! -x "$1" ] || [ ! -x "$2" ]; then
  echo "usage: $0 OLD_BINARY NEW_BINARY [OUT_DIR]" >&2
  exit 2
fi
old=$1 new=$2
out=${3:-$(mktemp -d)}
mkdir -p "$out/old" "$out/new"

builtin=$("$old" scenes | awk '!/\[data:/ {print $1}' | tr '\n' ' ')
data=$("$old" scenes | awk '/\[data:/ && /found in/ {print $1}')
vdb=${ISOCAST_DATA:-data}/dragon512.vdb
if [ -f "$vdb" ]; then
  printf '[fields]\nd = { file = "%s" }\n' "$(realpath "$vdb")" >"$out/dragon-vdb.toml"
  data="$data $out/dragon-vdb.toml"
fi

# name|options: the option sets each scene is rendered with (old traversal names, which both
# binaries accept).
variants=(
  "default|"
  "kd|--traversal kd"
  "hybrid|--traversal kd-hybrid"
  "exact|--refine exact"
  "adaptive|--refine adaptive --traversal kd"
  "central|--normal-method central"
  "shadows|--shadows"
  "depth-shade|--shade depth --leaf-cells 1"
)
render() { # binary dir scene name options...
  local bin=$1 dir=$2 scene=$3 name=$4
  shift 4
  local base
  base=$(basename "$scene" .toml)
  "$bin" render "$scene" --width 160 --height 120 --threads 2 "$@" \
    --out "$dir/$base.$name.png" --depth "$dir/$base.$name.depth.pfm" \
    --normals "$dir/$base.$name.normals.pfm" >/dev/null
}

# Whether two 8-bit RGB PNGs hold the same pixels (scripts/pngio.py, Python's standard
# library only).
same_pixels() {
  PYTHONPATH="$(dirname "$0")" python3 -c 'import sys, pngio
sys.exit(0 if pngio.read_png(sys.argv[1]) == pngio.read_png(sys.argv[2]) else 1)' "$1" "$2"
}

failed=0 files=0
for scene in $builtin $data; do
  list=("${variants[@]}")
  case " $builtin " in *" $scene "*) list+=("linear|--traversal linear") ;; esac
  for v in "${list[@]}"; do
    name=${v%%|*} opts=${v#*|}
    # shellcheck disable=SC2086
    render "$old" "$out/old" "$scene" "$name" $opts
    # shellcheck disable=SC2086
    render "$new" "$out/new" "$scene" "$name" $opts
    for ext in png depth.pfm normals.pfm; do
      f=$(basename "$scene" .toml).$name.$ext
      files=$((files + 1))
      if ! cmp -s "$out/old/$f" "$out/new/$f" &&
        ! { [ "$ext" = png ] && same_pixels "$out/old/$f" "$out/new/$f"; }; then
        echo "differs: $f"
        failed=1
      fi
    done
  done
done
echo "$files files compared in $out: $([ $failed = 0 ] && echo 'all identical' || echo 'some differ')"
exit $failed
