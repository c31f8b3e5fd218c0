"""The per-sample gaze CSV that ``gaze-autonomy gaze`` writes, and the job behind it.

Columns: ``t,valid,gaze_object,hit_x,hit_y,hit_z``, then ``goa:<name>`` for every object and
the support surface, then ``goas:<name>`` in the same order. Units: seconds, metres (world
frame), radians and rad/s. ``valid`` is 1 or 0; ``gaze_object`` is a name or empty; NaN
(no hit, invalid sample) is an empty field, as in recording@1's gaze.csv. Floats are
written with ``repr`` (the shortest text that reads back to the same float64).
"""

import math
from pathlib import Path

import numpy as np

from gaze_autonomy.gaze.gaze_table import GazeConfig, GazeTable, compute_gaze_table
from gaze_autonomy.io_atomic import check_output_file, write_text_atomic


def gaze_csv_header(table: GazeTable) -> list[str]:
    """The CSV's column names for a table's targets (module docstring)."""
    names = table.column_names
    return (
        ["t", "valid", "gaze_object", "hit_x", "hit_y", "hit_z"]
        + [f"goa:{n}" for n in names]
        + [f"goas:{n}" for n in names]
    )


def _number(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ""


def gaze_table_csv(table: GazeTable) -> str:
    """The CSV text of a gaze table (header, then one row per gaze sample)."""
    lines = [",".join(gaze_csv_header(table))]
    names = table.gaze_object_name
    numbers = np.concatenate([table.hit_W_m, table.goa_rad, table.goas_rad_s], axis=1)
    for i in range(len(table)):
        fields = [_number(table.t_s[i]), "1" if table.valid[i] else "0", names[i]]
        fields += [_number(x) for x in numbers[i]]
        lines.append(",".join(fields))
    return "\n".join(lines) + "\n"


def summarize_gaze_table(table: GazeTable) -> str:
    """A few lines: samples, valid share, and how the valid samples split among the targets."""
    n = len(table)
    valid = int(table.valid.sum())
    lines = [f"{n} gaze samples, {valid} valid ({100.0 * valid / max(n, 1):.1f} %)"]
    names = table.gaze_object_name[table.valid]
    for name in (*table.column_names, ""):
        share = 100.0 * np.count_nonzero(names == name) / max(valid, 1)
        lines.append(f"  {name or '(nothing)':<18} {share:5.1f} % of valid samples")
    return "\n".join(lines)


def gaze_recording_to_csv(
    recording_dir: Path, out_csv: Path, config: GazeConfig | None = None
) -> GazeTable:
    """Reads a recording@1 folder, computes its gaze table and writes the CSV atomically."""
    from gaze_autonomy.recording.io import read_recording

    recording_dir = Path(recording_dir)
    check_output_file(Path(out_csv), "--out")
    recording = read_recording(recording_dir)
    table = compute_gaze_table(recording, config or GazeConfig(), base_dir=recording_dir)
    write_text_atomic(Path(out_csv), gaze_table_csv(table), "--out")
    return table
