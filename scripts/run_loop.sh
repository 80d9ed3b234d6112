#!/usr/bin/env bash
# shellcheck disable=SC2154  # the plan's variables (nodes, cmd_NODE, ...) are set by eval
# Run the ndsmc closed loop as a ROS 2 node graph, record it, analyse it.
#
#   scripts/run_loop.sh [OPTIONS]      (scripts/run_loop.sh --help lists them all)
#
# Starts the recorder (unless --no-record), the controller, the neural observer and the
# plant simulator (unless --no-sim: then a hardware driver publishes /plant/state and
# takes /controller/command), each as
#   ros2 run ndsmc <exe> --ros-args --params-file DIR/common.yaml --params-file DIR/<node>.yaml -p ...
# or, where ros2cli is not installed, the identical executable from the colcon install
# prefix (ros2_ws/install/ndsmc/lib/ndsmc/<exe>, which is what `ros2 run` executes).
# Each node's whole command line is in BAGS/NAME.logs/NODE.cmd. The options, these
# command lines, the order, the respawn rule and the paths are the plan of the run,
# made by ndsmc_core.runplan (`python -m ndsmc_core.runplan plan [OPTIONS]` prints it);
# this script runs it. Overrides are node-qualified (-p plant_sim:duration:=10.0): in
# ROS 2 a plain -p is a '/**' value, which loses against the node's own section of a
# params file.
#
# It waits for the plant to finish (with --no-sim: for the duration; --duration 0: until
# Ctrl-C or SIGTERM, which then end the run normally), stops every node with SIGINT,
# reports any node that died (exit status 1 if one did), runs `ndsmc-analyze` on the bag
# and prints the run's metrics and where its outputs are: the bag in BAGS/NAME/, the
# node logs in BAGS/NAME.logs/. More in docs/nodes.md ("Running it").
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
die() { echo "run_loop: $*" >&2; exit 2; }

