"""Subcommands of the recording area: ``import`` (vendor files → recording@1) and ``validate``."""

import argparse
from pathlib import Path

from gaze_autonomy.errors import RecordingError
from gaze_autonomy.io_atomic import check_output_dir


def _resolution(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        size = None
    if not sep or size is None or min(size) < 1:
        raise argparse.ArgumentTypeError(
            f"{text!r}; must be WIDTHxHEIGHT in pixels > 0, e.g. 1088x1080"
        )
    return size


def _meshes(specs: list[str]) -> dict[str, str]:
    meshes = {}
    for spec in specs:
        name, sep, mesh = spec.partition("=")
        if not sep or not name.strip() or not mesh.strip():
            raise RecordingError(f"--mesh {spec!r}: must be NAME=FILE_OR_URI")
        meshes[name.strip()] = mesh.strip()
    return meshes


def _import(args) -> int:
    from gaze_autonomy.recording.importers import format_import_report, import_recording
    from gaze_autonomy.recording.importers.assembly import TrialInfo
    from gaze_autonomy.recording.importers.c3d import parse_body_specs
    from gaze_autonomy.recording.summary import format_summary, summarize_recording

    check_output_dir(args.out, "--out")
    rec = import_recording(
        args.format,
        args.src,
        args.out,
        info=TrialInfo(args.subject, args.activity, args.trial, args.dominant_hand),
        camera_file=args.camera,
        resolution=args.resolution,
        bodies=parse_body_specs(args.body),
        meshes=_meshes(args.mesh),
        time_offset_s=args.time_offset,
        overwrite=args.overwrite,
    )
    print(format_import_report(rec, args.format))
    print(f"wrote {args.out}:")
    print(format_summary(summarize_recording(rec)))
    return 0


def _validate(args) -> int:
    from gaze_autonomy.recording.io import validate_recording
    from gaze_autonomy.recording.summary import format_summary, summarize_recording

    rec = validate_recording(args.recording)
    print(f"{args.recording}: valid gaze-autonomy/recording@1")
    print(format_summary(summarize_recording(rec)))
    return 0


def register(subparsers) -> None:
    """Adds this area's subcommands to the ``gaze-autonomy`` parser."""
    from gaze_autonomy.recording.importers import FORMATS

    p = subparsers.add_parser(
        "import",
        help="convert an eye-tracker or motion-capture recording to recording@1",
        description=(
            "Converts SRC (a vendor export folder or file) into the recording@1 folder DIR."
            " Eye trackers: pupil-cloud (gaze.csv [+ scene_camera.json]), pupil-core"
            " (gaze_positions.csv + world.intrinsics), tobii-g3 (gazedata.gz). Motion capture:"
            " c3d (--body NAME=MARKER_GLOB), merged into DIR's recording if there is one."
            " Blinks and dropouts are kept as invalid rows; everything discarded is counted."
        ),
    )
    p.add_argument("format", choices=FORMATS, metavar="FORMAT", help=", ".join(FORMATS))
    p.add_argument("src", type=Path, metavar="SRC")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--subject", default="unknown")
    p.add_argument("--activity", default="")
    p.add_argument("--trial", type=int, default=0)
    p.add_argument("--dominant-hand", default="right", choices=("left", "right"))
    p.add_argument(
        "--camera",
        type=Path,
        metavar="FILE.json",
        help="scene camera (meta.json's camera object), overrides the vendor's",
    )
    p.add_argument(
        "--resolution",
        type=_resolution,
        metavar="WxH",
        help="scene image size (pupil-cloud, pupil-core)",
    )
    p.add_argument(
        "--body",
        action="append",
        default=[],
        metavar="NAME=MARKER_GLOB",
        help="c3d: a rigid body and its markers, e.g. box=boite:* (repeatable)",
    )
    p.add_argument(
        "--mesh",
        action="append",
        default=[],
        metavar="NAME=FILE_OR_URI",
        help="c3d: mesh of a body that is a scene object (repeatable)",
    )
    p.add_argument(
        "--time-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="c3d: seconds added to the mocap times to align them with the gaze",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the recording in DIR instead of merging into it",
    )
    p.set_defaults(func=_import)

    v = subparsers.add_parser(
        "validate",
        help="check a recording@1 folder and summarise it",
        description="Checks every file, row and mesh reference; prints durations, rates, counts.",
    )
    v.add_argument("recording", type=Path, metavar="RECORDING")
    v.set_defaults(func=_validate)
