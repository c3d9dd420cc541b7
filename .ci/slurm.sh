#!/usr/bin/env bash
# A one-node Slurm cluster on this machine (Debian, no systemd), for the tests of
# `dqaas run --executor slurm` (tests/integration/slurm.rs):
#
#     bash .ci/slurm.sh up     # install (apt) and start munged, slurmctld, slurmd; wait for the node
#     bash .ci/slurm.sh down   # stop the daemons `up` started, and only those
#
# Both are idempotent: `up` with the cluster already up (ours or another one that answers)
# does nothing; `down` with nothing started does nothing. The pids of the daemons `up`
# started are kept in $DQAAS_SLURM_STATE (default /run/dqaas-slurm); `down` stops a pid
# only while it still names the same program. Needs root.
set -euo pipefail

STATE=${DQAAS_SLURM_STATE:-/run/dqaas-slurm}
TIMEOUT=${DQAAS_SLURM_TIMEOUT:-60}
CONF=/etc/slurm/slurm.conf
MARK="# written by dqaas .ci/slurm.sh"
NODE=$(hostname -s)

say() { echo "[slurm.sh] $*" >&2; }
fail() {
    say "error: $*"
    tail -n 20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log /var/log/munge/munged.log 2>/dev/null >&2 || true
    exit 1
}

# running NAME: the pid recorded in $STATE/NAME.pid is alive (not a zombie) and is NAME.
running() {
    local f=$STATE/$1.pid p
    [ -s "$f" ] || return 1
    p=$(cat "$f")
    [ "$(cat "/proc/$p/comm" 2>/dev/null)" = "$1" ] || return 1
    ! grep -q '^State:[[:space:]]*[ZX]' "/proc/$p/status" 2>/dev/null
}

# record NAME PIDFILE: wait until the daemon NAME has written PIDFILE, keep its pid as ours.
record() {
    local i p
    for ((i = 0; i < TIMEOUT * 5; i++)); do
        if [ -s "$2" ]; then
            p=$(cat "$2")
            if [ "$(cat "/proc/$p/comm" 2>/dev/null)" = "$1" ]; then
                echo "$p" >"$STATE/$1.pid"
                say "started $1 (pid $p)"
                return 0
            fi
        fi
        sleep 0.2
    done
    fail "$1 did not start (no live pid in $2)"
}

# stop NAME: stop our NAME (TERM, then KILL after 30 s) and forget it.
stop() {
    local f=$STATE/$1.pid p i
    if ! running "$1"; then
        rm -f "$f"
        return 0
    fi
    p=$(cat "$f")
    say "stopping $1 (pid $p)"
    kill -TERM "$p"
    for ((i = 0; i < 150; i++)); do
        running "$1" || break
        sleep 0.2
    done
    if running "$1"; then
        say "$1 still up after 30 s: KILL"
        kill -KILL "$p"
    fi
    rm -f "$f"
}

node_ready() {
    case $(sinfo -h -n "$NODE" -o '%t' 2>/dev/null) in
        idle | mix | alloc | comp) return 0 ;;
        *) return 1 ;;
    esac
}

install_packages() {
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null &&
        command -v sbatch >/dev/null && command -v munged >/dev/null && return 0
    local t=$SECONDS guard=
    # Keep the packages' maintainer scripts from starting daemons themselves.
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
        chmod 755 /usr/sbin/policy-rc.d
        guard=1
    fi
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurmctld slurmd slurm-client munge >/dev/null
    [ -z "$guard" ] || rm -f /usr/sbin/policy-rc.d
    say "installed $(slurmd -V) in $((SECONDS - t)) s"
}

