#!/usr/bin/env bash
# End-to-end test of assets/deploy/slurm/submit.sh on a one-node Slurm cluster that this script
# starts itself (Debian packages slurm-wlm and munge; root, no systemd, no cgroups).
#   tests/deploy/slurm_test.sh [INCISE-BINARY]      (or INCISE=... in the environment)
# It starts munged, slurmctld and slurmd in a fresh temporary folder, on free ports, submits a
# two-shard sweep of a small phantom-slab cut, waits for the array and its merge, and checks that
# the merged sweep.json has every run with status ok. The daemons are stopped and the folder
# removed on exit. Exit status: 0 pass, 1 fail, 77 skip (no Slurm or munge, not root, or the
# daemons do not start here).
set -uo pipefail

skip() { echo "SKIP: $*" >&2; exit 77; }
fail() { echo "FAIL: $*" >&2; exit 1; }

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
submit="$repo/assets/deploy/slurm/submit.sh"
incise=${1:-${INCISE:-}}
[ -n "$incise" ] || fail "usage: $0 INCISE-BINARY (or set INCISE)"
[ -x "$incise" ] || fail "$incise: not an executable"
incise=$(cd "$(dirname "$incise")" && pwd)/$(basename "$incise")
[ -x "$submit" ] || fail "$submit: missing or not executable"

# Daemons and client commands are looked up on PATH and in the Debian locations.
export PATH="$PATH:/usr/sbin:/sbin"
for cmd in munged munge unmunge slurmctld slurmd sbatch squeue sinfo scontrol scancel; do
  command -v "$cmd" >/dev/null 2>&1 ||
    skip "$cmd not found (apt-get install slurm-wlm munge)"
done
command -v python3 >/dev/null 2>&1 || skip "python3 not found (reads sweep.json)"
[ "$(id -u)" -eq 0 ] || skip "slurmd and slurmctld run as root here (SlurmUser=root); run as root"

# A Slurm job or an outer cluster must not leak into this one.
for v in $(compgen -e); do
  case "$v" in SLURM_* | SBATCH_* | SQUEUE_* | SINFO_* | SRUN_* | SALLOC_*) unset "$v" ;; esac
done

