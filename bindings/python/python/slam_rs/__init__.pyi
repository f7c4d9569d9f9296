"""Type stubs of the slam_rs native module (numpy in, numpy out)."""

from os import PathLike
from typing import Iterator, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, PathLike]
_Points = npt.ArrayLike  # (N, 3) float32/float64
_Image = npt.NDArray[np.uint8]  # (H, W) grey or (H, W, 3) RGB
_Pose = npt.ArrayLike  # (4, 4) or (3, 4) rigid transform

class SlamError(Exception):
    """Base class of every error raised by slam_rs."""

class InvalidInputError(SlamError, ValueError):
    """Bad input: wrong shape, dtype, NaN, mismatched sizes or an out-of-range setting."""

class DataFileError(SlamError, OSError):
    """A file or dataset folder could not be opened, parsed or written."""

# --- disparity -------------------------------------------------------------------------------

def disparity(
    left: _Image,
    right: _Image,
    *,
    window_size: int = 9,
    min_disparity: int = 0,
    num_disparities: int = 64,
    prefilter: str = "xsobel",
    prefilter_cap: int = 31,
    texture_threshold: int = 10,
    uniqueness_ratio: int = 15,
    lr_check_px: Optional[float] = 1.0,
    speckle: Optional[Tuple[int, float]] = (100, 2.0),
    subpixel: str = "equiangular",
    output_step: int = 1,
) -> npt.NDArray[np.float32]:
    """Disparity of the left image in pixels, (H, W) float32, NaN where invalid.

    subpixel: 'equiangular' (of the prefiltered costs), 'intensity' (the equiangular fit of the
    unfiltered intensities' SAD around the winner, what `run` uses), 'parabola' or 'none'.
    """

class Matcher:
    """A SAD block matcher that keeps its buffers between calls."""

    def __init__(
        self,
        *,
        window_size: int = 9,
        min_disparity: int = 0,
        num_disparities: int = 64,
        prefilter: str = "xsobel",
        prefilter_cap: int = 31,
        texture_threshold: int = 10,
        uniqueness_ratio: int = 15,
        lr_check_px: Optional[float] = 1.0,
        speckle: Optional[Tuple[int, float]] = (100, 2.0),
        subpixel: str = "equiangular",
        output_step: int = 1,
    ) -> None: ...
    def compute(self, left: _Image, right: _Image) -> npt.NDArray[np.float32]:
        """Disparity of the left image, (H, W) float32, NaN where invalid."""
    @property
    def simd(self) -> str:
        """The SIMD kernel in use."""
    @property
    def params(self) -> dict:
        """The settings (constructor keyword arguments)."""
    @property
    def max_disparity(self) -> int:
        """Largest disparity searched, pixels."""

def colorize_disparity(disparity: npt.ArrayLike, max_disparity: float) -> npt.NDArray[np.uint8]:
    """False-colour (H, W, 3) uint8 rendering, invalid pixels black."""

def read_disparity(path: _Path) -> npt.NDArray[np.float32]:
    """A .pfm (float) or .png (16-bit grey, value / 256, 0 invalid: KITTI) disparity file as
    (H, W) float32, NaN where invalid (what `slam-rs run --disparity-dir` reads)."""

def write_disparity(path: _Path, disparity: npt.ArrayLike) -> None:
    """Writes a (H, W) disparity (NaN, inf or <= 0 invalid) as .pfm or 16-bit .png by the extension."""

# --- clouds ----------------------------------------------------------------------------------

