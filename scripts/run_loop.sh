#!/usr/bin/env bash
# Run the ndsmc closed loop as a ROS 2 node graph, record it, analyse it.
#
#   scripts/run_loop.sh [--mode smc|dsmc|dsmc_ltro] [--duration S] [--timing real_time|lockstep]
#                       [--dt S] [--params-dir DIR] [--no-sim] [--domain-id N] [--no-record]
#                       [--bag NAME] [--bags-dir DIR] [--param NODE:NAME:=VALUE ...]
#                       [--respawn [--respawn-delay S] [--respawn-max N]]
#                       [--discovery-range LOCALHOST|SUBNET|SYSTEM_DEFAULT]
#                       [--static-peers ADDR[,ADDR...]] [--nodes NODE[,NODE...]]
#                       [--manual-lifecycle] [--composed]
#
# Starts the recorder (unless --no-record), the controller, the neural observer and the
# plant simulator (unless --no-sim: then a hardware driver publishes /plant/state and
# takes /controller/command), each as
#   ros2 run ndsmc <exe> --ros-args --params-file DIR/common.yaml --params-file DIR/<node>.yaml -p ...
# or, where ros2cli is not installed, the identical executable from the colcon install
# prefix (ros2_ws/install/ndsmc/lib/ndsmc/<exe>, which is what `ros2 run` executes).
# Overrides are node-qualified (-p plant_sim:duration:=10.0): in ROS 2 a plain -p is a
# '/**' value, which loses against the node's own section of a params file.
# --dt S sets the sampling period of every node (the '/**' dt of common.yaml; e.g. 0.001
# for 1 kHz); every setting counted in periods follows it (the input gates, the
# plant's stale-command timeout, the recorder's gap report), and the bag records it.
# --composed runs plant_sim, the neural observer and the controller as nodes of one
# process with one executor (ros2_ws/install/ndsmc/lib/ndsmc/composed), each with its own
# parameters as when alone; its log is LOGS/composed.log. Not with --no-sim, --respawn
# or --nodes.
#
# It waits for the plant to finish (with --no-sim: for the duration; --duration 0: until
# Ctrl-C or SIGTERM, which then end the run normally),
# stops every node with SIGINT, reports any node that died (exit status 1 if one did),
# runs `ndsmc-analyze` on the bag and prints the run's metrics and where its outputs
# are: the bag in BAGS/NAME/, the node logs in BAGS/NAME.logs/.
# The controller, the neural observer and the plant simulator are managed (lifecycle)
# nodes: by default each configures and activates itself at start (autostart);
# --manual-lifecycle starts them unconfigured for an operator
# (`lifecycle NODE configure|activate|deactivate|...`, or `ros2 lifecycle set`), in any
# order: the plant starts stepping once it is active and the other two are, and waits up
# to an hour for that.
# DDS stays on localhost (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on an explicit
# ROS_DOMAIN_ID (--domain-id, else $ROS_DOMAIN_ID, else 0).
#
# Several hosts (README.md, "Other hosts"): --discovery-range SUBNET (or --static-peers
# with the other hosts' addresses) lets DDS find nodes on other computers, and --nodes
# starts only the named nodes here (plant_sim, neural_observer, controller, recorder),
# the rest running on the other hosts with the same --mode, --timing and --domain-id.
# The plant still waits for the whole graph, wherever it runs; a host without the
# plant runs for --duration seconds (0: until Ctrl-C or SIGTERM); the bag, its analysis
# and the metrics are made on the host that runs the recorder.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

usage() { sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "run_loop: $*" >&2; exit 2; }

