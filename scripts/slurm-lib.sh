# Shared by scripts/slurm-up and scripts/slurm-down (sourced, not run).
# The local single-node test cluster lives under target/slurm/ of this checkout.

S="$PWD/target/slurm"          # the caller has cd'ed to the repository root
CONF="$S/slurm.conf"
MUNGE_DIR="$S/munge"
MUNGE_SOCK="$MUNGE_DIR/munge.socket.2"
MUNGE_PID="$MUNGE_DIR/munged.pid"
CTLD_PID="$S/run/slurmctld.pid"
SLURMD_PID="$S/run/slurmd.pid"

say() { printf 'slurm: %s\n' "$*" >&2; }

# Pids of live processes running program $2 (the command's first word ends in
# it) with $1 on their command line. One `ps` call: scanning /proc by hand is
# slow in a gVisor sandbox (about 0.3 s a pass here).
pids_of() {
  local mark=$1 prog=$2 pid cmd first
  while read -r pid cmd; do
    first=${cmd%% *}
    [[ "$first" == *"$prog" && "$cmd" == *"$mark"* ]] && echo "$pid"
  done < <(ps -eo pid=,args=)
  return 0
}

# Pids of slurmstepd processes started by our slurmd (it passes its
# environment, which has SLURM_CONF=$CONF, on to them).
our_stepds() {
  local p
  for p in $(pgrep -x slurmstepd); do
    { tr '\0' '\n' < "/proc/$p/environ"; } 2>/dev/null | grep -qxF "SLURM_CONF=$CONF" && echo "$p"
  done
  return 0
}

# Send TERM to the given pids, wait up to $STOP_WAIT s, then KILL what is left.
stop_pids() {
  local pids=("$@") p i alive
  [ ${#pids[@]} -gt 0 ] || return 0
  kill -TERM "${pids[@]}" 2>/dev/null || true
  for ((i = 0; i < ${STOP_WAIT:-15} * 10; i++)); do
    alive=0
    for p in "${pids[@]}"; do [ -e "/proc/$p" ] && alive=1; done
    [ $alive = 1 ] || return 0
    sleep 0.1
  done
  say "still running after ${STOP_WAIT:-15}s, sending KILL to ${pids[*]}"
  kill -KILL "${pids[@]}" 2>/dev/null || true
  sleep 0.5
}

# Our daemons, whether or not their pid files are right.
ctld_pids() { pids_of "$CONF" slurmctld; }
slurmd_pids() { pids_of "$CONF" slurmd; }
munged_pids() { pids_of "$MUNGE_SOCK" munged; }

# Descendants of the given pids.
descendants() {
  local want=" $* " found=1 pid ppid
  local -a out=()
  while [ $found = 1 ]; do
    found=0
    while read -r pid ppid; do
      [[ "$want" == *" $pid "* ]] && continue
      if [[ "$want" == *" $ppid "* ]]; then
        want+="$pid "; out+=("$pid"); found=1
      fi
    done < <(ps -eo pid=,ppid=)
  done
  echo "${out[@]}"
}

# Stop this checkout's daemons: slurmd, slurmctld, munged; remove their pid
# files and the munge socket. With $1 "daemons", running jobs' slurmstepd
# processes are left alone (a restarted slurmd takes them up again); with
# "jobs", every job is cancelled first (while slurmctld still answers) and
# whatever is left of the steps and their processes is killed.
stop_all() {
  local i stepds
  if [ "${1:-}" = jobs ] && [ -n "$(ctld_pids)" ]; then
    local ids
    ids=$(SLURM_CONF=$CONF timeout 10 squeue -h -o %F 2>/dev/null | sort -u | tr '\n' ' ') || ids=
    if [ -n "${ids// /}" ]; then
      say "cancelling jobs: $ids"
      # shellcheck disable=SC2086
      SLURM_CONF=$CONF timeout 10 scancel $ids 2>/dev/null || true
      for ((i = 0; i < 100; i++)); do
        [ -z "$(our_stepds)" ] && break
        sleep 0.1
      done
    fi
  fi
  # slurmd first, so that it starts no more steps; then what is left of them.
  # shellcheck disable=SC2046
  stop_pids $(slurmd_pids)
  if [ "${1:-}" = jobs ]; then
    stepds=$(our_stepds)
    if [ -n "$stepds" ]; then
      # shellcheck disable=SC2046,SC2086
      stop_pids $(descendants $stepds) $stepds
    fi
  fi
  # shellcheck disable=SC2046
  stop_pids $(ctld_pids)
  # shellcheck disable=SC2046
  stop_pids $(munged_pids)
  rm -f "$SLURMD_PID" "$CTLD_PID" "$MUNGE_PID" "$MUNGE_SOCK" "$MUNGE_SOCK.lock"
  return 0
}
