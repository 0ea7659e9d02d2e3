#!/usr/bin/env bash
# A one-node Slurm cluster on loopback, in a folder of its own: munge for
# authentication, slurmctld and slurmd, job completion records for sacct.
# Nothing outside the folder is read or written (no /etc/slurm, no /run/munge).
#
#   tools/slurm/local-cluster.sh start DIR   # prints "export SLURM_CONF=DIR/slurm.conf"
#   tools/slurm/local-cluster.sh stop DIR
#
# Needs Debian's slurm-wlm and munge (tools/install-deps.sh). The daemons run
# as the calling user; as root, munged needs --force, which is given. Every
# folder above DIR must be searchable by all (munge checks its socket's path).
set -euo pipefail

action=${1:?start or stop}
dir=$(realpath -m "${2:?the cluster folder}")

fail() { echo "local-cluster: $*" >&2; exit 1; }

stop_pid() {
  local f=$1
  [ -f "$f" ] || return 0
  local pid; pid=$(cat "$f" 2>/dev/null || true)
  [ -n "$pid" ] || return 0
  kill "$pid" 2>/dev/null || return 0
  for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.1; done
  kill -9 "$pid" 2>/dev/null || true
}

free_port() {
  local p
  for _ in $(seq 200); do
    p=$((20000 + RANDOM % 30000))
    if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then echo "$p"; return 0; fi
  done
  fail "no free TCP port found on 127.0.0.1"
}

case "$action" in
stop)
  stop_pid "$dir/slurmd.pid"
  stop_pid "$dir/slurmctld.pid"
  stop_pid "$dir/munge-socket/munged.pid"
  exit 0
  ;;
start) ;;
*) fail "unknown action $action (start or stop)" ;;
esac

for tool in munged mungekey slurmctld slurmd sinfo; do
  command -v "$tool" >/dev/null 2>&1 || [ -x "/usr/sbin/$tool" ] || fail "$tool is not installed (run tools/install-deps.sh)"
done
PATH=$PATH:/usr/sbin

# munge refuses a key readable by others, and a socket that others cannot
# reach (every folder above it searchable by all) or could replace.
mkdir -p "$dir"/{munge-key,munge-socket,state,spool,log}
chmod 0755 "$dir" "$dir/munge-socket"
chmod 0700 "$dir/munge-key" "$dir/log"
if [ ! -f "$dir/munge-key/munge.key" ]; then
  dd if=/dev/urandom of="$dir/munge-key/munge.key" bs=1024 count=1 status=none
  chmod 0400 "$dir/munge-key/munge.key"
fi
sock="$dir/munge-socket/munge.socket"
force=()
[ "$(id -u)" -eq 0 ] && force=(--force)
munged "${force[@]}" --key-file="$dir/munge-key/munge.key" --socket="$sock" --pid-file="$dir/munge-socket/munged.pid" \
  --log-file="$dir/log/munged.log" --seed-file="$dir/munge-key/munged.seed" \
  || fail "munged did not start: $(tail -n 3 "$dir/log/munged.log" 2>/dev/null | tr '\n' ' ')"

user=$(id -un)
cpus=$(nproc)
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))
ctld_port=$(free_port)
slurmd_port=$(free_port)
while [ "$slurmd_port" = "$ctld_port" ]; do slurmd_port=$(free_port); done

cat > "$dir/slurm.conf" <<CONF
ClusterName=motiontf-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.txt
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
DefMemPerCPU=$((mem_mb / cpus))
ReturnToService=2
MpiDefault=none
PlugStackConfig=$dir/plugstack.conf
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=local Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
: > "$dir/plugstack.conf"
export SLURM_CONF="$dir/slurm.conf"

slurmctld -f "$SLURM_CONF" -i || fail "slurmctld did not start: $(tail -n 3 "$dir/log/slurmctld.log" 2>/dev/null | tr '\n' ' ')"
slurmd -f "$SLURM_CONF" -N localhost || fail "slurmd did not start: $(tail -n 3 "$dir/log/slurmd.log" 2>/dev/null | tr '\n' ' ')"

# Up when the node is idle (or mixed) in sinfo.
for _ in $(seq 150); do
  state=$(sinfo -h -N -o %t 2>/dev/null | head -n 1 || true)
  case "$state" in idle|mix|alloc) echo "export SLURM_CONF=$SLURM_CONF"; exit 0 ;; esac
  sleep 0.2
done
fail "the node did not come up within 30 s (state '${state:-none}'); slurmctld: $(tail -n 2 "$dir/log/slurmctld.log" 2>/dev/null | tr '\n' ' ') slurmd: $(tail -n 2 "$dir/log/slurmd.log" 2>/dev/null | tr '\n' ' ')"
