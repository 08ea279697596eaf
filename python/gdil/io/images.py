"""Depth images in: a depth file, its intrinsics, and optionally colour, a mask and a camera pose.

What every public RGB-D data set and every camera SDK's snapshot holds, read
into the :class:`~gdil.io.frames.RecordedFrame` the bag path makes, so that
``gdil detect --depth`` runs the same detection, writes the same outputs and
fails the same way (one line, exit status 2, nothing written) as ``--bag``.

Depth (:func:`read_depth`)
    a 16-bit PNG or TIFF of depth units (times ``depth_scale``, default 1 mm,
    RealSense's and most data sets' unit), a 32-bit float TIFF in metres, or a
    ``.npy`` array (integers: depth units; floats: metres). 0, NaN, infinities
    and negative values mark missing pixels. 8-bit images are refused: they
    are not depth. PNGs are read by Pillow (matplotlib's dependency), which
    keeps all 16 bits (mode ``I;16``).
Intrinsics (:func:`read_intrinsics`)
    a ROS CameraInfo as YAML (``camera_calibration``'s ``camera_matrix`` /
    ``distortion_coefficients`` file, or a ``rostopic echo`` dump with
    ``K``/``k``, ``D``/``d``, ``width``, ``height``), JSON (``{"K": 3x3 or 9
    numbers, "width": W, "height": H}``, or ``fx``, ``fy``, ``cx``, ``cy``), or a
    text file of the 3 × 3 matrix. Without a size the depth image's is used;
    distortion is undone as for bags (:mod:`gdil.io.messages`).
Camera pose
    ``T_base_cam`` (^B T_C) from a file (:func:`gdil.io.frames.load_transform`),
    or none: then the table frame is fitted (:func:`gdil.perception.table_frame`)
    and the grasps are given in it and in the camera frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from PIL import Image, UnidentifiedImageError

from .. import inputs
from ..errors import InputFileError, InvalidInputError, NumericalError
from ..perception.segmentation import PerceptionConfig
from ..perception.table import TableFrame, table_frame
from ..robot.franka import panda
from .bag import BagError
from .frames import RecordedFrame, load_transform
from .messages import CameraModel, camera_model, undistort_depth

__all__ = [
    "TABLE_BASE_OFFSET",
    "read_color",
    "read_depth",
    "read_image_frame",
    "read_intrinsics",
    "read_mask",
]

#: Where the arm's base is assumed in the table frame (m): 0.55 m behind its
#: origin along −x, on the table plane, as in gdil's scene (table centre at x = 0.55).
#: Grasps are ranked by D (Eq. 26) of that arm; the poses are written in the table frame.
TABLE_BASE_OFFSET = (0.55, 0.0, 0.0)

_DEPTH_FORMATS = "a 16-bit PNG/TIFF (depth units), a 32-bit float TIFF (m) or a .npy array"


def _open_image(path: Path, what: str) -> Image.Image:
    if not path.exists():
        raise InputFileError(path, f"no such file ({what})")
    if path.is_dir():
        raise InputFileError(path, f"is a folder, not an image ({what})")
    try:
        im = Image.open(path)
        im.load()
    except UnidentifiedImageError:
        raise InputFileError(path, f"not an image ({what}: expected {_FORMATS[what]})") from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise InputFileError(path, f"cannot be decoded as an image ({what}: {exc})") from None
    return im


_FORMATS = {
    "depth": _DEPTH_FORMATS,
    "colour": "a PNG or JPEG colour image",
    "mask": "a PNG of the workspace (non-zero = in it) or a .npy array",
}


def _load_npy(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise InputFileError(path, f"no such file ({what})")
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputFileError(path, f"not a .npy array ({what}: {exc})") from None
    if not isinstance(arr, np.ndarray):
        raise InputFileError(path, f"holds several arrays; save the {what} alone with np.save")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    return arr


def read_depth(path: str | Path, *, depth_scale: float = 0.001) -> np.ndarray:
    """Depth in metres (H, W) float32 from a file (module doc); 0 = missing.

    Raises:
        InputFileError: a missing file, not an image or array, an 8-bit or
            colour image, or no valid depth at all.
    """
    p = Path(path)
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise InvalidInputError(f"depth_scale: must be positive (m per unit), got {depth_scale!r}")
    if p.suffix.lower() == ".npy":
        raw = _load_npy(p, "depth")
        kind = "f" if raw.dtype.kind == "f" else ("u" if raw.dtype.kind in "ui" else "")
        if not kind:
            raise InputFileError(p, f"a {raw.dtype} array is not depth ({_DEPTH_FORMATS})")
    else:
        with _open_image(p, "depth") as im:
            mode = im.mode
            if mode in ("I;16", "I;16L", "I;16B", "I;16N", "I"):
                raw, kind = np.asarray(im), "u"
            elif mode == "F":
                raw, kind = np.asarray(im), "f"
            else:
                bits = "8-bit " if mode in ("L", "P", "1", "RGB", "RGBA", "LA") else ""
                raise InputFileError(
                    p,
                    f"a {bits}{mode} image is not a depth image; save depth as {_DEPTH_FORMATS}",
                )
    if raw.ndim != 2:
        raise InputFileError(p, f"depth must be one channel (H, W), got shape {raw.shape}")
    if kind == "u":
        d = raw.astype(np.float32) * np.float32(depth_scale)
        d[raw < 0] = 0.0
    else:
        d = raw.astype(np.float32)
        with np.errstate(invalid="ignore"):
            d[~np.isfinite(d) | (d < 0)] = 0.0
    if not np.any(d > 0):
        raise InputFileError(
            p, "holds no depth: every pixel is 0 or NaN (is it the depth image of the camera?)"
        )
    return d


def read_color(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """An RGB image (H, W, 3) uint8; ``shape`` (H, W): the depth image's, which it must match."""
    p = Path(path)
    with _open_image(p, "colour") as im:
        rgb = np.asarray(im.convert("RGB"))
    if shape is not None and rgb.shape[:2] != tuple(shape):
        raise InvalidInputError(
            f"--color {p}: the colour image is {rgb.shape[1]} x {rgb.shape[0]} but the depth "
            f"image is {shape[1]} x {shape[0]}; give the colour image registered (aligned) to "
            "the depth"
        )
    return rgb


