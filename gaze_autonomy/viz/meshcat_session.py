"""Meshcat for the command line: started by a command (never by library code), pointed at the
workspace, recording when asked; and the recording written out at the end."""

import sys
from pathlib import Path

from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.viz.camera import set_workspace_camera

RECORDING_FPS = 30.0


def open_meshcat(live: bool, record: bool, wait_for_browser: bool = False):
    """A Meshcat on localhost (None when neither ``live`` nor ``record``): its URL printed for a
    live view (and, with ``wait_for_browser`` on a terminal, Enter awaited), recording at
    :data:`RECORDING_FPS` when ``record``."""
    if not (live or record):
        return None
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    set_workspace_camera(meshcat)
    if live:
        print(f"meshcat: {meshcat.web_url()}", file=sys.stderr)
        if wait_for_browser and sys.stdin.isatty():
            input(f"open {meshcat.web_url()} in a browser, then press Enter to start ... ")
    if record:
        meshcat.StartRecording(frames_per_second=RECORDING_FPS,
                               set_visualizations_while_recording=live)
    return meshcat


def write_recording(meshcat, path, edit=None) -> None:
    """Ends the recording and writes its standalone HTML to ``path`` (atomically), passed
    through ``edit(html) -> html`` first if given."""
    meshcat.StopRecording()
    meshcat.PublishRecording()
    page = meshcat.StaticHtml()
    write_text_atomic(Path(path), edit(page) if edit else page, "--record")