start_munge() {
    install -d -o munge -g munge -m 0700 /etc/munge /var/log/munge
    install -d -o munge -g munge -m 0711 /var/lib/munge
    install -d -o munge -g munge -m 0755 /run/munge # no systemd: nobody else creates it
    [ -s /etc/munge/munge.key ] || mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 0600 /etc/munge/munge.key
    if running munged; then
        say "munged (ours) is running"
    elif munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        say "a munged that is not ours answers: using it"
    else
        rm -f /run/munge/munged.pid
        runuser -u munge -- /usr/sbin/munged || fail "munged did not start"
        record munged /run/munge/munged.pid
    fi
    munge -n | unmunge >/dev/null || fail "munge cannot encode and decode a credential"
}

write_conf() {
    # The node line as slurmd detects it: a larger RealMemory than detected drains the node.
    local hw
    hw=$(slurmd -C 2>/dev/null | head -n 1 | sed 's/^NodeName=[^ ]* //')
    [ -n "$hw" ] || fail "slurmd -C printed no node line"
    local conf
    conf=$(
        cat <<EOF
$MARK
ClusterName=dqaas
SlurmctldHost=$NODE(127.0.0.1)
AuthType=auth/munge
SlurmUser=root
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
MailProg=/bin/true
ReturnToService=2
NodeName=$NODE NodeAddr=127.0.0.1 $hw State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
    )
    if [ -e "$CONF" ] && ! grep -qxF "$MARK" "$CONF"; then
        fail "$CONF exists and was not written by this script; not touching it (move it away to use this script)"
    fi
    mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
    if [ "$(cat "$CONF" 2>/dev/null)" != "$conf" ]; then
        printf '%s\n' "$conf" >"$CONF"
        say "wrote $CONF"
        # Daemons of ours that run with another configuration restart with this one.
        stop slurmd
        stop slurmctld
    fi
}

up() {
    [ "$(id -u)" = 0 ] || fail "needs root"
    mkdir -p "$STATE"
    if [ -e "$CONF" ] && ! grep -qxF "$MARK" "$CONF" && command -v sinfo >/dev/null && node_ready; then
        say "a Slurm cluster that is not ours answers ($CONF): using it"
        sinfo >&2
        return 0
    fi
    install_packages
    start_munge
    write_conf
    if running slurmctld; then
        say "slurmctld (ours) is running"
    else
        rm -f /run/slurmctld.pid
        slurmctld -c || fail "slurmctld did not start" # -c: no state from an earlier run
        record slurmctld /run/slurmctld.pid
    fi
    if running slurmd; then
        say "slurmd (ours) is running"
    else
        rm -f /run/slurmd.pid
        slurmd -N "$NODE" || fail "slurmd did not start"
        record slurmd /run/slurmd.pid
    fi
    local t=$SECONDS st
    until node_ready; do
        st=$(sinfo -h -n "$NODE" -o '%t' 2>/dev/null || true)
        case $st in
            drain* | drng | down*) scontrol update NodeName="$NODE" State=RESUME 2>/dev/null || true ;;
        esac
        ((SECONDS - t < TIMEOUT)) || fail "node $NODE not ready after $TIMEOUT s (state '$st')"
        sleep 0.5
    done
    say "node $NODE ready after $((SECONDS - t)) s"
    sinfo >&2
}

down() {
    [ -d "$STATE" ] || return 0
    if running slurmctld; then
        # Our cluster's jobs go with it, so that no job process outlives the daemons.
        local jobs i
        jobs=$(squeue -h -o %A 2>/dev/null | sort -u)
        if [ -n "$jobs" ]; then
            say "cancelling jobs $(echo $jobs)"
            scancel $jobs 2>/dev/null || true
            for ((i = 0; i < 50; i++)); do
                [ -z "$(squeue -h 2>/dev/null)" ] && break
                sleep 0.2
            done
        fi
    fi
    stop slurmd
    stop slurmctld
    stop munged
    rmdir "$STATE" 2>/dev/null || true
}

case ${1:-} in
    up) up ;;
    down) down ;;
    *)
        echo "usage: $0 up|down" >&2
        exit 2
        ;;
esac
