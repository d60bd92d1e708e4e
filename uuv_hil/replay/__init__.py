"""Replay run logs in Rerun: `.mcap` -> `.rrd`, a spawned or running viewer, or live.

Physics code never imports this package.
"""

from uuv_hil.replay.live import LiveViewer
from uuv_hil.replay.rerun_views import replay

__all__ = ["LiveViewer", "replay"]
