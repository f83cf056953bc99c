#!/usr/bin/env bash
# A real single-node Slurm cluster for the tests, with every file of its own in one folder:
#   tests/slurm/cluster.sh start DIR   installs Debian's slurm-wlm and munge if missing, starts munged, slurmctld
#                                      and slurmd (as root), waits until the node is idle, and writes DIR/env
#                                      (source it: SLURM_CONF points the client commands at this cluster)
#   tests/slurm/cluster.sh stop DIR    stops the daemons it started, by their pid files
# No cgroups are needed (proctrack/linuxproc, task/none); the node's CPUs and memory come from `slurmd -C`.
set -euo pipefail

cmd="${1:-}"
dir="${2:-}"
if [[ -z "$cmd" || -z "$dir" ]]; then
  echo "usage: $0 start|stop DIR" >&2
  exit 2
fi

stop() {
  local d="$1"
  for name in slurmd slurmctld munged; do
    local pidfile="$d/run/$name.pid"
    [[ -f "$pidfile" ]] || continue
    local pid
    pid="$(cat "$pidfile" 2>/dev/null || true)"
    if [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -9 "$pid" 2>/dev/null || true
    fi
    rm -f "$pidfile"
  done
}

if [[ "$cmd" == stop ]]; then
  stop "$dir"
  exit 0
fi
[[ "$cmd" == start ]] || { echo "$0: unknown command '$cmd' (start or stop)" >&2; exit 2; }

if [[ "$(id -u)" -ne 0 ]]; then
  echo "$0: the test cluster runs its daemons as root (slurmd must); run as root" >&2
  exit 1
fi
missing=()
for p in slurm-wlm munge; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "cluster.sh: installing ${missing[*]}" >&2
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

mkdir -p "$dir"/{run,log,state,spool,munge}
dir="$(cd "$dir" && pwd)"
stop "$dir"  # a cluster left behind in the same folder

# Free TCP ports for slurmctld and slurmd (another cluster may run on this machine).
read -r ctld_port slurmd_port < <(python3 - <<'EOF'
import socket
socks = [socket.socket() for _ in range(2)]
for s in socks: s.bind(("127.0.0.1", 0))
print(*[s.getsockname()[1] for s in socks])
EOF
)

host="$(hostname -s)"
node="$(slurmd -C | head -1)"  # NodeName=<host> CPUs=... RealMemory=...
cpus="$(sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' <<<"$node")"
mem="$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$node")"

# munged with its own key, socket and files.
chmod 700 "$dir/munge"
[[ -f "$dir/munge/munge.key" ]] || dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.sock" \
  --pid-file="$dir/run/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munge.seed"

cat >"$dir/slurm.conf" <<EOF
ClusterName=msoltest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge/munge.sock
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=1
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
KillWait=30
MinJobAge=600
MaxArraySize=10001
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
echo "export SLURM_CONF=$dir/slurm.conf" >"$dir/env"
export SLURM_CONF="$dir/slurm.conf"

slurmctld -f "$SLURM_CONF" -i
slurmd -f "$SLURM_CONF"
for _ in $(seq 300); do
  if sinfo -h -N -o '%t' 2>/dev/null | grep -q '^idle'; then
    echo "cluster.sh: node $host up ($cpus CPUs, $mem MB) in $dir" >&2
    exit 0
  fi
  sleep 0.1
done
echo "cluster.sh: the node did not come up within 30 s; logs in $dir/log:" >&2
tail -5 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
stop "$dir"
exit 1
