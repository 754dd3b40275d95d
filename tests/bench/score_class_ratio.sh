#!/usr/bin/env bash
# Scoring a class against scoring its trainees one run at a time: writes N trainees like the
# built-in expert (assets/class/make_trainees.py --class N), then times
#   incise score-class assets/class/class.yaml DIR --jobs J     (mesh once, J runs at once)
# and N x incise run assets/class/class.yaml --set instruments[0].trajectory.file=...
# (each reads and meshes the scene itself, one after the other), and prints wall and CPU
# seconds of both and their ratios. Extra arguments are --set options for every run.
# Usage: tests/bench/score_class_ratio.sh [N] [J] [--set KEY=VALUE ...]
# (from the repository root, after building build/app/incise)
set -euo pipefail
cd "$(dirname "$0")/../.."
n=${1:-20}; jobs=${2:-2}
shift $(( $# > 2 ? 2 : $# ))
bin=build/app/incise
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 assets/class/make_trainees.py --class "$n" --out "$work/trainees"
sets=(--set 'render=~' --set report.html=false "$@")

t0=$(date +%s.%N)
/usr/bin/time -f "%U %S" -o "$work/class.time" \
  "$bin" score-class assets/class/class.yaml "$work/trainees" --out "$work/class" --jobs "$jobs" --quiet "${sets[@]}" >/dev/null
t1=$(date +%s.%N)
class_wall=$(echo "$t1 - $t0" | bc -l)
class_cpu=$(awk '{print $1 + $2}' "$work/class.time")

single_wall=0; single_cpu=0
for f in "$work"/trainees/*.csv; do
  s0=$(date +%s.%N)
  /usr/bin/time -f "%U %S" -o "$work/one.time" \
    "$bin" run assets/class/class.yaml --out "$work/one" --force --quiet "${sets[@]}" \
    --set "instruments[0].trajectory.file=$f" >/dev/null 2>&1
  s1=$(date +%s.%N)
  single_wall=$(echo "$single_wall + $s1 - $s0" | bc -l)
  single_cpu=$(echo "$single_cpu + $(awk '{print $1 + $2}' "$work/one.time")" | bc -l)
done
printf 'trainees %d, score-class --jobs %d: wall %.1f s, CPU %.1f s; %d single runs: wall %.1f s, CPU %.1f s\n' \
  "$n" "$jobs" "$class_wall" "$class_cpu" "$n" "$single_wall" "$single_cpu"
printf 'ratio class / single runs: wall %.3f, CPU %.3f; mesh %s ms once\n' \
  "$(echo "$class_wall / $single_wall" | bc -l)" "$(echo "$class_cpu / $single_cpu" | bc -l)" \
  "$(python3 -c "import json; print(round(json.load(open('$work/class/class.json'))['timing']['mesh_ms']))")"
