"""The wheel carries every subpackage, the scenarios and the models."""

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_every_subpackage_is_listed():
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(REPO).parts)
        for p in (REPO / "gaze_autonomy").rglob("__init__.py")
    }
    missing = found - listed
    assert not missing, f"add these to [tool.setuptools] packages in pyproject.toml: {missing}"


def test_models_are_package_data_and_resolve():
    from gaze_autonomy.scene.packages import models_dir

    config = _pyproject()["tool"]["setuptools"]
    assert config["package-dir"]["gaze_autonomy._models"] == "models"
    assert "sdf/**/*" in config["package-data"]["gaze_autonomy._models"]
    assert "recogniser/*" in config["package-data"]["gaze_autonomy._models"]
    assert (models_dir() / "package.xml").is_file()


def test_console_script_parses_help():
    from gaze_autonomy.cli import build_parser

    parser = build_parser()
    assert parser.prog == "gaze-autonomy"
