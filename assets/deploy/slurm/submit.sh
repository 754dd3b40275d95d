#!/usr/bin/env bash
# Submits a sweep as a Slurm job array (one task per shard) and its merge as a job that runs
# once every task succeeded. Usage, on a login node that shares DIR with the compute nodes:
#   assets/deploy/slurm/submit.sh SHARDS DIR -- SWEEP-ARGUMENTS...
# for example
#   assets/deploy/slurm/submit.sh 6 /shared/sweeps/cut -- --file assets/sweeps/cut-accuracy.yaml
# Shard I writes DIR/shard-I; the merge writes DIR/sweep. INCISE names the incise binary
# (default: incise on PATH).
set -euo pipefail
if [ $# -lt 3 ] || [ "$3" != "--" ]; then
  echo "usage: $0 SHARDS DIR -- SWEEP-ARGUMENTS..." >&2
  exit 2
fi
shards=$1 dir=$2
shift 3
case "$shards" in ''|*[!0-9]*|0) echo "$0: SHARDS must be a whole number from 1" >&2; exit 2 ;; esac
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$dir"
# --parsable prints "ID" or, on a multi-cluster setup, "ID;CLUSTER"; --dependency wants the ID.
array=$(sbatch --parsable --array=0-$((shards - 1)) --output="$dir/shard-%a.log" \
  "$here/sweep.sbatch" "$shards" "$dir" "$@")
array=${array%%;*}
# A failed shard makes afterok unsatisfiable; without --kill-on-invalid-dep the merge would stay
# pending (DependencyNeverSatisfied) until someone cancels it.
merge=$(sbatch --parsable --dependency=afterok:"$array" --kill-on-invalid-dep=yes \
  --output="$dir/merge.log" "$here/merge.sbatch" "$shards" "$dir")
merge=${merge%%;*}
echo "submitted array $array ($shards shards) and merge $merge; results in $dir/sweep"
