"""slam_rs: stereo visual SLAM in Rust, numpy in and numpy out.

Disparity by SAD block matching (``disparity``, ``Matcher``), coloured point clouds
(``PointCloud``), ICP registration (``register``), dataset readers (``read_kitti``,
``read_stereo_folder``, ``read_middlebury``, ``read_trajectory``), accuracy metrics
(``evaluate_trajectory``, ``disparity_metrics``) and synthetic sequences with exact ground
truth (``simulate``). Errors are ``SlamError`` subclasses: ``InvalidInputError`` (also a
``ValueError``) and ``DataFileError`` (also an ``OSError``). Heavy calls release the GIL.
"""

from .slam_rs import *  # noqa: F401,F403
from .slam_rs import __version__  # noqa: F401
from . import slam_rs as _native

__all__ = [name for name in dir(_native) if not name.startswith("_")]
__doc__ = __doc__