class PointCloud:
    """Positions (metres) with optional colours, normals and covariances."""

    def __init__(
        self, points: _Points, colors: Optional[npt.ArrayLike] = None, normals: Optional[npt.ArrayLike] = None
    ) -> None: ...
    @staticmethod
    def read(path: _Path) -> "PointCloud":
        """Reads a PLY file."""
    @staticmethod
    def from_disparity(
        disparity: npt.ArrayLike,
        rig: "StereoRig",
        colors: Optional[_Image] = None,
        *,
        min_depth: float = 0.0,
        max_depth: float = float("inf"),
        stride: int = 1,
        pixel_step: int = 1,
        mask: Optional[npt.NDArray[np.bool_]] = None,
    ) -> "PointCloud":
        """Back-projects an (H, W) disparity (pixels) with a rig; colours from the left image."""
    @staticmethod
    def from_depth(
        depth: npt.NDArray[np.uint16],
        intrinsics: Tuple[float, float, float, float],
        depth_scale: float,
        colors: Optional[_Image] = None,
        *,
        min_depth: float = 0.0,
        max_depth: float = float("inf"),
        stride: int = 1,
        pixel_step: int = 1,
        mask: Optional[npt.NDArray[np.bool_]] = None,
    ) -> "PointCloud":
        """Back-projects an (H, W) uint16 depth image (depth_scale units per metre)."""
    @property
    def pixels(self) -> Optional[npt.NDArray[np.uint32]]:
        """Source pixel v * W + u of each point, or None."""
    def write(self, path: _Path) -> None:
        """Writes the cloud; format by extension (.ply binary)."""
    points: npt.NDArray[np.float32]
    """(N, 3) float32 positions (a new array per access)."""
    colors: Optional[npt.NDArray[np.uint8]]
    """(N, 3) uint8 colours or None; set with uint8 or float in [0, 1]."""
    normals: Optional[npt.NDArray[np.float32]]
    """(N, 3) float32 unit normals or None."""
    @property
    def covariances(self) -> Optional[npt.NDArray[np.float32]]:
        """(N, 3, 3) float32 covariances or None."""
    @property
    def has_colors(self) -> bool: ...
    @property
    def has_normals(self) -> bool: ...
    def __len__(self) -> int: ...
    def copy(self) -> "PointCloud": ...
    def transform(self, transform: _Pose) -> None:
        """Applies a rigid transform in place."""
    def transformed(self, transform: _Pose) -> "PointCloud":
        """A transformed copy."""
    def voxel_down(self, voxel: float, mode: str = "centroid") -> "PointCloud":
        """One point per occupied voxel ('centroid' or 'first')."""
    def remove_outliers(
        self, *, k: int = 20, std_ratio: float = 2.0, radius: Optional[float] = None, min_neighbours: int = 2
    ) -> "PointCloud":
        """A copy without statistical (default) or radius outliers."""
    def estimate_normals(self, k: int = 10, viewpoint: Tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """k-NN PCA normals in place, facing the viewpoint."""
    def estimate_covariances(self, k: int = 10) -> None:
        """k-NN covariances in place."""
    def bounds(self) -> Optional[Tuple[Tuple[float, float, float], Tuple[float, float, float]]]:
        """(min, max) corners, or None when empty."""

# --- registration ----------------------------------------------------------------------------

class Registration:
    """Result of register(); check converged/degenerate/low_fitness before trusting transform."""

    @property
    def transform(self) -> npt.NDArray[np.float64]:
        """T_target_source, (4, 4) float64."""
    @property
    def fitness(self) -> float: ...
    @property
    def rmse(self) -> float: ...
    @property
    def inlier_count(self) -> int: ...
    @property
    def iterations(self) -> int: ...
    @property
    def converged(self) -> bool: ...
    @property
    def information(self) -> npt.NDArray[np.float64]:
        """(6, 6) information, rotation first."""
    @property
    def eigenvalues(self) -> npt.NDArray[np.float64]: ...
    @property
    def condition_ratio(self) -> float: ...
    @property
    def degenerate(self) -> bool: ...
    @property
    def low_fitness(self) -> bool: ...
    @property
    def is_reliable(self) -> bool: ...
    @property
    def source_points_used(self) -> int: ...
    @property
    def target_points_used(self) -> int: ...

def register(
    source: Union[PointCloud, _Points],
    target: Union[PointCloud, _Points],
    init: Optional[_Pose] = None,
    *,
    method: str = "gicp",
    voxel: Optional[float] = None,
    max_correspondence: Optional[float] = None,
    hsi: bool = False,
    max_iterations: int = 50,
    pyramid: bool = False,
    neighbours: int = 10,
    kernel: Optional[str] = None,
    kernel_scale: float = 1.0,
    sampling_stride: int = 1,
    min_fitness: float = 0.3,
    anderson: int = 3,
    photometric: float = 0.0,
) -> Registration:
    """Aligns source onto target ('gicp' | 'plane' | 'point' | 'svd'); defaults equal the CLI's.
    anderson: Anderson acceleration depth of 'point' and 'svd' (0: plain iteration).
    photometric: weight of the photometric term of 'plane' and 'gicp' (needs colours; 0: off)."""

# --- datasets --------------------------------------------------------------------------------

class StereoRig:
    """Rectified stereo calibration."""

    def __init__(
        self, fx: float, fy: float, cx: float, cy: float, baseline_m: float, width: int, height: int
    ) -> None: ...
    @staticmethod
    def read(path: _Path, width: Optional[int] = None, height: Optional[int] = None) -> "StereoRig": ...
    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    width: int
    height: int
    @property
    def K(self) -> npt.NDArray[np.float64]: ...
    @property
    def focal_baseline(self) -> float: ...
    def depth_from_disparity(self, disparity_px: float) -> Optional[float]: ...
    def to_toml(self) -> str: ...

class StereoFrame:
    """One rectified pair of a sequence."""

    index: int
    timestamp: float
    left: _Image
    right: _Image
    pose: Optional[npt.NDArray[np.float64]]

class StereoSequence:
    """A sequence on disk; indexable and iterable."""

    def __len__(self) -> int: ...
    def __getitem__(self, index: int) -> StereoFrame: ...
    def __iter__(self) -> Iterator[StereoFrame]: ...
    @property
    def rig(self) -> StereoRig: ...
    @property
    def poses(self) -> Optional[npt.NDArray[np.float64]]:
        """(N, 4, 4) ground truth or None."""
    @property
    def timestamps(self) -> npt.NDArray[np.float64]: ...
    @property
    def root(self) -> str: ...
    @property
    def layout(self) -> str: ...

class SequenceIter(Iterator[StereoFrame]):
    def __next__(self) -> StereoFrame: ...

class MiddleburyPair:
    """A Middlebury pair with ground truth."""

    left: _Image
    right: _Image
    disparity_left: Optional[npt.NDArray[np.float32]]
    disparity_right: Optional[npt.NDArray[np.float32]]
    rig: Optional[StereoRig]
    num_disparities: Optional[int]
    max_disparity: Optional[float]
    root: str

def read_kitti(path: _Path) -> StereoSequence: ...
def read_stereo_folder(path: _Path, rig: Optional[_Path] = None) -> StereoSequence: ...
def read_middlebury(path: _Path) -> MiddleburyPair: ...
def read_trajectory(path: _Path) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(timestamps (N,), poses (N, 4, 4))."""
def write_trajectory(
    path: _Path, poses: npt.ArrayLike, timestamps: Optional[Sequence[float]] = None, format: str = "tum"
) -> None: ...

# --- metrics ---------------------------------------------------------------------------------

def evaluate_trajectory(
    estimate: npt.ArrayLike,
    ground_truth: npt.ArrayLike,
    alignment: str = "se3",
    *,
    rpe_step_frames: int = 1,
    rpe_distance_m: float = 1.0,
    drift_lengths_m: Optional[Sequence[float]] = None,
    drift_step_frames: int = 1,
    drift_divide_by_nominal: bool = False,
) -> dict:
    """ATE / RPE / drift / final-pose error as a dict."""

def disparity_metrics(
    estimate: npt.ArrayLike, ground_truth: npt.ArrayLike, occlusion_mask: Optional[npt.ArrayLike] = None
) -> dict:
    """bad-N percentages, density, mean absolute error, evaluated pixels."""

# --- simulation ------------------------------------------------------------------------------

class SimFrame:
    """A rendered frame with exact ground truth."""

    index: int
    timestamp: float
    left: npt.NDArray[np.uint8]
    right: npt.NDArray[np.uint8]
    disparity: npt.NDArray[np.float32]
    depth: npt.NDArray[np.float32]
    pose: npt.NDArray[np.float64]
    occluded: Optional[npt.NDArray[np.bool_]]

class SimSequence:
    """A synthetic sequence; frames are rendered on access."""

    def __len__(self) -> int: ...
    def __getitem__(self, index: int) -> SimFrame: ...
    def __iter__(self) -> Iterator[SimFrame]: ...
    @property
    def name(self) -> str: ...
    @property
    def poses(self) -> npt.NDArray[np.float64]: ...
    @property
    def timestamps(self) -> npt.NDArray[np.float64]: ...
    @property
    def rig(self) -> StereoRig: ...
    @property
    def path_length_m(self) -> float: ...
    def write_kitti(self, path: _Path) -> None: ...

class SimIter(Iterator[SimFrame]):
    def __next__(self) -> SimFrame: ...

def simulate(
    preset: str,
    frames: Optional[int] = None,
    width: int = 640,
    height: int = 480,
    *,
    noise_sigma: float = 1.5,
    seed: int = 42,
    baseline_m: float = 0.12,
    occlusion_mask: bool = False,
) -> SimSequence:
    """'lateral' | 'frontal' | 'circle' | 'corridor'."""

# --- odometry --------------------------------------------------------------------------------

class Slam:
    """Stereo odometry and mapping, frame by frame."""

    def __init__(
        self,
        rig: StereoRig,
        *,
        method: str = "gicp",
        voxel: Optional[float] = None,
        max_depth: Optional[float] = None,
        num_disparities: Optional[int] = None,
        loop_closure: bool = True,
        max_iterations: int = 30,
        local_map_keyframes: int = 5,
        min_fitness: float = 0.3,
        huber: float = 0.5,
        huber_spread: float = 0.6,
        prediction_translation_weight: float = 0.1,
        prediction_rotation_weight: float = 0.0,
        disparity_offset: float = 0.0,
        depth_taper: float = 0.0,
        keyframe_overlap: float = 0.0,
        photometric: float = 100.0,
        photometric_huber: float = 0.75,
        subpixel: str = "intensity",
    ) -> None: ...
    def process(self, left: _Image, right: _Image, timestamp: Optional[float] = None,
                prior: Optional[npt.ArrayLike] = None,
                disparity: Optional[npt.ArrayLike] = None) -> dict:
        """Frame report: index, timestamp_s, pose (4, 4), points, fitness, rmse_m, flags, timings.

        `prior`: an external odometry's (4, 4) camera motion since the previous frame
        (T_previous_current), used instead of the constant-velocity prediction.
        `disparity`: the left view's (H, W) disparity in pixels computed elsewhere (a stereo
        camera's own, another matcher's), used instead of matching the pair; values that are
        not finite and positive are invalid."""
    @property
    def trajectory(self) -> npt.NDArray[np.float64]: ...
    @property
    def timestamps(self) -> npt.NDArray[np.float64]: ...
    @property
    def keyframes(self) -> int: ...
    @property
    def loop_closures(self) -> list: ...
    @property
    def voxel(self) -> Optional[float]: ...
    @property
    def last_disparity(self) -> npt.NDArray[np.float32]: ...
    def map(self) -> PointCloud: ...

def run(
    input: Union[_Path, StereoSequence, SimSequence],
    out: Optional[_Path] = None,
    *,
    method: str = "gicp",
    voxel: Optional[float] = None,
    max_depth: Optional[float] = None,
    num_disparities: Optional[int] = None,
    loop_closure: bool = True,
    max_frames: Optional[int] = None,
    huber: float = 0.5,
    huber_spread: float = 0.6,
    prediction_translation_weight: float = 0.1,
    prediction_rotation_weight: float = 0.0,
    disparity_offset: float = 0.0,
    depth_taper: float = 0.0,
    keyframe_overlap: float = 0.0,
    photometric: float = 100.0,
    photometric_huber: float = 0.75,
    subpixel: str = "intensity",
    odometry: Optional[_Path] = None,
    disparity_dir: Optional[_Path] = None,
) -> dict:
    """The whole pipeline over a KITTI/stereo folder, a ROS 2 bag, "sim:<preset>" or a sequence object.

    `odometry`: an external odometry's camera trajectory (KITTI file: by frame index; TUM: by
    time stamp), used as each frame's motion prior, like `slam-rs run --odometry`.
    `disparity_dir`: a folder of NNNNNN.pfm (or 16-bit NNNNNN.png, value / 256) disparities
    used instead of matching, like `slam-rs run --disparity-dir` (frames without one are skipped)."""

