"""What the bad-input battery (tests/test_bad_input.py) shares: seed inputs, mutations, the check.

A bad input must end in exit status 2 with one line that names the file (and the line and
field where there is one) and what was allowed, never a traceback, and leave no output.
``Battery.refused`` checks exactly that; ``Battery.attempt`` runs a reader on a mutated input
and, if the reader refuses it, runs the command too (a mutation may also give a valid input:
then it is counted as accepted). The counts go to the test summary (conftest.py).
"""

import csv
import gzip
import io
import json
import re
from collections import Counter
from pathlib import Path

import yaml
from hypothesis import strategies as st

from gaze_autonomy import cli
from gaze_autonomy.errors import GazeAutonomyError

COUNTS: Counter = Counter()  # (kind, name, outcome) -> inputs tried; printed by conftest.py

# A refusal must say what was allowed; these are the ways our messages say it.
ALLOWED_WORDS = re.compile(
    r"must|allow(ed|s)|expected|known|needs?|give|choose|required|shipped|only|should|"
    r"import one|name the|pass --|bodies|has |holds|at least|one of",
    re.I,
)
# tqdm bars (stderr) are not part of the message: "stats:   0%|          | 0/3 [...]".
_PROGRESS = re.compile(r"\d+%\|")
# Writable-looking places where this process may not write, even as root: /sys refuses
# new files with EACCES in a container. Probed at run time; tests skip where it is writable.
READ_ONLY_DIR = Path("/sys")


def read_only_dir() -> Path | None:
    """A folder this process cannot create files in (None if there is none to use)."""
    try:
        (READ_ONLY_DIR / "gaze_autonomy_probe").touch()
    except OSError:
        return READ_ONLY_DIR
    (READ_ONLY_DIR / "gaze_autonomy_probe").unlink()
    return None


def _tree(paths) -> dict:
    """Everything at and under ``paths`` (name -> bytes or 'dir'), to see what a run left."""
    seen = {}
    for root in paths:
        root = Path(root)
        if not root.exists():
            continue
        for p in [root, *root.rglob("*")] if root.is_dir() else [root]:
            seen[str(p)] = "dir" if p.is_dir() else p.read_bytes()
    return seen


def check_message(line: str, names: list[str]) -> None:
    """One line naming one of ``names`` and what is allowed."""
    assert "\n" not in line and line.strip(), repr(line)
    assert "Traceback" not in line, line
    assert any(n in line for n in names), f"names none of {names}: {line}"
    assert ALLOWED_WORDS.search(line), f"does not say what is allowed: {line}"


def refused(capsys, argv: list[str], names: list[str], watch=(), kind="command", name=None):
    """Runs the command; asserts exit 2, one line naming a file of ``names`` and what was
    allowed, and that nothing under ``watch`` (output paths and their folders) changed."""
    watch = [Path(w) for w in watch]
    before = _tree(watch)
    capsys.readouterr()
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    lines = [x for x in err.splitlines() if x.strip() and not _PROGRESS.search(x)]
    assert code == cli.EXIT_REFUSED, f"exit {code} for {argv}:\n{err}"
    assert len(lines) == 1, f"{argv}: stderr is not one line:\n{err}"
    assert lines[0].startswith(f"gaze-autonomy {argv[0]}: error: ") or lines[0].startswith(
        "gaze-autonomy: error: "
    ), lines[0]
    check_message(lines[0], names)
    assert _tree(watch) == before, f"{argv} left output behind"
    COUNTS[(kind, name or argv[0], "refused")] += 1
    return lines[0]


def attempt(capsys, reader, argv, names, watch=(), kind="reader", name=""):
    """A mutated input: the reader accepts it (counted) or refuses it as :func:`refused` asks
    (the command is then run on it too; ``argv`` None: no command reads it yet, so the
    reader's own message is checked). Anything else (a traceback) fails the test."""
    try:
        reader()
    except GazeAutonomyError as e:
        check_message(str(e), names)
        if argv is None:
            COUNTS[(kind, name, "refused")] += 1
        else:
            refused(capsys, argv, names, watch, kind=kind, name=name)
        return "refused"
    COUNTS[(kind, name, "accepted")] += 1
    return "accepted"


# ----------------------------------------------------------------------------- mutations

