#!/usr/bin/env bash
# Runs docs/slurm/figure1.sbatch -- the file users submit, not a copy -- on a one-node Slurm
# started here, merges its shards with the merge job docs/slurm/README.md gives users, and
# checks the merged outputs equal an unsharded run of the same sweep byte for byte.
#
# Usage (as root; ./run-tests runs it when TUTELAGE_SLURM=1):
#   nice -n 19 tests/slurm/check.sh
# The sweep is small by default (panel B, 8 seeds, 100 episodes: 32 runs, in 4 shards); the
# environment changes it: TUTELAGE_SLURM_PANEL, _SEEDS, _EPISODES, _SHARDS, _TIMEOUT (seconds
# for the array and for the merge job), _PORT (slurmctld's; slurmd takes the next one),
# TUTELAGE_SLURM_KEEP=1 keeps the temporary folder (configuration, logs, outputs).
#
# It installs slurm-wlm and munge (apt-get) if they are missing, and starts its own munged,
# slurmctld and slurmd from a configuration it writes into a temporary folder, named by
# SLURM_CONF and its own munge socket and key: a Slurm or munge the machine already has keeps
# its configuration, key and daemons. It stops what it started and removes the folder on any
# exit, and exits non-zero with a line saying what failed.
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
cd "$repo"

PANEL=${TUTELAGE_SLURM_PANEL:-b}
SEEDS=${TUTELAGE_SLURM_SEEDS:-8}
EPISODES=${TUTELAGE_SLURM_EPISODES:-100}
SHARDS=${TUTELAGE_SLURM_SHARDS:-4}
TIMEOUT=${TUTELAGE_SLURM_TIMEOUT:-1800}
# Not Slurm's 6817/6818, so that a real slurmctld on this machine is neither disturbed nor
# mistaken for ours.
CTLD_PORT=${TUTELAGE_SLURM_PORT:-16817}
SLURMD_PORT=$((CTLD_PORT + 1))

