"""3-D playback of runs in meshcat: self-contained HTML recordings and a live viewer.

* :func:`record_html` writes one HTML file that plays a run at real time, offline.
* :class:`LiveViewer` / :func:`serve` start a loopback-only meshcat server and stream a
  run to it (``pinftc view RUN_DIR``).

Imported on demand (``import pinftc`` does not load meshcat).
"""

from pinftc.viewer.live import LiveViewer, find_results, serve
from pinftc.viewer.recording import SceneRecorder, record_html
from pinftc.viewer.scene import GEOMETRY_CHOICES, RunScene, frame_schedule

__all__ = [
    "GEOMETRY_CHOICES",
    "LiveViewer",
    "RunScene",
    "SceneRecorder",
    "find_results",
    "frame_schedule",
    "record_html",
    "serve",
]