mode=dsmc; duration=10; timing=real_time; params_dir="$root/config"; sim=1
domain_id="${ROS_DOMAIN_ID:-0}"; record=1; bag=''; bags_dir="$root/bags"; extra=()
respawn=0; respawn_delay=1.0; respawn_max=3
# --- hosts (deploy): defaults of --discovery-range, --static-peers, --nodes ---
discovery=LOCALHOST; static_peers=''; only_nodes=''
# --- end hosts ---
manual_lc=0; dt=''; composed=0
while [ $# -gt 0 ]; do
  case "$1" in
    --mode) mode="${2:?}"; shift 2 ;;
    --dt) dt="${2:?}"; shift 2 ;;
    --duration) duration="${2:?}"; shift 2 ;;
    --timing) timing="${2:?}"; shift 2 ;;
    --params-dir) params_dir="${2:?}"; shift 2 ;;
    --no-sim) sim=0; shift ;;
    --domain-id) domain_id="${2:?}"; shift 2 ;;
    --no-record) record=0; shift ;;
    --bag) bag="${2:?}"; shift 2 ;;
    --bags-dir) bags_dir="${2:?}"; shift 2 ;;
    --param) extra+=("${2:?}"); shift 2 ;;
    --respawn) respawn=1; shift ;;
    --respawn-delay) respawn_delay="${2:?}"; shift 2 ;;
    --respawn-max) respawn_max="${2:?}"; shift 2 ;;
    # --- hosts (deploy) ---
    --discovery-range) discovery="${2:?}"; shift 2 ;;
    --static-peers) static_peers="${2:?}"; shift 2 ;;
    --nodes) only_nodes="${2:?}"; shift 2 ;;
    # --- end hosts ---
    --manual-lifecycle) manual_lc=1; shift ;;
    --composed) composed=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) usage >&2; die "unknown argument $1" ;;
  esac
done
case "$mode" in smc|dsmc|dsmc_ltro) ;; *) die "--mode must be smc, dsmc or dsmc_ltro, not '$mode'" ;; esac
case "$timing" in real_time|lockstep) ;; *) die "--timing must be real_time or lockstep, not '$timing'" ;; esac
[[ "$domain_id" =~ ^[0-9]+$ ]] && [ "$domain_id" -le 232 ] || die "--domain-id must be 0..232, not '$domain_id'"
[[ "$duration" =~ ^[0-9]+([.][0-9]*)?$ ]] || die "--duration must be a number of seconds >= 0, not '$duration'"
if [ -n "$dt" ]; then
  if ! [[ "$dt" =~ ^[0-9]*[.]?[0-9]+([eE][-+]?[0-9]+)?$ ]] || ! awk -v d="$dt" 'BEGIN { exit !(d > 0) }'; then
    die "--dt must be a sampling period in seconds > 0, not '$dt'"
  fi
fi
[ "$sim" = 1 ] || [ "$timing" = real_time ] || die "--no-sim needs --timing real_time (a hardware driver owns its time)"
[[ "$respawn_delay" =~ ^[0-9]+([.][0-9]*)?$ ]] || die "--respawn-delay must be a number of seconds >= 0, not '$respawn_delay'"
[[ "$respawn_max" =~ ^[0-9]+$ ]] || die "--respawn-max must be a whole number >= 0, not '$respawn_max'"
if [ "$composed" = 1 ]; then
  [ "$sim" = 1 ] || die "--composed runs the plant simulator with the other nodes; not with --no-sim"
  [ "$respawn" = 0 ] || die "--composed runs the nodes in one process, which --respawn cannot restart one by one"
  [ -z "$only_nodes" ] || die "--composed runs the three loop nodes on one host; not with --nodes"
fi
# --- hosts (deploy): validate, and want NAME: is node NAME started on this host ---
case "$discovery" in LOCALHOST|SUBNET|SYSTEM_DEFAULT) ;;
  *) die "--discovery-range must be LOCALHOST, SUBNET or SYSTEM_DEFAULT, not '$discovery'" ;; esac
if [ -n "$static_peers" ]; then
  IFS=, read -r -a _peers <<<"$static_peers"
  for a in "${_peers[@]}"; do
    [[ "$a" =~ ^[A-Za-z0-9.:_-]+$ ]] || die "--static-peers takes addresses separated by commas, not '$static_peers'"
  done
fi
want_nodes=" plant_sim neural_observer controller recorder "
if [ -n "$only_nodes" ]; then
  want_nodes=' '
  IFS=, read -r -a _names <<<"$only_nodes"
  for n in "${_names[@]}"; do
    [ "$n" = observer ] && n=neural_observer
    case "$n" in plant_sim|neural_observer|controller|recorder) want_nodes+="$n " ;;
      *) die "--nodes takes plant_sim, neural_observer, controller, recorder (comma-separated), not '$n'" ;; esac
  done
fi
want() { [[ "$want_nodes" == *" $1 "* ]]; }
# --- end hosts ---
for f in common plant_sim neural_observer controller; do
  [ -f "$params_dir/$f.yaml" ] || die "missing parameter file $params_dir/$f.yaml"
