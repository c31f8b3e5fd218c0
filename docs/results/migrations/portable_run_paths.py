"""Rewrite the paths a closed-loop battery's runs recorded to the checkout-relative form.

Until 2026-12-25 a run recorded its executor config (``battery.executor_config``) and its
recogniser's model (``model``) as absolute paths, resolved in the checkout that ran it: a
detached worktree (``/work/wt/bat30/...``), removed once its runs were published. From a
clone, ``gaze-autonomy loop-eval --report-only`` on the published folder then found none of
the runs made with a config or model (each looked made with another file) and reported only
the rest. Runs now record both relative to the checkout (``packages.portable_path``:
``docs/studies/loop_trigger/executor_confirm.yaml``, ``models/recogniser_loop``). This script
cuts each absolute path to the part from its first ``docs/``, ``models/`` or
``gaze_autonomy/`` folder on, and checks that the file it names is in this checkout; nothing
else in a run changes.

    python docs/results/migrations/portable_run_paths.py docs/results/loop* ... [--dry-run]
"""

import argparse
import json
from pathlib import Path, PurePosixPath

from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.packages import source_root

ROOTS = ("docs", "models", "gaze_autonomy")


def portable(path: str) -> str:
    """The checkout-relative form of a recorded absolute path; a relative one unchanged."""
    if not path or not PurePosixPath(path).is_absolute():
        return path
    parts = PurePosixPath(path).parts
    for k, part in enumerate(parts):
        if part in ROOTS:
            relative = PurePosixPath(*parts[k:]).as_posix()
            if not (source_root() / relative).exists():
                raise SystemExit(f"{path}: {relative} is not in this checkout")
            return relative
    raise SystemExit(f"{path}: names no file of the checkout (no {', '.join(ROOTS)} folder)")


def migrate(run_file: Path, dry_run: bool) -> bool:
    d = json.loads(run_file.read_text(encoding="utf-8"))
    battery = d.get("battery", {})
    before = (battery.get("executor_config"), d.get("model", ""))
    if battery.get("executor_config"):
        battery["executor_config"] = portable(battery["executor_config"])
    d["model"] = portable(d.get("model", ""))
    if (battery.get("executor_config"), d["model"]) == before:
        return False
    if not dry_run:
        write_text_atomic(run_file, json.dumps(d, indent=1))  # as the battery writes it
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="battery folders (with runs/)")
    parser.add_argument("--dry-run", action="store_true")
    args = parser.parse_args()
    changed = total = 0
    for folder in args.folders:
        for run_file in sorted(folder.glob("**/runs/*.json")):
            total += 1
            changed += migrate(run_file, args.dry_run)
    print(f"{changed} of {total} runs rewritten" + (" (dry run)" if args.dry_run else ""))


if __name__ == "__main__":
    main()