say() { printf '[slurm check %s] %s\n' "$(date -u +%H:%M:%S)" "$*"; }
fail() {
  printf '[slurm check] FAILED: %s\n' "$*" >&2
  exit 1
}
# Seconds since $1 (an $EPOCHREALTIME), one decimal.
since() { awk -v a="$1" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.1f", b - a }'; }

[ "$(id -u)" -eq 0 ] || fail "run it as root: it installs Slurm, and slurmd must be root to start jobs"

# --- Slurm and munge, from the distribution's packages ------------------------------------
missing=()
for c in sbatch squeue scontrol slurmctld slurmd; do
  command -v "$c" >/dev/null || { missing+=(slurm-wlm); break; }
done
command -v munged >/dev/null || missing+=(munge)
if [ ${#missing[@]} -gt 0 ]; then
  say "installing ${missing[*]} (apt-get)"
  apt-get update -qq
  # The packages' own services (if the machine lets postinst start them) are not used: ours
  # run from the temporary folder below.
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null \
    || fail "apt-get install ${missing[*]} failed"
fi
# Not `sbatch --version`: without a configuration the clients look for one in DNS and fail.
slurm_version=$(slurmd -V)

# --- host-sim, built as a user builds it --------------------------------------------------
say "building host-sim (release)"
cargo build -p host-sim --release --quiet || fail "cargo build -p host-sim --release failed"
host_sim="${CARGO_TARGET_DIR:-$repo/target}/release/host-sim"
[ -x "$host_sim" ] || fail "no $host_sim after the build"
# The sbatch file's default binary is ./target/release/host-sim; name it only when the
# build went elsewhere, so that the default is what is tested.
if [ -n "${CARGO_TARGET_DIR:-}" ]; then export TUTELAGE_HOST_SIM=$host_sim; fi

# --- a temporary folder for everything, and cleaning up whatever happens -------------------
work=$(mktemp -d /tmp/tutelage-slurm.XXXXXX)
mkdir -p "$work"/{munge,ctld,slurmd,log,jobs,shards}
# munged serves any local user, so it wants its socket's folders searchable by all (and its
# key's not writable by others); listing them is left to root.
chmod 711 "$work" "$work/munge"
pids=()    # the daemons started here, in start order
job_ids=() # the jobs submitted here

stop() { # pid: TERM, up to 10 s, then KILL
  kill -TERM "$1" 2>/dev/null || return 0
  for _ in $(seq 100); do
    kill -0 "$1" 2>/dev/null || break
    sleep 0.1
  done
  kill -KILL "$1" 2>/dev/null || true
  wait "$1" 2>/dev/null || true
}
cleanup() {
  local rc=$?
  trap - EXIT
  set +e
  if [ ${#job_ids[@]} -gt 0 ] && [ -e "$work/slurm.conf" ]; then
    # Jobs still queued or running would outlive slurmd in their slurmstepd.
    scancel "${job_ids[@]}" 2>/dev/null
    for _ in $(seq 50); do
      [ -z "$(squeue -h -j "$(IFS=,; echo "${job_ids[*]}")" 2>/dev/null)" ] && break
      sleep 0.2
    done
  fi
  if [ "$rc" -ne 0 ]; then
    for f in "$work"/jobs/*.out "$work"/log/slurmctld.log "$work"/log/slurmd.log \
      "$work"/log/munged.log; do
      [ -s "$f" ] || continue
      printf '\n--- last lines of %s\n' "${f#"$work"/}" >&2
      tail -n 15 "$f" >&2
    done
  fi
  local i
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do stop "${pids[i]}"; done
  if [ -n "${TUTELAGE_SLURM_KEEP:-}" ]; then
    echo "[slurm check] kept $work" >&2
  else
    rm -rf "$work"
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Waits until command "$2..." succeeds, for at most $1 seconds.
wait_for() {
  local limit=$1
  shift
  local start=$SECONDS
  until "$@" >/dev/null 2>&1; do
    [ $((SECONDS - start)) -lt "$limit" ] || return 1
    sleep 0.5
  done
}
port_free() { ! (: </dev/tcp/127.0.0.1/"$1") 2>/dev/null; }

# --- munged with its own key and socket ----------------------------------------------------
sock=$work/munge/munge.socket
key=$work/munge/munge.key
dd if=/dev/urandom of="$key" bs=1024 count=1 status=none
chmod 400 "$key"
munged --foreground --socket="$sock" --key-file="$key" --pid-file="$work/munge/munged.pid" \
  --seed-file="$work/munge/munged.seed" --log-file="$work/log/munged.log" \
  >>"$work/log/munged.log" 2>&1 &
pids+=($!)
munge_round_trip() { munge --socket="$sock" --no-input | unmunge --socket="$sock"; }
wait_for 20 munge_round_trip || fail "munged did not answer on $sock"

# --- a one-node configuration: this machine as it is --------------------------------------
for p in "$CTLD_PORT" "$SLURMD_PORT"; do
  port_free "$p" || fail "port $p is in use; choose others with TUTELAGE_SLURM_PORT"
done
# slurmd -C prints this machine's node line (name, CPUs, sockets, cores, threads, memory) as
# slurmd itself will detect it; a node whose configuration claims more than it finds is
# drained. Nine tenths of the memory leave room for a memory count that changes a little.
node_line=$(slurmd -C | head -n 1)
node=$(sed -n 's/^NodeName=\([^ ]*\).*/\1/p' <<<"$node_line")
mem=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$node_line")
cpus=$(sed -n 's/.* CPUs=\([0-9]*\).*/\1/p' <<<"$node_line")
if [ -z "$node" ] || [ -z "$mem" ] || [ -z "$cpus" ]; then fail "cannot read slurmd -C: $node_line"; fi
node_line=${node_line/RealMemory=$mem/RealMemory=$((mem * 9 / 10))}
export SLURM_CONF=$work/slurm.conf
cat >"$SLURM_CONF" <<EOF
# Written by tests/slurm/check.sh for one check; removed with it.
ClusterName=tutelage-check
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$sock
StateSaveLocation=$work/ctld
SlurmdSpoolDir=$work/slurmd
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
# No cgroups: they are often unavailable in containers and VMs, and nothing here needs
# enforced limits.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# Without an accounting database, finished jobs are known only while slurmctld keeps them:
# an hour is longer than any check.
MinJobAge=3600
# Jobs share the node CPU by CPU (the default would give each job the whole node).
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
$node_line NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=check Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF

say "starting slurmctld and slurmd ($slurm_version; node $node: $cpus CPUs, ${mem} MB)"
slurmctld -D -i >>"$work/log/slurmctld.out" 2>&1 &
pids+=($!)
wait_for 30 scontrol ping || fail "slurmctld did not answer on port $CTLD_PORT"
slurmd -D -N "$node" >>"$work/log/slurmd.out" 2>&1 &
pids+=($!)
node_idle() { sinfo -h -n "$node" -o %T | grep -qx idle; }
wait_for 60 node_idle || fail "node $node is not idle: $(sinfo -h -N -o '%N %T %E')"

# --- the array, then the merge job, both as docs/slurm/README.md tells users --------------
# The file asks 4 CPUs a task, for a cluster's nodes; this node has $cpus, so each task gets
# one and tasks run side by side. --output points the logs here rather than at ./logs.
say "submitting docs/slurm/figure1.sbatch: panel $PANEL, $SEEDS seeds, $EPISODES episodes, $SHARDS shards"
t_submit=$EPOCHREALTIME
jid=$(TUTELAGE_SHARDS=$SHARDS TUTELAGE_OUT=$work/shards \
  sbatch --parsable --array="1-$SHARDS" --cpus-per-task=1 \
  --output="$work/jobs/fig1-%A_%a.out" \
  docs/slurm/figure1.sbatch --panel "$PANEL" --seeds "$SEEDS" --episodes "$EPISODES") \
  || fail "sbatch of docs/slurm/figure1.sbatch failed"
job_ids+=("$jid")
mjid=$(sbatch --parsable --dependency="afterok:$jid" --output="$work/jobs/merge-%j.out" \
  --wrap "$host_sim merge $work/shards/* --out $work/merged") \
  || fail "sbatch of the merge job failed"
job_ids+=("$mjid")
say "array job $jid, merge job $mjid (afterok:$jid)"

# " task K STATE (exit E);" for each record of `scontrol -o show job` on stdin.
states() {
  awk '{ t = ""; s = ""; e = ""
         for (i = 1; i <= NF; i++) {
           if ($i ~ /^ArrayTaskId=/) t = " task " substr($i, 13)
           if ($i ~ /^JobState=/) s = substr($i, 10)
           if ($i ~ /^ExitCode=/) e = substr($i, 10)
         }
         printf "%s %s (exit %s);", t, s, e }'
}
# Waits until job $1 (every task of an array) has left the queue, then checks that it has
# $2 records and that each COMPLETED with exit code 0.
wait_job() {
  local id=$1 expect=$2 start=$SECONDS
  while [ -n "$(squeue -h -j "$id" 2>/dev/null)" ]; do
    if [ $((SECONDS - start)) -ge "$TIMEOUT" ]; then
      fail "job $id still queued or running after $TIMEOUT s: $(squeue -h -j "$id" -o '%i %T %r' | tr '\n' ';')"
    fi
    sleep 1
  done
  local records
  records=$(scontrol -o show job "$id") || fail "slurmctld does not know job $id any more"
  local n ok
  n=$(grep -c . <<<"$records")
  ok=$(grep -c 'JobState=COMPLETED .*ExitCode=0:0' <<<"$records" || true)
  if [ "$n" -ne "$expect" ] || [ "$ok" -ne "$expect" ]; then
    fail "job $id: $ok of $expect completed with exit code 0:$(states <<<"$records")"
  fi
}
wait_job "$jid" "$SHARDS"
t_array=$(since "$t_submit")
wait_job "$mjid" 1
t_merge=$(since "$t_submit")
say "array done $t_array s after submission; merge job done by $t_merge s"
for k in $(seq "$SHARDS"); do
  log=$work/jobs/fig1-${jid}_$k.out
  [ -s "$log" ] || fail "no log from array task $k ($log)"
  grep -q "^shard $k/$SHARDS: " "$log" || fail "array task $k did not run shard $k/$SHARDS: $(cat "$log")"
  line=$(grep "^shard $k/$SHARDS: " "$log")
  printf '  task %s: %s\n' "$k" "${line% (combine the shards*}"
done
printf '  merge: %s\n' "$(grep '^merged ' "$work"/jobs/merge-"$mjid".out)"

# --- the same sweep, unsharded, outside Slurm ----------------------------------------------
say "the same sweep unsharded, outside Slurm (all $cpus CPUs)"
t_whole=$EPOCHREALTIME
"$host_sim" experiment --panel "$PANEL" --seeds "$SEEDS" --episodes "$EPISODES" --quiet \
  --out "$work/whole" >"$work/log/whole.out" 2>&1 || fail "the unsharded run failed: $(tail -n 5 "$work/log/whole.out")"
t_whole=$(since "$t_whole")
printf '  %s\n' "$(grep ' runs in ' "$work/log/whole.out")"

# --- merged == unsharded, every file, every byte -------------------------------------------
# Nothing is excluded: the shards, the merge and the unsharded run are one binary, so even
# manifest.json's build stamp (made_by: version and commit) must agree, and the shards ran
# one thread each against the unsharded run's $cpus, so equal files also mean the results do
# not depend on threads. The row count guards against two equally empty outputs.
rows() { tail -n +2 "$1" | grep -c .; }
sharded=0
for k in $(seq "$SHARDS"); do
  r=$(rows "$work/shards/$k/runs.csv") || fail "shard $k wrote no rows"
  sharded=$((sharded + r))
done
whole=$(rows "$work/whole/runs.csv") || fail "the unsharded run wrote no rows"
[ "$sharded" -eq "$whole" ] || fail "the shards hold $sharded rows, the unsharded run $whole"
[ -s "$work/merged/summary.json" ] || fail "the merge wrote no summary.json"
cmp "$work/whole/summary.json" "$work/merged/summary.json" \
  || fail "merged summary.json differs from the unsharded run's"
diff -r -q "$work/whole" "$work/merged" || fail "the merged folder differs from the unsharded run's"
files=$(cd "$work/merged" && printf '%s ' *)
say "passed: merged == unsharded, byte for byte: ${files% } ($whole rows)"
say "times: array $t_array s (submission to its last task), merge job done by $t_merge s; unsharded run $t_whole s"