done
params_dir="$(cd "$params_dir" && pwd)"
# ROS double parameters need a decimal point.
duration_f="$(awk -v d="$duration" 'BEGIN { printf "%.6f", d }')"
# --dt: one more override per loop node (stored in the bag with the others).
if [ -n "$dt" ]; then
  dt="$(awk -v d="$dt" 'BEGIN { printf "%.9g", d }')"
  [[ "$dt" == *[.eE]* ]] || dt="$dt.0"
  extra+=("plant_sim:dt:=$dt" "neural_observer:dt:=$dt" "controller:dt:=$dt")
fi

# shellcheck source=/dev/null
source "$root/scripts/env.sh"
export ROS_DOMAIN_ID="$domain_id" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PYTHONUNBUFFERED=1
# --- hosts (deploy): discovery beyond localhost; Jazzy separates static peers by ';' ---
export ROS_AUTOMATIC_DISCOVERY_RANGE="$discovery"
if [ -n "$static_peers" ]; then export ROS_STATIC_PEERS="${static_peers//,/;}"; fi
# --- end hosts ---

# ros2 run when ros2cli is there; else what it runs, from the install prefix.
prefix="$root/ros2_ws/install/ndsmc/lib/ndsmc"
if command -v ros2 >/dev/null 2>&1 && ros2 pkg prefix ndsmc >/dev/null 2>&1; then
  launcher=(ros2 run ndsmc)
else
  launcher=()
  echo "run_loop: ros2cli not found; running the executables from $prefix (what 'ros2 run ndsmc <exe>' runs)"
