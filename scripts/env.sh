# Sourced by every mm script: the project's environment. Discovery never leaves loopback.
MM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export MM_ROOT
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY ROS_STATIC_PEERS
# Two machines (README, "Operator station and robot on two machines"): MM_STATIC_PEERS names the
# other machine; discovery then reaches it by unicast, and multicast stays on loopback.
if [ -n "${MM_STATIC_PEERS:-}" ]; then export ROS_STATIC_PEERS="$MM_STATIC_PEERS"; fi
# One domain per shell run, so parallel runs on one machine never see each other.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}"
# A killed process's endpoints leave the graph after 3 s, not 20 (config/fastdds.xml).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$MM_ROOT/ros_ws/src/mm_bringup/config/fastdds.xml}"
export PYTHONDONTWRITEBYTECODE=1
export MPLBACKEND=Agg
MM_VENV="${MM_VENV:-$MM_ROOT/.venv}"
export MM_VENV
