"""Where the models live, and how ``package://gaze_autonomy/...`` URIs resolve.

In a source checkout the models are ``<repo>/models`` (``models/package.xml``); in an installed
wheel they are ``gaze_autonomy/_models``. Either way ``package://gaze_autonomy/sdf/...`` names
``models/sdf/...``. This sits below every area (recordings name meshes by these URIs);
``scene.packages`` adds the Drake side (``add_to_package_map``).
"""

from pathlib import Path

from gaze_autonomy.errors import ModelError

PACKAGE_NAME = "gaze_autonomy"
_URI_PREFIX = f"package://{PACKAGE_NAME}/"


def models_dir() -> Path:
    """The folder holding ``package.xml`` and ``sdf/``."""
    here = Path(__file__).resolve()
    candidates = [here.parent / "_models", here.parents[1] / "models"]
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    raise ModelError(
        "cannot find the gaze_autonomy models: no package.xml in "
        + " or ".join(str(c) for c in candidates)
    )


def source_root() -> Path:
    """The folder above the package: the source checkout's root (``models/``, ``docs/``), or
    site-packages for an installed wheel."""
    return Path(__file__).resolve().parents[1]


def portable_path(path) -> str:
    """``path`` as a record keeps it: relative to :func:`source_root` when inside it
    (``models/recogniser_loop``, ``docs/studies/loop_trigger/executor_confirm.yaml``), so a record
    made in one checkout (a worktree since removed) still names the same file in another; else
    absolute."""
    resolved = Path(path).resolve()
    try:
        return resolved.relative_to(source_root()).as_posix()
    except ValueError:
        return str(resolved)


def resolve_uri(uri: str, base_dir: Path | None = None) -> Path:
    """The file a ``package://gaze_autonomy/...`` URI, absolute path or relative path names.

    Relative paths are taken relative to ``base_dir`` (e.g. a recording folder).
    """
    if uri.startswith("package://"):
        if not uri.startswith(_URI_PREFIX):
            raise ModelError(f"unknown package in URI '{uri}'; known packages: {PACKAGE_NAME}")
        path = models_dir() / uri[len(_URI_PREFIX):]
    else:
        path = Path(uri)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
    if not path.is_file():
        raise ModelError(f"'{uri}' resolves to {path}, which does not exist")
    return path