fi
EXE=()
exe_of() {  # EXE := the command that runs executable $1
  if [ ${#launcher[@]} -gt 0 ]; then EXE=("${launcher[@]}" "$1"); else EXE=("$prefix/$1"); fi
}
for e in plant_sim neural_observer controller recorder composed; do
  [ ${#launcher[@]} -gt 0 ] || [ -x "$prefix/$e" ] || die "$prefix/$e is missing; run 'make setup' (or scripts/build.sh)"
done

sim_time=()
[ "$timing" = lockstep ] && sim_time=(-p use_sim_time:=true)
common=(--params-file "$params_dir/common.yaml")
user_p=()
for p in "${extra[@]+"${extra[@]}"}"; do user_p+=(-p "$p"); done

# Each loop node's ROS arguments (what it is started with, and what the pre-flight checks).
# dsmc_ltro: the controller does not wait for the observer; in lockstep the plant does,
# so that the observer keeps pace and both estimates are recorded step by step.
ltro_sync=()
[ "$mode" = dsmc_ltro ] && ltro_sync=(-p "plant_sim:lockstep_sync:=['/controller/command','/observer/estimate']")
wf="'neural_observer','controller'"
[ "$record" = 1 ] && wf+=",'recorder'"
args_controller=(--ros-args "${common[@]}" --params-file "$params_dir/controller.yaml"
  -p "controller:mode:=$mode" "${sim_time[@]+"${sim_time[@]}"}" "${user_p[@]+"${user_p[@]}"}")
args_neural_observer=(--ros-args "${common[@]}" --params-file "$params_dir/neural_observer.yaml"
  "${sim_time[@]+"${sim_time[@]}"}" "${user_p[@]+"${user_p[@]}"}")
args_plant_sim=(--ros-args "${common[@]}" --params-file "$params_dir/plant_sim.yaml"
  -p "plant_sim:timing:=$timing" -p "plant_sim:duration:=$duration_f" -p "plant_sim:wait_for:=[$wf]"
  -p "plant_sim:wait_for_recorder:=$([ "$record" = 1 ] && echo recorder || echo "''")"
  "${ltro_sync[@]+"${ltro_sync[@]}"}" "${sim_time[@]+"${sim_time[@]}"}" "${user_p[@]+"${user_p[@]}"}")

# The recorder's arguments but its output folder (set at start, once the bag is named):
# run_loop's own values and the user's --param overrides (only recorder:... ones apply).
rec_pfiles="'$params_dir/common.yaml'"
for n in plant_sim neural_observer controller; do rec_pfiles+=",'$params_dir/$n.yaml'"; done
# The user's --param overrides as one more parameters file, which the recorder stores in
# the bag with the others: the bag, its report and its analysis (the controller's gains)
# then hold what the nodes ran with. Written to a temporary file for the pre-flight and
# moved to BAGS/NAME.logs/overrides.yaml once the run starts.
overrides_tmp=''
if [ ${#extra[@]} -gt 0 ]; then
  overrides_tmp="$(mktemp "${TMPDIR:-/tmp}/ndsmc_overrides.XXXXXX.yaml")"
  python -m ndsmc_core.preflight --write-overrides "$overrides_tmp" "${extra[@]}" \
    || { rm -f "$overrides_tmp"; exit 2; }
  rec_pfiles+=",'$overrides_tmp'"
fi
# The run's dt: --dt, else common.yaml's; the recorder has no dt of its own.
run_dt="${dt:-$(python -c 'import sys; from ndsmc_core import params; print(repr(float(params.load(sys.argv[1:], "/**").get("dt", params.DT))))' "$params_dir/common.yaml")}"
args_recorder=(--ros-args
  -p "custom_data:=['mode=$mode','timing=$timing','duration=$duration_f','sim=$([ "$sim" = 1 ] && echo true || echo false)','domain_id=$domain_id','dt=$run_dt']"
  -p "period_s:=$run_dt"
  -p "params_files:=[$rec_pfiles]" "${sim_time[@]+"${sim_time[@]}"}" "${user_p[@]+"${user_p[@]}"}")

# --- pre-flight (issue 10) -------------------------------------------------------------
# Every parameter of every node to be started is checked with the core's rules
# (python -m ndsmc_core.preflight) before anything starts: a refused value exits 2 with
# the node's own one-line message, and no node runs and no bag or log folder is written.
preflight() {
  local pf=(--node controller "${args_controller[@]}" --node neural_observer "${args_neural_observer[@]}")
  [ "$sim" = 1 ] && pf+=(--node plant_sim "${args_plant_sim[@]}")
  [ "$record" = 1 ] && pf+=(--node recorder "${args_recorder[@]}")
  python -m ndsmc_core.preflight "${pf[@]}" || {
    echo "run_loop: pre-flight refused the parameters above; nothing was started" >&2
    [ -z "$overrides_tmp" ] || rm -f "$overrides_tmp"
    exit 2
  }
}
preflight
# --- end of pre-flight -------------------------------------------------------------------

[ -n "$bag" ] || bag="${mode}_${timing}$([ "$sim" = 1 ] || echo _hw)_$(date -u +%Y%m%d-%H%M%S)"
mkdir -p "$bags_dir"
bags_dir="$(cd "$bags_dir" && pwd)"
bag_dir="$bags_dir/$bag"
log_dir="$bags_dir/$bag.logs"
[ ! -e "$bag_dir" ] || { [ -z "$overrides_tmp" ] || rm -f "$overrides_tmp"
                         die "$bag_dir exists already; choose another --bag"; }
mkdir -p "$log_dir"
if [ -n "$overrides_tmp" ]; then
  mv "$overrides_tmp" "$log_dir/overrides.yaml"
  args_recorder=("${args_recorder[@]//"$overrides_tmp"/"$log_dir/overrides.yaml"}")
fi

# Job control: every node in its own process group, so that a Ctrl-C on the terminal
# reaches this script only and the nodes are stopped in order below. Signals go to the
# node's whole group: `ros2 run` relies on its child getting the SIGINT too.
set -m
names=(); pids=(); stopped=()
start() {  # start NAME CMD...
  local name=$1; shift
  # hosts (deploy): --nodes, the node runs on another host (--composed refuses --nodes)
  [ "$name" = composed ] || want "$name" || return 0
  echo "$*" >"$log_dir/$name.cmd"
  "$@" >"$log_dir/$name.log" 2>&1 &
  names+=("$name"); pids+=($!); stopped+=(0)
}
alive() { kill -0 "$1" 2>/dev/null; }

if [ "$record" = 1 ]; then
  exe_of recorder
  start recorder "${EXE[@]}" "${args_recorder[@]}" -p "output:=$bag_dir"
fi
# --- lifecycle (issue 7): managed nodes, automatic unless --manual-lifecycle ---
lc_ctrl=(); lc_obs=(); lc_plant=()
if [ "$manual_lc" = 1 ]; then
  lc_ctrl=(-p "controller:autostart:=false")
  lc_obs=(-p "neural_observer:autostart:=false")
  lc_plant=(-p "plant_sim:autostart:=false" -p "plant_sim:wait_timeout_s:=3600.0")
fi
# --- end lifecycle ---
plant_name=plant_sim
if [ "$composed" = 1 ]; then
  # One process: the three nodes' arguments together (files with a section per node,
  # node-qualified -p); the user's overrides once.
  plant_name=composed
  exe_of composed
  start composed "${EXE[@]}" --ros-args "${common[@]}" \
    --params-file "$params_dir/plant_sim.yaml" --params-file "$params_dir/neural_observer.yaml" \
    --params-file "$params_dir/controller.yaml" "${args_controller[@]:5}" \
    "${args_plant_sim[@]:5}" "${lc_ctrl[@]+"${lc_ctrl[@]}"}" "${lc_obs[@]+"${lc_obs[@]}"}" \
    "${lc_plant[@]+"${lc_plant[@]}"}"
else
  exe_of controller
  start controller "${EXE[@]}" "${args_controller[@]}" "${lc_ctrl[@]+"${lc_ctrl[@]}"}"
  exe_of neural_observer
  start neural_observer "${EXE[@]}" "${args_neural_observer[@]}" "${lc_obs[@]+"${lc_obs[@]}"}"
  if [ "$sim" = 1 ]; then
    exe_of plant_sim
    start plant_sim "${EXE[@]}" "${args_plant_sim[@]}" "${lc_plant[@]+"${lc_plant[@]}"}"
  fi
fi

# --- hosts (deploy): the bag, its analysis and metrics belong to the recorder's host ---
if ! want recorder; then record=0; fi
[ "$want_nodes" = " plant_sim neural_observer controller recorder " ] \
  || echo "run_loop: on this host:${want_nodes% }; discovery $ROS_AUTOMATIC_DISCOVERY_RANGE${ROS_STATIC_PEERS:+, static peers $ROS_STATIC_PEERS}"
# --- end hosts ---
if [ "$manual_lc" = 1 ]; then
  lc_nodes=''
  for n in controller neural_observer plant_sim; do
    want "$n" && { [ "$n" != plant_sim ] || [ "$sim" = 1 ]; } && lc_nodes+=" $n"
  done
  echo "run_loop: --manual-lifecycle: unconfigured:$lc_nodes. Drive each with"
  echo "    $prefix/lifecycle NODE configure    then    ... NODE activate"
  echo "  (ros2 lifecycle set /NODE configure where ros2cli exists; also deactivate, cleanup, shutdown, get)."
  echo "  Any order: the plant starts its run once it and the others are active."
fi
echo "run_loop: $mode, $timing, ${duration_f%0000} s$([ "$sim" = 1 ] || echo ', hardware driver (--no-sim)'), ROS_DOMAIN_ID=$ROS_DOMAIN_ID; logs in $log_dir"

signal_and_wait() {  # signal_and_wait SECONDS WHICH(others|recorder): SIGINT, then wait
  local secs=$1 which=$2 i t any
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    if [ "$which" = recorder ] && [ "${names[$i]}" != recorder ]; then continue; fi
    if [ "$which" = others ] && [ "${names[$i]}" = recorder ]; then continue; fi
    if alive "${pids[$i]}"; then stopped[i]=1; kill -INT -- "-${pids[$i]}" 2>/dev/null || true; fi
  done
  for ((t = 0; t < secs * 10; t++)); do
    any=0
    for ((i = 0; i < ${#pids[@]}; i++)); do
      if [ "$which" = recorder ] && [ "${names[$i]}" != recorder ]; then continue; fi
      if [ "$which" = others ] && [ "${names[$i]}" = recorder ]; then continue; fi
      alive "${pids[$i]}" && any=1
    done
    [ $any = 0 ] && return 0
    sleep 0.1
  done
}
stop_all() {  # SIGINT the loop nodes, then the recorder (it closes the bag); escalate
  local i
  signal_and_wait 10 others
  signal_and_wait 20 recorder
  for ((i = 0; i < ${#pids[@]}; i++)); do
    if alive "${pids[$i]}"; then
      echo "run_loop: ${names[$i]} did not stop on SIGINT; SIGTERM" >&2
      kill -TERM -- "-${pids[$i]}" 2>/dev/null || true
    fi
  done
  sleep 1
  for ((i = 0; i < ${#pids[@]}; i++)); do
    if alive "${pids[$i]}"; then
      echo "run_loop: ${names[$i]} did not stop on SIGTERM; SIGKILL" >&2
      kill -KILL -- "-${pids[$i]}" 2>/dev/null || true
    fi
  done
}

# --- respawn (issue 10) ------------------------------------------------------------------
# With --respawn a controller or neural_observer that dies is restarted after
# --respawn-delay seconds with the same command (like launch's respawn=True), at most
# --respawn-max times per node; the recorder keeps recording and the run is not failed by
# a death that was followed by a restart. The plant (it owns the run's time) and the
# recorder (it owns the bag) are not restarted: their death ends the run as without
# --respawn. Every death and restart is an event in LOGS/events.json (the analysis
# marks the outages from it, docs/analysis.md), appended to the node's log too.
events_file="$log_dir/events.json"
events=()
respawns=(); died_rc=()
for ((i = 0; i < ${#names[@]}; i++)); do respawns+=(0); died_rc+=(''); done
event() {  # event NODE EVENT [JSON-FIELDS]: append one event and rewrite events.json
  local now
  now=$(date +%s.%N)
  events+=("{\"node\": \"$1\", \"event\": \"$2\", \"wall_time\": $now${3:+, $3}}")
  { printf '{"version": 1, "events": [\n'
    local j
    for ((j = 0; j < ${#events[@]}; j++)); do
      printf '  %s%s\n' "${events[$j]}" "$([ $j -lt $((${#events[@]} - 1)) ] && echo ,)"
    done
    printf ']}\n'; } >"$events_file.tmp" && mv "$events_file.tmp" "$events_file"
}
respawn_node() {  # respawn_node INDEX: the node died; restart it if allowed (status 0)
  local i=$1 name=${names[$1]} rc=0 sig=''
  wait "${pids[$i]}" 2>/dev/null || rc=$?
  died_rc[i]=$rc
  [ "$rc" -gt 128 ] && sig="SIG$(kill -l $((rc - 128)) 2>/dev/null || echo $((rc - 128)))"
  event "$name" died "\"exit_status\": $rc${sig:+, \"signal\": \"$sig\"}"
  [ "$respawn" = 1 ] || return 1
  case "$name" in controller|neural_observer) ;; *) return 1 ;; esac
  if [ "${respawns[$i]}" -ge "$respawn_max" ]; then
    echo "run_loop: $name died again (exit status $rc${sig:+, $sig}); --respawn-max $respawn_max reached" >&2
    return 1
  fi
  respawns[i]=$((respawns[i] + 1))
  echo "run_loop: $name died (exit status $rc${sig:+, $sig}); restarting it in $respawn_delay s (${respawns[$i]}/$respawn_max)" >&2
  sleep "$respawn_delay"
  exe_of "$name"
  local -n node_args="args_$name"
  echo "=== run_loop: $name restarted (${respawns[$i]}/$respawn_max) at $(date -u +%Y-%m-%dT%H:%M:%S.%NZ) ===" >>"$log_dir/$name.log"
  "${EXE[@]}" "${node_args[@]}" >>"$log_dir/$name.log" 2>&1 &
  pids[i]=$!; died_rc[i]=''
  event "$name" restarted "\"attempt\": ${respawns[$i]}"
  return 0
}
# --- end of respawn ------------------------------------------------------------------------

interrupted=0
trap 'interrupted=1' INT TERM

# Progress: the plant logs "progress t=..." once a second.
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
    prog="$(grep -ao 'progress t=[^,]*' "$log_dir/$plant_name.log" 2>/dev/null | tail -n 1 || true)"
    msg="${prog:-starting (waiting for the graph)} [$((now - t0)) s wall]"
  else
    awk -v a="$now" -v b="$t0" -v d="$duration" 'BEGIN { exit !(d > 0 && a - b >= d) }' && break
    if [ "$duration_f" = 0.000000 ]; then msg="hardware run: $((now - t0)) s (until Ctrl-C)"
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
if [ $interrupted = 1 ] && [ "$duration_f" != 0.000000 ]; then status=130; fi

if [ "$record" = 1 ] && [ -f "$bag_dir/metadata.yaml" ]; then
  echo "run_loop: analysing $bag_dir"
  if ndsmc-analyze "$bag_dir" >"$log_dir/analyze.log" 2>&1; then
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
    echo "run_loop: ndsmc-analyze failed; see $log_dir/analyze.log" >&2
    tail -n 5 "$log_dir/analyze.log" | sed 's/^/    /' >&2
    status=$([ $status = 0 ] && echo 1 || echo $status)
  fi
  echo "run_loop: bag $bag_dir"
  [ -f "$bag_dir/report.md" ] && echo "run_loop: report $bag_dir/report.md"
elif [ "$record" = 1 ]; then
  echo "run_loop: no complete bag in $bag_dir" >&2
  status=$([ $status = 0 ] && echo 1 || echo $status)
fi
[ "$record" = 1 ] || echo "run_loop: not recorded (--no-record), so no metrics; the plant's summary is in $log_dir/plant_sim.log"
echo "run_loop: logs $log_dir"
exit "$status"
