"""Files shipped with the package: the bundled checkpoint."""

from pathlib import Path

BUNDLED_CHECKPOINT = "difnav_default.pt"


def default_checkpoint_path() -> Path:
    """The bundled checkpoint: the installed share dir when the package is installed, else the
    source tree (both hold checkpoints/difnav_default.pt)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            installed = Path(get_package_share_directory("difnav_policy")) / "checkpoints"
            if (installed / BUNDLED_CHECKPOINT).exists():
                return installed / BUNDLED_CHECKPOINT
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parents[1] / "checkpoints" / BUNDLED_CHECKPOINT
