"""The vision front-end: camera strip -> bearing detections, templates and image quality."""

from filter.vision.frontend import FrontEnd, FrontEndConfig
from filter.vision.quality import frame_quality, uiqi, uiqi_pairs

__all__ = ["FrontEnd", "FrontEndConfig", "frame_quality", "uiqi", "uiqi_pairs"]