tmp=$(mktemp -d "${TMPDIR:-/tmp}/incise-slurm.XXXXXX") || fail "mktemp failed"
chmod 755 "$tmp" # munged wants its socket's folder searchable by everyone
started=0
cleanup() {
  local rc=$?
  if [ "$started" = 1 ]; then
    scancel --quiet --full --user=root >/dev/null 2>&1 || true
    scontrol shutdown >/dev/null 2>&1 || true
  fi
  local f p
  for f in slurmd slurmctld munged; do
    [ -f "$tmp/run/$f.bgpid" ] || continue
    p=$(cat "$tmp/run/$f.bgpid")
    kill "$p" 2>/dev/null || continue
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null || true
  done
  wait 2>/dev/null
  rm -rf "$tmp"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

show_logs() {
  local f
  for f in "$tmp"/log/* "$tmp"/out/*.log; do
    [ -f "$f" ] || continue
    echo "----- $f (last 20 lines)" >&2
    tail -n 20 "$f" >&2
  done
}

mkdir -p "$tmp/munge" "$tmp/run" "$tmp/log" "$tmp/state" "$tmp/spool"
chmod 700 "$tmp/munge"
chmod 755 "$tmp/run"

# --- munge ---------------------------------------------------------------------------------
if command -v mungekey >/dev/null 2>&1; then
  mungekey --create --keyfile="$tmp/munge/munge.key" >"$tmp/log/mungekey.out" 2>&1
else # munge before 0.5.14 has no mungekey; a key is any 1 KiB of random bytes
  (umask 077 && dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1) >"$tmp/log/mungekey.out" 2>&1
fi || { show_logs; skip "could not create a munge key"; }
munge_socket="$tmp/run/munge.socket"
munged --foreground --force --key-file="$tmp/munge/munge.key" --socket="$munge_socket" \
  --pid-file="$tmp/run/munged.pid" --log-file="$tmp/log/munged.log" \
  --seed-file="$tmp/munge/munged.seed" >"$tmp/log/munged.out" 2>&1 &
echo $! >"$tmp/run/munged.bgpid"
for _ in $(seq 50); do [ -S "$munge_socket" ] && break; sleep 0.1; done
if ! munge --socket="$munge_socket" --no-input 2>/dev/null |
  unmunge --socket="$munge_socket" >/dev/null 2>&1; then
  show_logs
  skip "munged does not start or does not answer here"
fi

# --- slurm ---------------------------------------------------------------------------------
free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
ctld_port=$(free_port) d_port=$(free_port)
while [ "$d_port" = "$ctld_port" ]; do d_port=$(free_port); done
host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo)
# sweep.sbatch asks for 2 CPUs and 8 GB. Memory is not a consumable resource here (CR_Core, no
# cgroups), so the node claims at least that much, and config_overrides keeps slurmd from
# draining a node that has less than it claims.
[ "$cpus" -ge 2 ] || cpus=2
[ "$mem" -ge 16384 ] || mem=16384
conf="$tmp/slurm.conf"
cat >"$conf" <<EOF
ClusterName=incise-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$munge_socket
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/run/slurmctld.pid
SlurmdPidFile=$tmp/run/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
SlurmdParameters=config_overrides
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
MessageTimeout=30
MailProg=/bin/true
SlurmctldDebug=info
SlurmdDebug=info
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$conf"

started=1
slurmctld -D -f "$conf" >"$tmp/log/slurmctld.out" 2>&1 &
echo $! >"$tmp/run/slurmctld.bgpid"
slurmd -D -N "$host" -f "$conf" >"$tmp/log/slurmd.out" 2>&1 &
echo $! >"$tmp/run/slurmd.bgpid"
state=""
for _ in $(seq 60); do
  state=$(sinfo -h -N -n "$host" -o %T 2>/dev/null | head -n 1)
  case "$state" in idle*) break ;; esac
  for f in slurmctld slurmd; do
    kill -0 "$(cat "$tmp/run/$f.bgpid")" 2>/dev/null || { show_logs; skip "$f exited at start"; }
  done
  sleep 0.5
done
case "$state" in
  idle*) ;;
  *) show_logs; skip "the node did not come up idle in 30 s (state: ${state:-none})" ;;
esac
echo "slurm: node $host idle (CPUs=$cpus, ports $ctld_port/$d_port)"

# --- the sweep -----------------------------------------------------------------------------
cat >"$tmp/slab.yaml" <<'EOF'
name: slab-cut
volume:
  source: "phantom:slab?x=30&y=20&z=10&spacing=2"
  crop: none
tissues:
  - {name: tissue, iso: 500}
simulation:
  spacing_mm: 2
  dt: 0.1
  steps: 10
  gravity: [0, 0, -9810]
instruments:
  - name: scalpel
    blade: {length_mm: 20}
    trajectory:
      interpolation: linear
      keyframes:
        - {t: 0, tip: [-8, 0.3, 8], direction: [0, 0, -1], normal: [0, 1, 0]}
        - {t: 0.2, tip: [-8, 0.3, 2]}
        - {t: 0.8, tip: [8, 0.3, 2]}
        - {t: 1, tip: [8, 0.3, 8]}
target:
  path: [[-8, 0.3, 5], [8, 0.3, 5]]
  depth_mm: 3
  tolerance_mm: 1
cut:
  mode: split
report:
  html: false
EOF

out="$tmp/out"
(cd "$tmp" && INCISE="$incise" "$submit" 2 "$out" -- "$tmp/slab.yaml" \
  --vary simulation.spacing_mm=2,1.5) >"$tmp/log/submit.out" 2>&1 ||
  { cat "$tmp/log/submit.out" >&2; show_logs; fail "submit.sh failed"; }
cat "$tmp/log/submit.out"

deadline=$((SECONDS + 300))
while :; do
  # On a loaded machine a query can time out now and then; only the deadline ends the wait.
  if queue=$(squeue -h -o '%i %T %r' 2>&1); then
    [ -z "$queue" ] && break
  else
    echo "squeue: $queue (retrying)" >&2
  fi
  if grep -q DependencyNeverSatisfied <<<"$queue"; then
    echo "$queue" >&2; show_logs; fail "a shard failed; the merge can never run"
  fi
  [ "$SECONDS" -lt "$deadline" ] || { echo "$queue" >&2; show_logs; fail "jobs still queued after 300 s"; }
  sleep 1
done

# Every job (the array's tasks and the merge) must have completed with exit code 0.
for _ in $(seq 5); do jobs=$(scontrol -o show job 2>&1) && break; sleep 2; done
echo "$jobs" | awk '{ line = ""
  for (i = 1; i <= NF; ++i) if ($i ~ /^(JobId|ArrayTaskId|JobName|JobState|ExitCode)=/) line = line " " $i
  print " " line }'
bad=$(echo "$jobs" | grep -v 'JobState=COMPLETED .*ExitCode=0:0' || true)
[ -z "$bad" ] || { show_logs; fail "a job did not complete with exit code 0 (above)"; }
[ "$(echo "$jobs" | grep -c 'JobName=incise-sweep ')" -eq 2 ] || { show_logs; fail "expected 2 shard jobs"; }
[ "$(echo "$jobs" | grep -c 'JobName=incise-sweep-merge ')" -eq 1 ] || { show_logs; fail "expected 1 merge job"; }

json="$out/sweep/sweep.json"
[ -f "$json" ] || { show_logs; fail "$json was not written"; }
python3 - "$json" <<'EOF' || { show_logs; fail "$json: not every run is ok"; }
import json, sys
rows = json.load(open(sys.argv[1]))["rows"]
for r in rows:
    print(f"  {r['id']}: {r['values']} status={r['status']} {r.get('reason', '')}")
values = sorted(r["values"].get("simulation.spacing_mm") for r in rows)
ok = len(rows) == 2 and all(r["status"] == "ok" for r in rows) and values == ["1.5", "2"]
sys.exit(0 if ok else 1)
EOF
echo "PASS: the Slurm array and its merge wrote $json with every run ok"
