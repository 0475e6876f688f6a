"""Files shipped with the ROS packages (the bundled checkpoint, the configs, difnav_msgs' .msg
definitions): the one lookup every module uses to find them."""

from pathlib import Path

BUNDLED_CHECKPOINT = "difnav_default.pt"

# The workspace's src/ when this module runs from a source checkout (ros2_ws/src/difnav_policy/
# difnav_policy/resources.py; colcon --symlink-install links the installed module here too).
_SOURCE_PACKAGES = Path(__file__).resolve().parents[2]


def package_share_file(relative: str, package: str = "difnav_policy") -> Path:
    """A file or directory shipped with package (e.g. 'checkpoints/difnav_default.pt',
    'config/bundled.json', 'config/ablations'; for difnav_msgs 'msg'): from the package's share
    directory in the ament index when the package is installed and has it, else from the
    package's own directory in the source tree (a checkout that was not built, or a file added
    since the last build). The path is returned even when neither has it: callers check."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            installed = Path(get_package_share_directory(package)) / relative
            if installed.exists():
                return installed
        except (PackageNotFoundError, LookupError, OSError, ValueError):
            pass
    except ImportError:
        pass
    return _SOURCE_PACKAGES / package / relative


def default_checkpoint_path() -> Path:
    """The bundled checkpoint (checkpoints/difnav_default.pt)."""
    return package_share_file(f"checkpoints/{BUNDLED_CHECKPOINT}")