# shellcheck source=/dev/null
source "$root/scripts/env.sh"
# ros2 run when ros2cli is there; else what it runs, from the install prefix.
ros2=()
if command -v ros2 >/dev/null 2>&1 && ros2 pkg prefix ndsmc >/dev/null 2>&1; then ros2=(--ros2); fi
# The plan: checked options (a refused one exits 2 with its message), the command lines
# (nodes, cmd_NODE, restart_NODE, preflight), the paths, and the nodes' environment.
plan_sh="$(python -m ndsmc_core.runplan shell "${ros2[@]+"${ros2[@]}"}" "$@")" || exit $?
eval "$plan_sh"
[ ${#ros2[@]} -gt 0 ] \
  || echo "run_loop: ros2cli not found; running the executables from $prefix (what 'ros2 run ndsmc <exe>' runs)"

# --- pre-flight: every parameter of every node is checked before anything starts ---------
# The user's --param overrides (and --dt) as one more parameters file, which the recorder
# stores in the bag: a temporary file for the pre-flight, BAGS/NAME.logs/overrides.yaml
# once the run starts. A refused value exits 2: no node runs, no folder is written.
overrides_tmp=''
if [ ${#overrides[@]} -gt 0 ]; then
  overrides_tmp="$(mktemp "${TMPDIR:-/tmp}/ndsmc_overrides.XXXXXX.yaml")"
  python -m ndsmc_core.preflight --write-overrides "$overrides_tmp" "${overrides[@]}" \
    || { rm -f "$overrides_tmp"; exit 2; }
fi
python -m ndsmc_core.preflight "${preflight[@]//@OVERRIDES@/$overrides_tmp}" || {
  echo "run_loop: pre-flight refused the parameters above; nothing was started" >&2
  [ -z "$overrides_tmp" ] || rm -f "$overrides_tmp"
  exit 2
}
mkdir -p "$bags_dir"
[ ! -e "$bag_dir" ] || { [ -z "$overrides_tmp" ] || rm -f "$overrides_tmp"
                         die "$bag_dir exists already; choose another --bag"; }
mkdir -p "$log_dir"
[ -z "$overrides_tmp" ] || mv "$overrides_tmp" "$overrides_file"

# Job control: every node in its own process group, so that a Ctrl-C on the terminal
# reaches this script only and the nodes are stopped in order below. Signals go to the
# node's whole group: `ros2 run` relies on its child getting the SIGINT too.
set -m
names=(); pids=(); stopped=(); respawns=(); died_rc=()
for name in "${nodes[@]}"; do
  declare -n cmd="cmd_$name"
  echo "${cmd[*]}" >"$log_dir/$name.cmd"
  "${cmd[@]}" >"$log_dir/$name.log" 2>&1 &
  names+=("$name"); pids+=($!); stopped+=(0); respawns+=(0); died_rc+=('')
done
alive() { kill -0 "$1" 2>/dev/null; }

[ -z "$view_text" ] || echo "run_loop: $view_text"
[ -z "$host_nodes" ] || echo "run_loop: on this host: $host_nodes; discovery $ROS_AUTOMATIC_DISCOVERY_RANGE${ROS_STATIC_PEERS:+, static peers $ROS_STATIC_PEERS}"
if [ "$manual_lc" = 1 ]; then
  echo "run_loop: --manual-lifecycle: unconfigured:${lifecycle_nodes:+ $lifecycle_nodes}. Drive each with"
  echo "    $prefix/lifecycle NODE configure    then    ... NODE activate"
  echo "  (ros2 lifecycle set /NODE configure where ros2cli exists; also deactivate, cleanup, shutdown, get)."
  echo "  Any order: the plant starts its run once it and the others are active."
fi
echo "run_loop: $mode, $timing, ${duration_f%0000} s$([ "$sim" = 1 ] || echo ', hardware driver (--no-sim)'), ROS_DOMAIN_ID=$ROS_DOMAIN_ID; logs in $log_dir"

signal_and_wait() {  # signal_and_wait ROUND: SIGINT the nodes of stop round ROUND, in
  local -n round="stop_round_$1"   # its order, and wait up to its grace for them to end
  local secs=${stop_rounds[$1]} members=" ${round[*]+"${round[*]}"} " n i t any
  for n in "${round[@]+"${round[@]}"}"; do
    for ((i = 0; i < ${#pids[@]}; i++)); do
      if [ "${names[$i]}" = "$n" ] && alive "${pids[$i]}"; then
        stopped[i]=1; kill -INT -- "-${pids[$i]}" 2>/dev/null || true
      fi
    done
  done
  for ((t = 0; t < secs * 10; t++)); do
    any=0
    for ((i = 0; i < ${#pids[@]}; i++)); do
      [[ "$members" == *" ${names[$i]} "* ]] && alive "${pids[$i]}" && any=1
    done
    [ $any = 0 ] && return 0
    sleep 0.1
  done
}
stop_all() {  # SIGINT round by round (the loop nodes, then the recorder); escalate
  local i r termed=0
  for ((r = 0; r < ${#stop_rounds[@]}; r++)); do signal_and_wait "$r"; done
  for ((i = 0; i < ${#pids[@]}; i++)); do
    if alive "${pids[$i]}"; then
      echo "run_loop: ${names[$i]} did not stop on SIGINT; SIGTERM" >&2
      kill -TERM -- "-${pids[$i]}" 2>/dev/null || true
      termed=1
    fi
  done
  [ $termed = 1 ] || return 0
  sleep "$kill_grace_s"
  for ((i = 0; i < ${#pids[@]}; i++)); do
    if alive "${pids[$i]}"; then
      echo "run_loop: ${names[$i]} did not stop on SIGTERM; SIGKILL" >&2
      kill -KILL -- "-${pids[$i]}" 2>/dev/null || true
    fi
  done
}

# --- respawn ---------------------------------------------------------------------------
# With --respawn a controller or neural_observer that dies is restarted after
# --respawn-delay seconds with the same command (like launch's respawn=True), at most
# --respawn-max times per node; the recorder keeps recording and the run is not failed by
# a death that was followed by a restart. The plant (it owns the run's time) and the
# recorder (it owns the bag) are not restarted: their death ends the run as without
# --respawn. Every death and restart is an event in LOGS/events.json (the analysis
# marks the outages from it, docs/analysis.md), appended to the node's log too.
event_pid=''
event() {  # event NODE EVENT [KEY=N ...]: to events.json, in the background and in order
  [ -z "$event_pid" ] || wait "$event_pid" || true
  python -m ndsmc_core.runevents "$events_file" "$1" "$2" "$(date +%s.%N)" "${@:3}" &
  event_pid=$!
}
respawn_node() {  # respawn_node INDEX: the node died; restart it if allowed (status 0)
  local i=$1 name=${names[$1]} rc=0 sig=''
  wait "${pids[$i]}" 2>/dev/null || rc=$?
  died_rc[i]=$rc
  [ "$rc" -gt 128 ] && sig="SIG$(kill -l $((rc - 128)) 2>/dev/null || echo $((rc - 128)))"
  event "$name" died "exit_status=$rc"
  [[ "$respawnable" == *" $name "* ]] || return 1
  if [ "${respawns[$i]}" -ge "$respawn_max" ]; then
    echo "run_loop: $name died again (exit status $rc${sig:+, $sig}); --respawn-max $respawn_max reached" >&2
    return 1
  fi
  respawns[i]=$((respawns[i] + 1))
  echo "run_loop: $name died (exit status $rc${sig:+, $sig}); restarting it in $respawn_delay s (${respawns[$i]}/$respawn_max)" >&2
  sleep "$respawn_delay"
  local -n restart="restart_$name"
  echo "=== run_loop: $name restarted (${respawns[$i]}/$respawn_max) at $(date -u +%Y-%m-%dT%H:%M:%S.%NZ) ===" >>"$log_dir/$name.log"
  "${restart[@]}" >>"$log_dir/$name.log" 2>&1 &
  pids[i]=$!; died_rc[i]=''
  event "$name" restarted "attempt=${respawns[$i]}"
  return 0
}
# --- end of respawn ------------------------------------------------------------------------

interrupted=0
trap 'interrupted=1' INT TERM

# Progress: the plant rewrites its status file once a second; shown is its "text".
t0=$(date +%s)
tty=0; [ -t 1 ] && tty=1
died=''
plant_i=-1
for ((i = 0; i < ${#names[@]}; i++)); do [ "${names[$i]}" = "$plant_name" ] && plant_i=$i; done
last_print=0
while [ $interrupted = 0 ]; do
  now=$(date +%s)
  for ((i = 0; i < ${#pids[@]}; i++)); do
    [ "$i" = "$plant_i" ] && continue
    alive "${pids[$i]}" || respawn_node "$i" || { died="${names[$i]}"; break; }
  done
  [ -z "$died" ] || break
  if [ "$plant_i" -ge 0 ]; then
    alive "${pids[$plant_i]}" || break
    prog="$(sed -n 's/.*"text": "\([^"]*\)".*/\1/p' "$status_file" 2>/dev/null || true)"
    msg="${prog:-$progress_waiting} [$((now - t0)) s wall]"
  else
    awk -v a="$now" -v b="$t0" -v d="$duration" 'BEGIN { exit !(d > 0 && a - b >= d) }' && break
    if [ "$open_ended" = 1 ]; then msg="hardware run: $((now - t0)) s (until Ctrl-C)"
    else msg="hardware run: $((now - t0))/${duration} s"; fi
  fi
  if [ $tty = 1 ]; then printf '\r  %s   ' "$msg"
  elif [ $((now - last_print)) -ge 2 ]; then echo "  $msg"; last_print=$now; fi
  sleep 0.2
done
[ $tty = 1 ] && echo

plant_rc=0
if [ "$plant_i" -ge 0 ] && ! alive "${pids[$plant_i]}" && [ $interrupted = 0 ] && [ -z "$died" ]; then
  wait "${pids[$plant_i]}" && plant_rc=0 || plant_rc=$?
  sleep 0.5   # the last command and internals reach the recorder
fi
[ $interrupted = 0 ] || echo "run_loop: interrupted; stopping the nodes"
[ -z "$died" ] || echo "run_loop: ${died} exited during the run; stopping the others" >&2
trap - INT TERM
stop_all
[ -z "$event_pid" ] || wait "$event_pid" || true   # events.json is whole for the analysis

status=0
for ((i = 0; i < ${#pids[@]}; i++)); do
  rc=0; wait "${pids[$i]}" 2>/dev/null || rc=$?
  [ -z "${died_rc[$i]}" ] || rc=${died_rc[$i]}   # reaped already (respawn_node)
  name=${names[$i]}
  [ "$i" = "$plant_i" ] && [ "${stopped[$i]}" = 0 ] && rc=$plant_rc
  if [ "${stopped[$i]}" = 0 ] && [ "$i" != "$plant_i" ]; then
    echo "run_loop: node $name died during the run (exit status $rc); log $log_dir/$name.log" >&2
    tail -n 5 "$log_dir/$name.log" | sed 's/^/    /' >&2
    status=1
  elif [ "$rc" != 0 ] && { [ "${stopped[$i]}" = 0 ] || [ "$rc" != 130 ]; }; then
    echo "run_loop: node $name exited with status $rc; log $log_dir/$name.log" >&2
    tail -n 5 "$log_dir/$name.log" | sed 's/^/    /' >&2
    status=1
  fi
done
for ((i = 0; i < ${#pids[@]}; i++)); do   # respawn: say what happened, not a failure
  [ "${respawns[$i]}" = 0 ] || echo "run_loop: ${names[$i]} died and was restarted ${respawns[$i]} time(s) during the run (--respawn: not a failure); events in $events_file"
done
# Ctrl-C ends an open-ended run (--duration 0) normally; a finite run it cuts short.
if [ $interrupted = 1 ] && [ "$open_ended" = 0 ]; then status=130; fi

if [ "$records_here" = 1 ] && [ -f "$bag_dir/metadata.yaml" ]; then
  echo "run_loop: analysing $bag_dir"
  if ndsmc-analyze --figures "$figures" "$bag_dir" >"$analyze_log" 2>&1; then
    if [ -f "$bag_dir/metrics.json" ]; then
      python - "$bag_dir/metrics.json" <<'EOF'
import json, sys
m = json.load(open(sys.argv[1]))
rejected = m.pop('messages_rejected', {})
width = max(len(k) for k in m)
print('metrics (definitions: docs/metrics.md):')
for k, v in m.items():
    v = 'null' if v is None else f'{v:.6g}' if isinstance(v, float) else v
    print(f'  {k:<{width}}  {v}')
for topic, reasons in rejected.items():
    print(f'  messages rejected on {topic}: ' + ', '.join(f'{r} {c}' for r, c in reasons.items()))
EOF
    fi
  else
    echo "run_loop: ndsmc-analyze failed; see $analyze_log" >&2
    tail -n 5 "$analyze_log" | sed 's/^/    /' >&2
    status=$([ $status = 0 ] && echo 1 || echo $status)
  fi
  echo "run_loop: bag $bag_dir"
  [ -f "$bag_dir/report.md" ] && echo "run_loop: report $bag_dir/report.md"
elif [ "$records_here" = 1 ]; then
  echo "run_loop: no complete bag in $bag_dir" >&2
  status=$([ $status = 0 ] && echo 1 || echo $status)
fi
[ "$records_here" = 1 ] || echo "run_loop: not recorded (--no-record), so no metrics; the plant's summary is in $plant_log"
echo "run_loop: logs $log_dir"
exit "$status"