BAD_CELLS = [
    "", " ", "nan", "NaN", "inf", "-inf", "1e400", "-1e400", "abc", "0x1A", "1,5", "True",
    "None", "9" * 30, "-1", "0", "1e-320", "\u0661", "\u00bd", "1_000", '"', "\t", "é",
]
JSON_VALUES = st.one_of(
    st.sampled_from([None, True, False, "", "x", "１", -1, 0, 10**30, -1e308, [], {}, [1, 2],
                     [[1, 2], [3]], [["a"]], {"a": 1}]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.text(max_size=5),
)
TEXT_OPS = ("truncate", "empty", "utf16", "latin1", "bad_byte", "nul")


def text_mutation(data, text: str) -> bytes:
    """A file-level fault: cut short, empty, another encoding, a stray byte or NUL."""
    op = data.draw(st.sampled_from(TEXT_OPS), label="text op")
    raw = text.encode("utf-8")
    if op == "truncate":
        return raw[: data.draw(st.integers(0, max(len(raw) - 1, 0)), label="cut at")]
    if op == "empty":
        return b""
    if op == "utf16":
        return text.encode("utf-16")
    at = data.draw(st.integers(0, len(raw)), label="at")
    if op == "latin1":
        return (text[:at] + "é" + text[at:]).encode("latin-1", errors="replace")
    return raw[:at] + (b"\xff\xfe" if op == "bad_byte" else b"\x00") + raw[at:]


CSV_OPS = ("cell", "cell", "cell", "swap_rows", "duplicate_row", "drop_column", "extra_column",
           "short_row", "long_row", "rename_header", "header_only", "blank_line", "text")


def csv_mutation(data, text: str) -> bytes:
    """A fault in a CSV file: a bad cell, time backwards, columns missing or extra, ..."""
    op = data.draw(st.sampled_from(CSV_OPS), label="csv op")
    if op == "text":
        return text_mutation(data, text)
    rows = list(csv.reader(io.StringIO(text, newline="")))
    header, body = rows[0], rows[1:]
    if op == "header_only":
        body = []
    elif op == "rename_header":
        k = data.draw(st.integers(0, len(header) - 1), label="column")
        header = [*header[:k], header[k] + "_x", *header[k + 1:]]
    elif op in ("drop_column", "extra_column"):
        k = data.draw(st.integers(0, len(header) - 1), label="column")
        if op == "drop_column":
            header, body = [*header[:k], *header[k + 1:]], [[*r[:k], *r[k + 1:]] for r in body]
        else:
            header, body = [*header, "extra"], [[*r, "1"] for r in body]
    elif body:
        i = data.draw(st.integers(0, len(body) - 1), label="row")
        if op == "cell":
            k = data.draw(st.integers(0, len(header) - 1), label="column")
            body[i] = list(body[i])
            body[i][k] = data.draw(st.sampled_from(BAD_CELLS) | st.text(max_size=4), label="cell")
        elif op == "swap_rows" and i + 1 < len(body):
            body[i], body[i + 1] = body[i + 1], body[i]
        elif op == "duplicate_row":
            body.insert(i, list(body[i]))
        elif op == "short_row":
            body[i] = body[i][:-1]
        elif op == "long_row":
            body[i] = [*body[i], "1"]
        elif op == "blank_line":
            body.insert(i, [])
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(body)
    return out.getvalue().encode("utf-8")


def _paths(value, prefix=()):
    """Every key path into nested dicts and lists (the root included)."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, (*prefix, i))


def tree_mutation(data, value):
    """A fault in parsed JSON/YAML/msgpack data: one value replaced by another type or
    number, a key removed, an unknown key added."""
    paths = list(_paths(value))
    path = data.draw(st.sampled_from(paths), label="path")
    op = data.draw(st.sampled_from(("replace", "replace", "delete", "extra")), label="tree op")
    new = data.draw(JSON_VALUES, label="value")
    if not path:
        return new if op == "replace" else value
    parent = value
    for k in path[:-1]:
        parent = parent[k]
    key = path[-1]
    if op == "replace":
        parent[key] = new
    elif op == "delete":
        del parent[key]
    elif isinstance(parent, dict):
        parent["unexpected_key"] = new
    else:
        parent.append(new)
    return value


def json_mutation(data, text: str) -> bytes:
    if data.draw(st.booleans(), label="file-level"):
        return text_mutation(data, text)
    value = tree_mutation(data, json.loads(text))
    return json.dumps(value, allow_nan=True).encode("utf-8")


def yaml_mutation(data, text: str) -> bytes:
    if data.draw(st.integers(0, 3), label="file-level") == 0:
        return text_mutation(data, text)
    value = tree_mutation(data, yaml.safe_load(text))
    return yaml.safe_dump(value, allow_unicode=True).encode("utf-8")


def json_lines_mutation(data, text: str) -> bytes:
    """Tobii gazedata: one line's record mutated, two lines swapped (time backwards), cut."""
    lines = text.splitlines()
    op = data.draw(st.sampled_from(("record", "record", "swap", "text")), label="lines op")
    if op == "text":
        return text_mutation(data, text)
    i = data.draw(st.integers(0, len(lines) - 2), label="line")
    if op == "swap":
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    else:
        lines[i] = json.dumps(tree_mutation(data, json.loads(lines[i])), allow_nan=True)
    return ("\n".join(lines) + "\n").encode("utf-8")


def gzip_bytes(raw: bytes) -> bytes:
    return gzip.compress(raw, mtime=0)


def replace_with_folder(path: Path) -> None:
    """A folder where a file belongs."""
    path = Path(path)
    if path.is_dir():
        return
    path.unlink(missing_ok=True)
    path.mkdir()
    (path / "x").write_text("x")

