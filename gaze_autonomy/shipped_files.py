"""Finding the YAML files shipped with the package (scenarios, activities) by name or path."""

from pathlib import Path

from gaze_autonomy.errors import ConfigError, allowed


def shipped_names(folder: Path) -> list[str]:
    """The names (file stems) of the YAML files in a shipped folder, sorted."""
    return sorted(p.stem for p in Path(folder).glob("*.yaml"))


def shipped_yaml_path(
    name_or_path: str | Path, folder: Path, kind: str, error: type[ConfigError] = ConfigError
) -> Path:
    """The YAML file of a shipped ``kind`` called ``name_or_path``, or that path if it is a file.

    Raises ``error`` listing the shipped names when it is neither.
    """
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path
    shipped = Path(folder) / f"{name_or_path}.yaml"
    if shipped.is_file():
        return shipped
    raise error(
        f"{kind} '{name_or_path}' is neither a YAML file nor a shipped {kind}; "
        f"shipped: {allowed(shipped_names(folder))}"
    )


def read_config_text(path: Path, kind: str, error: type[ConfigError] = ConfigError) -> str:
    """A YAML configuration file's text; ``error`` naming the file if it cannot be read as
    UTF-8 text (a folder, unreadable, another encoding)."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{kind} '{path}': not UTF-8 text (byte {e.start}: {e.reason}); must be"
                    " UTF-8 YAML") from None
    except OSError as e:
        raise error(f"{kind} '{path}': cannot read ({e.strerror}); must be a readable"
                    " YAML file") from None


def yaml_error_text(e) -> str:
    """A PyYAML error on one line: 'line L, column C: problem' (the mark of the problem)."""
    mark = getattr(e, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    return f"{where}{problem}"
