# Source this file (bash) to get the project's ROS 2 environment: the virtual environment, the
# built colcon workspace, and DDS kept on loopback. Values the user has set already win, so a
# real rig keeps its own ROS_DOMAIN_ID and discovery range. ROS_DOMAIN_ID gets no default here:
# every `aimole experiment` picks a domain of its own (60-99) and refuses to start next to
# another experiment; the tests use 1-41 (tests/conftest.py). Nodes started by hand in several
# shells meet in ROS's default domain 0 unless you set one.
_aimole_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PATH="$_aimole_root/.venv/bin:$PATH"
export VIRTUAL_ENV="$_aimole_root/.venv"
export MPLBACKEND="${MPLBACKEND:-Agg}"
# One BLAS thread per process: the nodes share a small controller's cores, multi-threaded
# OpenBLAS was measured far slower here under load, and the same thread count in the learner and
# in `aimole replay --verify` keeps the floating-point results identical.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
# The pip-installed ROS packages live in the venv prefix; the workspace overlays it.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$_aimole_root/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH="$_aimole_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
export CMAKE_PREFIX_PATH="${CMAKE_PREFIX_PATH:-$AMENT_PREFIX_PATH}"
if [ -f "$_aimole_root/ros_ws/install/setup.bash" ]; then
  # colcon's setup scripts read unset variables; keep a caller's `set -u` from aborting them.
  case $- in *u*) _aimole_nounset=1; set +u ;; *) _aimole_nounset= ;; esac
  . "$_aimole_root/ros_ws/install/setup.bash"
  [ -n "$_aimole_nounset" ] && set -u
  unset _aimole_nounset
fi
unset _aimole_root
