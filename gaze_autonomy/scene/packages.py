"""The models for Drake: registering ``package://gaze_autonomy`` with a PackageMap.

Finding the models and resolving URIs live one level down, in :mod:`gaze_autonomy.packages`
(recordings use them too); they are imported here for the scene's callers.
"""

from gaze_autonomy.packages import PACKAGE_NAME, models_dir, resolve_uri

__all__ = ["PACKAGE_NAME", "add_to_package_map", "models_dir", "resolve_uri"]


def add_to_package_map(package_map) -> None:
    """Registers the models with a Drake PackageMap (e.g. ``parser.package_map()``)."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.Add(PACKAGE_NAME, str(models_dir()))
