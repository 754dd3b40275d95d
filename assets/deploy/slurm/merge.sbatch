#!/usr/bin/env bash
# Joins the shards of a sweep once every array task succeeded (submit.sh makes it depend on
# the array with afterok).
#SBATCH --job-name=incise-sweep-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=00:30:00
set -euo pipefail
shards=$1 dir=$2
parts=()
for ((i = 0; i < shards; ++i)); do parts+=("$dir/shard-$i"); done
"${INCISE:-incise}" sweep-merge "${parts[@]}" --out "$dir/sweep" --force
