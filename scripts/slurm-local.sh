#!/usr/bin/env bash
# Start or stop a throwaway one-node Slurm cluster on this machine, for the CI
# test of `build-corpus slurm` (issue 19). Meant for a root shell in a Debian
# container without systemd: the daemons are started directly.
#
#   scripts/slurm-local.sh start STATE_DIR   # then: . STATE_DIR/env
#   scripts/slurm-local.sh stop  STATE_DIR
#
# Everything (munge key and socket, slurm.conf, state, spool, logs, pid files)
# lives under STATE_DIR; nothing is written to /etc (apart from what installing
# the Debian packages writes, when they are missing). Clients and daemons find
# the config through SLURM_CONF: `start` prints `export SLURM_CONF=...` and
# writes the same line to STATE_DIR/env. `stop` cancels the cluster's jobs,
# then ends slurmd, slurmctld and munged by their pid files, and nothing else;
# it is safe to run twice or after a failed start.
set -euo pipefail

usage() { echo "usage: $0 start|stop STATE_DIR" >&2; exit 2; }
[ $# -eq 2 ] || usage
cmd=$1
[ "$cmd" = stop ] && [ ! -d "$2" ] && exit 0
mkdir -p "$2"
dir=$(cd "$2" && pwd)
export SLURM_CONF=$dir/slurm.conf

# alive PID NAME: PID is a live (not zombie) process of program NAME.
alive() {
  [ -n "$1" ] && [ "$(cat "/proc/$1/comm" 2>/dev/null)" = "$2" ] \
    && ! grep -q '^State:[[:space:]]*Z' "/proc/$1/status" 2>/dev/null
}
pid_of() { cat "$dir/$1.pid" 2>/dev/null || true; }

# stop_daemon NAME: SIGTERM the pid in $dir/NAME.pid, wait up to 30 s, then SIGKILL.
stop_daemon() {
  local pid i
  pid=$(pid_of "$1")
  if alive "$pid" "$1"; then
    kill "$pid" 2>/dev/null || true
    for i in $(seq 60); do alive "$pid" "$1" || break; sleep 0.5; done
    if alive "$pid" "$1"; then
      echo "slurm-local: $1 (pid $pid) still running after 30 s; sending SIGKILL" >&2
      kill -9 "$pid" 2>/dev/null || true
      for i in $(seq 10); do alive "$pid" "$1" || break; sleep 0.5; done
    fi
  fi
  rm -f "$dir/$1.pid"
}

stop() {
  if alive "$(pid_of slurmctld)" slurmctld; then
    # slurmd leaves running job steps (slurmstepd) behind, so cancel jobs first.
    local jobs i
    jobs=$(timeout 10 squeue -h -o %A 2>/dev/null || true)
    if [ -n "$jobs" ]; then
      # shellcheck disable=SC2086
      timeout 10 scancel $jobs || true
      for i in $(seq 20); do
        [ -z "$(timeout 10 squeue -h -t running,completing -o %A 2>/dev/null)" ] && break
        sleep 0.5
      done
    fi
  fi
  stop_daemon slurmd
  stop_daemon slurmctld
  stop_daemon munged
}

fail() {
  echo "slurm-local: $*" >&2
  for log in munged slurmctld slurmd; do
    [ -f "$dir/log/$log.log" ] && { echo "--- tail $dir/log/$log.log" >&2; tail -n 30 "$dir/log/$log.log" >&2; }
  done
  stop
  exit 1
}

start() {
  if ! command -v sbatch >/dev/null || ! command -v slurmctld >/dev/null \
     || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    local pkgs="slurmd slurmctld munge slurm-client"
    export DEBIAN_FRONTEND=noninteractive
    # shellcheck disable=SC2086
    apt-get install -y --no-install-recommends $pkgs \
      || { apt-get update && apt-get install -y --no-install-recommends $pkgs; }
  fi
  for d in slurmd slurmctld munged; do
    alive "$(pid_of "$d")" "$d" && { echo "slurm-local: $d already running from $dir" >&2; exit 1; }
  done

  mkdir -p "$dir/munge" "$dir/log" "$dir/state" "$dir/spool"
  chmod 755 "$dir" "$dir/munge"  # munged refuses group/world-writable dirs
  if [ ! -s "$dir/munge/munge.key" ]; then
    (umask 077; dd if=/dev/urandom of="$dir/munge/munge.key" bs=1 count=1024 status=none)
  fi
  munged --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
    --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/munge/munged.seed" || fail "munged did not start"

  local host cpus
  host=$(hostname -s)
  cpus=$(nproc)
  cat > "$SLURM_CONF" <<EOF
# Written by scripts/slurm-local.sh: a one-node test cluster.
ClusterName=local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
PlugStackConfig=$dir/plugstack.conf
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=500 State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
  : > "$dir/plugstack.conf"
  echo "export SLURM_CONF=$SLURM_CONF" > "$dir/env"

  slurmctld || fail "slurmctld did not start"
  slurmd || fail "slurmd did not start"

  local i
  for i in $(seq 60); do
    [ "$(sinfo -h -n "$host" -o %t 2>/dev/null)" = idle ] && { echo "export SLURM_CONF=$SLURM_CONF"; return 0; }
    if [ "$i" -ge 5 ]; then  # by now both have written their pid files
      for d in slurmctld slurmd; do alive "$(pid_of $d)" $d || fail "$d exited"; done
    fi
    sleep 1
  done
  sinfo >&2 || true
  fail "node $host not idle after 60 s"
}

case $cmd in
  start) start ;;
  stop) stop ;;
  *) usage ;;
esac
