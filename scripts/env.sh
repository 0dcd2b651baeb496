# Source me:  source scripts/env.sh
# An interactive shell with the project's venv and the built workspace (run ./scripts/setup first).
_fl_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
if [ ! -f "$_fl_root/ros_ws/install/setup.bash" ]; then
  echo "env.sh: workspace not built; run $_fl_root/scripts/setup" >&2
  return 1 2>/dev/null || exit 1
fi
# colcon's and venv's scripts read unset variables: relax `set -u` while sourcing them.
case $- in *u*) _fl_nounset=1; set +u ;; *) _fl_nounset= ;; esac
# shellcheck disable=SC1091
source "$_fl_root/.venv/bin/activate"
# The wheels install ROS into the venv prefix; make it the underlay of the workspace.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
# shellcheck disable=SC1091
source "$_fl_root/ros_ws/install/setup.bash"
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# Discovery stays on this machine unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
# Fast DDS's profile for this project (fl_sim.discovery: participants announced every 0.5 s)
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$_fl_root/ros_ws/install/fl_sim/share/fl_sim/config/fastdds_profiles.xml}
# One BLAS thread per process: the graph runs several processes on few cores, small matrices gain
# nothing from threads (a GP likelihood evaluation measured 25x slower with 2 threads here), and
# results must not depend on the thread count (lockstep determinism).
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1} OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export FL_ROOT="$_fl_root"
[ -n "$_fl_nounset" ] && set -u
unset _fl_root _fl_nounset