def read_mask(path: str | Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The workspace mask (H, W) bool (non-zero = in it); ``shape`` as :func:`read_color`."""
    p = Path(path)
    if p.suffix.lower() == ".npy":
        m = _load_npy(p, "mask")
    else:
        with _open_image(p, "mask") as im:
            m = np.asarray(im.convert("L") if im.mode in ("RGB", "RGBA", "P", "LA") else im)
    if m.ndim != 2:
        raise InputFileError(p, f"a mask must be one channel (H, W), got shape {m.shape}")
    m = np.asarray(m != 0)
    if shape is not None and m.shape != tuple(shape):
        raise InvalidInputError(
            f"--mask {p}: the mask is {m.shape[1]} x {m.shape[0]} but the depth image is "
            f"{shape[1]} x {shape[0]}"
        )
    if not m.any():
        raise InvalidInputError(f"--mask {p}: the mask selects no pixel (all zero)")
    return m


# ---------------------------------------------------------------- intrinsics
def _numbers(value: Any) -> list[float]:
    if isinstance(value, dict):  # camera_calibration: {rows, cols, data}
        value = value.get("data")
    arr = np.asarray(value, dtype=float).reshape(-1)
    return [float(x) for x in arr]


def _first(doc: dict, *keys: str) -> Any:
    for k in keys:
        if k in doc:
            return doc[k]
    return None


def _camera_info_doc(doc: Any) -> SimpleNamespace:
    """A CameraInfo-like namespace from a parsed YAML/JSON document."""
    if not isinstance(doc, dict):
        raise ValueError(f"expected a mapping of fields, got {type(doc).__name__}")
    K = _first(doc, "K", "k", "camera_matrix", "intrinsic_matrix", "intrinsics", "matrix")
    if K is None and all(k in doc for k in ("fx", "fy", "cx", "cy")):
        K = [doc["fx"], 0.0, doc["cx"], 0.0, doc["fy"], doc["cy"], 0.0, 0.0, 1.0]
    if K is None:
        raise ValueError("no camera matrix (K, k, camera_matrix or fx, fy, cx, cy)")
    D = _first(doc, "D", "d", "distortion_coefficients", "distortion", "coeffs")
    return SimpleNamespace(
        K=_numbers(K),
        D=_numbers(D) if D is not None else [],
        width=int(_first(doc, "width", "image_width") or 0),
        height=int(_first(doc, "height", "image_height") or 0),
        distortion_model=str(_first(doc, "distortion_model", "model") or ""),
    )


def read_intrinsics(path: str | Path, size: tuple[int, int] | None = None) -> CameraModel:
    """The camera model of an intrinsics file (module doc).

    Args:
        path: the file (``.yaml``/``.yml``, ``.json``, or text with 9 numbers).
        size: (width, height) of the depth image: used when the file gives no
            size, and checked against the file's when it does.

    Raises:
        InputFileError: an unreadable or garbled file.
        InvalidInputError: not a pinhole K, a size that differs from the depth
            image's, or a principal point outside the image.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    try:
        if suffix in (".yaml", ".yml", ".json"):
            if suffix == ".json":
                doc = inputs.load_document(p)
            else:
                text = inputs.read_text(p)
                # a `rostopic echo` dump ends with a document separator
                lines = [ln for ln in text.splitlines() if ln.strip() != "---"]
                doc = inputs.parse_document(p, "\n".join(lines))
            msg = _camera_info_doc(doc)
        else:
            text = inputs.read_text(p)
            body = " ".join(ln.split("#", 1)[0] for ln in text.splitlines())
            body = body.replace(",", " ").replace("[", " ").replace("]", " ").replace(";", " ")
            vals = [float(v) for v in body.split()]
            if len(vals) != 9:
                raise ValueError(f"{len(vals)} numbers, a 3 x 3 matrix has 9")
            msg = SimpleNamespace(K=vals, D=[], width=0, height=0, distortion_model="")
    except (ValueError, TypeError) as exc:
        raise InputFileError(p, f"not camera intrinsics ({exc})") from None
    if msg.width <= 0 or msg.height <= 0:
        if size is None:
            raise InputFileError(p, "gives no image size (width, height); pass the depth's size")
        msg.width, msg.height = int(size[0]), int(size[1])
    elif size is not None and (msg.width, msg.height) != (int(size[0]), int(size[1])):
        raise InvalidInputError(
            f"--intrinsics {p}: the intrinsics are for a {msg.width} x {msg.height} image but "
            f"the depth image is {size[0]} x {size[1]}; give the depth camera's intrinsics (or "
            "the depth image at that resolution)"
        )
    cam = camera_model(msg, f"--intrinsics {p}")
    K = cam.intrinsics
    if not (0.0 <= K.cx <= K.width and 0.0 <= K.cy <= K.height):
        raise InvalidInputError(
            f"--intrinsics {p}: the principal point ({K.cx:.1f}, {K.cy:.1f}) lies outside the "
            f"{K.width} x {K.height} depth image; the intrinsics are for another image size"
        )
    return cam


# --------------------------------------------------------------------- frame
def _check_looks_down(T: np.ndarray, where: str) -> None:
    down = -float(T[2, 2])  # the optical axis' component along −z_B
    if down < math.sin(math.radians(10.0)):
        elev = math.degrees(math.asin(max(-1.0, min(1.0, -down))))
        raise InvalidInputError(
            f"{where}: the camera looks up ({elev:.0f} deg above the horizon in the base "
            "frame): it cannot see a table top; check the pose (^B T_C, the optical frame in "
            "the base frame, not its inverse)"
        )


def read_image_frame(
    depth: str | Path,
    intrinsics: str | Path,
    *,
    color: str | Path | None = None,
    mask: str | Path | None = None,
    camera_pose: str | Path | np.ndarray | None = None,
    q: Sequence[float] | None = None,
    depth_scale: float = 0.001,
    perception: PerceptionConfig | None = None,
    robot: Any = None,
) -> tuple[RecordedFrame, TableFrame | None]:
    """A :class:`RecordedFrame` from image files, and the fitted table frame (None with a pose).

    Args:
        depth, intrinsics, color, mask: the files (module doc).
        camera_pose: ^B T_C (a file or a 4 × 4 array); None fits the table frame
            (:func:`gdil.perception.table_frame`) and uses it as the base frame,
            with the arm assumed at :data:`TABLE_BASE_OFFSET`.
        q: the arm's joint positions (default: the robot's home configuration);
            the IK seed and the origin of the manipulability direction.
        depth_scale: metres per unit of integer depth.
        perception: the plane-fit settings of the table frame.
        robot: the arm model (default the Panda).

    Returns:
        ``(frame, table)``: ``frame.frames`` holds ``"camera"`` (^C T_B) and, with
        a fitted table, ``"table"`` (^T T_B).

    Raises:
        InputFileError, InvalidInputError: a bad file, sizes that differ, a camera
        that looks up, no table in view.
    """
    depth_path = Path(depth)
    d = read_depth(depth_path, depth_scale=depth_scale)
    h, w = d.shape
    cam = read_intrinsics(intrinsics, (w, h))
    d = undistort_depth(d, cam)
    rgb = None if color is None else read_color(color, (h, w))
    ws = None if mask is None else read_mask(mask, (h, w))
    if ws is not None and not np.any(d[ws] > 0):
        raise InvalidInputError(f"--mask {mask}: no pixel inside the mask has depth")
    robot = panda() if robot is None else robot
    q_arr = np.asarray(robot.q_home if q is None else q, dtype=float).reshape(-1)
    names = tuple(robot.joint_names)
    if q_arr.shape != (len(names),) or not np.all(np.isfinite(q_arr)):
        raise InvalidInputError(f"q: need {len(names)} finite joint positions, got {list(q_arr)}")
    table: TableFrame | None = None
    frames: dict[str, np.ndarray] = {}
    if camera_pose is None:
        try:
            table = table_frame(d, cam.intrinsics, mask=ws, config=perception)
        except NumericalError as exc:
            raise InvalidInputError(f"--table-frame: {exc}") from None
        T_base_table = np.eye(4)
        T_base_table[:3, 3] = TABLE_BASE_OFFSET
        T = T_base_table @ table.T_table_cam
        frames["table"] = np.linalg.inv(T_base_table)
        source, base = "table_frame", "gdil_base"
    else:
        if isinstance(camera_pose, (str, Path)):
            T = load_transform(camera_pose, f"--camera-pose {camera_pose}")
        else:
            T = np.asarray(camera_pose, dtype=float)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise BagError("camera_pose: must be a finite 4 x 4 transform")
        _check_looks_down(
            T,
            f"--camera-pose {camera_pose}"
            if isinstance(camera_pose, (str, Path))
            else "camera_pose",
        )
        source, base = "given", "base"
    frames["camera"] = np.linalg.inv(T)
    topics = {"depth": str(depth_path), "intrinsics": str(intrinsics)}
    if color is not None:
        topics["color"] = str(color)
    if mask is not None:
        topics["mask"] = str(mask)
    frame = RecordedFrame(
        depth=d,
        intrinsics=cam.intrinsics,
        T_base_cam=T,
        q=q_arr,
        joint_names=names,
        stamp=0.0,
        time=0.0,
        pose_source=source,  # type: ignore[arg-type]
        camera_frame="camera",
        base_frame=base,
        topics=topics,
        distortion_model=cam.distortion_model,
        source="image",
        color=rgb,
        mask=ws,
        frames=frames,
    )
    return frame, table
