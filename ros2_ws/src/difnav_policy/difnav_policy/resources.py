"""Files shipped with the package: the bundled checkpoint and the configs."""

from pathlib import Path

BUNDLED_CHECKPOINT = "difnav_default.pt"


def package_share_file(relative: str) -> Path:
    """A file shipped with the package (e.g. 'checkpoints/difnav_default.pt',
    'config/bundled.json'): from the installed share dir when the package is installed and has
    it, else from the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            installed = Path(get_package_share_directory("difnav_policy")) / relative
            if installed.exists():
                return installed
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parents[1] / relative


def default_checkpoint_path() -> Path:
    """The bundled checkpoint (checkpoints/difnav_default.pt)."""
    return package_share_file(f"checkpoints/{BUNDLED_CHECKPOINT}")
