#!/usr/bin/env bash
# isocast beside the renderers a user would pick for the same object, in one run, from one
# camera: Embree's viewer on the dragon scan's triangles (`dragon_vrip.ply.gz`, 871k
# triangles) and OpenVDB's vdb_render and isocast on OpenVDB's level set of it
# (`dragon512.vdb`). Both peers are Debian packages, which the script installs where they are
# missing and it runs as root with apt-get (else it names them and stops):
#
#   apt-get install embree-tools libopenvdb-tools
#
#   scripts/peers.sh [--size N] [--threads T] [--rounds R] [--accel A,B] [--out DIR]
#
# Each round runs every renderer once, in turn, so that the host's drift falls on all alike;
# the table gives each one's median over the rounds, in ms per frame and Mrays/s (one primary
# ray per pixel), and its ratio to isocast's first structure. What each time covers:
# - isocast: `bench`'s render_ms, tracing and shading of the frame (median of 5 after a
#   warm-up), for each structure named by --accel (default kd-sah, the default structure)
#   with the packet traversal.
# - Embree: the viewer's --benchmark average frame time after 2 skipped frames (its own
#   shading, BVH built before).
# - vdb_render: the time it prints for "ray-tracing", which includes making its intersector
#   over the grid's tree (no separate figure is printed).
# The images go to DIR (default a temporary folder) to be looked at side by side.
# Data: ISOCAST_DATA (default ../shared/data, as for isocast). Exit status 2 on bad usage or
# when a peer or file is missing.
set -euo pipefail
size=1024 threads=2 rounds=3 accel=kd-sah out=""
while [ $# -gt 0 ]; do
  case $1 in
    --size) size=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --accel) accel=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "usage: $0 [--size N] [--threads T] [--rounds R] [--accel A,B] [--out DIR]" >&2; exit 2 ;;
  esac
done
here=$(cd "$(dirname "$0")/.." && pwd)
data=${ISOCAST_DATA:-$here/../shared/data}
isocast=${ISOCAST:-$here/target/release/isocast}
for f in "$data/dragon512.vdb" "$data/dragon_vrip.ply.gz"; do
  [ -f "$f" ] || { echo "$0: $f: not found (set ISOCAST_DATA)" >&2; exit 2; }
done
if ! command -v viewer >/dev/null || ! command -v vdb_render >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing embree-tools and libopenvdb-tools" >&2
    { apt-get install -y -qq embree-tools libopenvdb-tools ||
      { apt-get update -qq && apt-get install -y -qq embree-tools libopenvdb-tools; }; } >/dev/null
  fi
fi
for c in viewer vdb_render; do
  command -v $c >/dev/null || { echo "$0: $c not found: apt-get install embree-tools libopenvdb-tools" >&2; exit 2; }
done
[ -x "$isocast" ] || { echo "$0: $isocast not found: cargo build --release" >&2; exit 2; }
out=${out:-$(mktemp -d)}
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The camera: in front of the dragon (world units of the scan, which the level set keeps),
# close enough that it fills most of the frame.
eye=(-0.006 0.125 0.29) target=(-0.006 0.125 -0.0046) fov=40
comma() { local IFS=,; echo "$*"; }
zcat "$data/dragon_vrip.ply.gz" > "$work/dragon.ply"
cat > "$work/dragon.toml" <<EOF
[fields]
d = { file = "$data/dragon512.vdb" }

[camera]
eye = [$(comma "${eye[@]}")]
target = [$(comma "${target[@]}")]
up = [0, 1, 0]
fov_y = $fov
EOF

"$isocast" render "$work/dragon.toml" --width "$size" --height "$size" --out "$out/isocast.png" >/dev/null
viewer -i "$work/dragon.ply" --size "$size" "$size" --vp "${eye[@]}" --vi "${target[@]}" \
  --vu 0 1 0 --fov $fov --threads "$threads" -o "$out/embree.ppm" >/dev/null 2>&1

results=$work/results
IFS=, read -r -a accels <<< "$accel"
for r in $(seq "$rounds"); do
  echo "round $r of $rounds" >&2
  "$isocast" bench "$work/dragon.toml" --accel "$accel" --traversal packet --threads "$threads" \
    --width "$size" --height "$size" --repeat 5 --csv "$work/bench.csv" >/dev/null
  # render_ms is column 14 of `bench --csv`, the structure column 2.
  tail -n +2 "$work/bench.csv" | awk -F, '{print "isocast " $2 "," $14}' >> "$results"
  fps=$(viewer -i "$work/dragon.ply" --size "$size" "$size" --vp "${eye[@]}" --vi "${target[@]}" \
    --vu 0 1 0 --fov $fov --threads "$threads" --benchmark 2 5 2>&1 |
    awk '/^BENCHMARK_RENDER_AVG /{print $2}')
  awk -v f="$fps" 'BEGIN{printf "Embree (triangles),%f\n", 1000 / f}' >> "$results"
  sec=$(vdb_render "$data/dragon512.vdb" "$out/vdb_render.png" -res "${size}x$size" \
    -translate "$(comma "${eye[@]}")" -lookat "$(comma "${target[@]}")" -up 0,1,0 -fov $fov \
    -cpus "$threads" -v 2>&1 | awk '/ray-tracing/{getline; print $(NF-1)}')
  awk -v s="$sec" 'BEGIN{printf "vdb_render,%f\n", 1000 * s}' >> "$results"
done

first="isocast ${accels[0]}"
echo "| renderer | ms per frame (median of $rounds) | Mrays/s | × isocast ${accels[0]} |"
echo "|---|---|---|---|"
sort -t, -k1,1 -s "$results" | awk -F, -v px=$((size * size)) -v first="$first" '
  { v[$1] = v[$1] " " $2; if (!($1 in seen)) { seen[$1] = 1; order[n++] = $1 } }
  function median(s,   a, k, i, j, t) {
    k = split(s, a, " ")
    for (i = 1; i <= k; i++) for (j = i + 1; j <= k; j++) if (a[j] < a[i]) { t = a[i]; a[i] = a[j]; a[j] = t }
    return k % 2 ? a[(k + 1) / 2] : (a[k / 2] + a[k / 2 + 1]) / 2
  }
  END {
    for (i = 0; i < n; i++) m[order[i]] = median(v[order[i]])
    for (i = 0; i < n; i++) {
      r = order[i]
      printf "| %s | %.1f | %.2f | %.2f |\n", r, m[r], px / m[r] / 1000, m[first] / m[r]
    }
  }'
echo "size ${size}x$size, $threads threads; images in $out" >&2
