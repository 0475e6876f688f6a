# Source this file (bash or zsh) from anywhere: `source env.sh`.
# Gives a shell where `ros2 run difnav_policy navigator` works:
#  - with a full ROS 2 Jazzy install (/opt/ros/jazzy), the real ROS CLI;
#  - on the wheels-only setup (`make setup`), the project's virtual environment and, since no
#    ros2cli exists there, the project's minimal `ros2` command (run, pkg prefix, pkg executables).
# colcon's setup scripts read unset variables: tolerate a caller's `set -u` while sourcing them.
case $- in *u*) _difnav_nounset=1; set +u ;; *) _difnav_nounset= ;; esac

if [ -n "${BASH_SOURCE[0]:-}" ]; then _difnav_env="${BASH_SOURCE[0]}"; else _difnav_env="${(%):-%x}"; fi
DIFNAV_ROOT="$(cd "$(dirname "$_difnav_env")" && pwd)"
export DIFNAV_ROOT
unset _difnav_env

if [ -z "${ROS_DISTRO:-}" ] && [ -f /opt/ros/jazzy/setup.bash ]; then
  # shellcheck disable=SC1091
  . /opt/ros/jazzy/setup.bash
fi

if [ -x "$DIFNAV_ROOT/.venv/bin/python" ]; then
  export VIRTUAL_ENV="$DIFNAV_ROOT/.venv"
  case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
  # The wheels install the ROS packages' share/ and ament index into the venv prefix.
  case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
  esac
  case ":${CMAKE_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;;
  esac
fi

if [ -f "$DIFNAV_ROOT/ros2_ws/install/local_setup.sh" ]; then
  _difnav_setup="$DIFNAV_ROOT/ros2_ws/install/local_setup.sh"
  [ -n "${BASH_VERSION:-}" ] && _difnav_setup="$DIFNAV_ROOT/ros2_ws/install/local_setup.bash"
  [ -n "${ZSH_VERSION:-}" ] && _difnav_setup="$DIFNAV_ROOT/ros2_ws/install/local_setup.zsh"
  # shellcheck disable=SC1090
  COLCON_TRACE= . "$_difnav_setup"
  unset _difnav_setup
fi

# The project's ros2 command only where no real one exists; it never shadows a real ros2.
if ! command -v ros2 >/dev/null 2>&1 || [ "$(command -v ros2)" = "$DIFNAV_ROOT/tools/ros2/ros2" ]; then
  case ":$PATH:" in *":$DIFNAV_ROOT/tools/ros2:"*) ;; *) export PATH="$PATH:$DIFNAV_ROOT/tools/ros2" ;; esac
fi

export DIFNAV_DATA_DIR="${DIFNAV_DATA_DIR:-$DIFNAV_ROOT/data}"

# Fast DDS transports sized for 1.4 MB panoramas (8 MB shared-memory segment, 4 MB UDP socket
# buffers; see the file and README "Middleware"), unless the user chose a profile file already.
# Fast DDS 2.x (Jazzy) reads FASTRTPS_DEFAULT_PROFILES_FILE, 3.x FASTDDS_DEFAULT_PROFILES_FILE.
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ] \
   && [ -f "$DIFNAV_ROOT/ros2_ws/src/difnav_common/config/fastdds_large_messages.xml" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$DIFNAV_ROOT/ros2_ws/src/difnav_common/config/fastdds_large_messages.xml"
  export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
fi
if [ -n "$_difnav_nounset" ]; then set -u; fi
unset _difnav_nounset
