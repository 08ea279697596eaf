"""Decode the camera messages a recorded frame is made of: depth images and CameraInfo.

Works on the message objects of :mod:`gdil.bags` (rosbags), from ROS 1 and
ROS 2 bags alike (ROS 1 spells CameraInfo's matrices ``K``/``D``, ROS 2 ``k``/``d``).
The generic decoders (tf transforms, JointState) live in :mod:`gdil.bags.messages`
and are re-exported here.

Depth encodings
---------------
* ``16UC1`` / ``mono16`` (RealSense Viewer's Z16): unsigned depth units, times
  ``depth_scale`` (default 1 mm; RealSense bags record their ``Depth Units``).
* ``32FC1``: metres.
* ``sensor_msgs/CompressedImage`` in the ``compressedDepth`` format of
  ``compressed_depth_image_transport`` (PNG of 16UC1, or of the quantised inverse
  depth for 32FC1) and plain 16-bit PNG. Lossy formats (JPEG) and ``rvl`` are refused.

0, NaN and infinities mark missing pixels; :func:`depth_image` returns 0 there.

Distortion
----------
Depth cameras publish rectified depth (the D435's depth stream has all-zero
coefficients), so any model whose coefficients are all zero is a pinhole camera.
``plumb_bob``, ``rational_polynomial`` and RealSense's ``Brown Conrady`` with
non-zero coefficients are undistorted (the depth image is resampled onto the
pinhole grid of the same K by nearest neighbour, which keeps depth edges sharp;
planar depth is unchanged by undistortion). Other models (``equidistant``,
``Kannala Brandt4``, ``Inverse``/``Modified Brown Conrady``, ...) with non-zero
coefficients raise :class:`~gdil.bags.BagError`.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image

from ..bags.bag import BagError
from ..bags.messages import joint_positions, quaternion_matrix, transform_matrix
from ..perception.camera import Intrinsics

__all__ = [
    "CameraModel",
    "camera_model",
    "depth_image",
    "joint_positions",
    "quaternion_matrix",
    "transform_matrix",
]

#: Depth encodings of sensor_msgs/Image gdil reads, and their numpy dtypes.
DEPTH_ENCODINGS = {"16uc1": "u2", "mono16": "u2", "32fc1": "f4"}

#: Distortion models whose coefficients gdil applies (OpenCV's k1 k2 p1 p2 k3 [k4 k5 k6]).
BROWN_MODELS = ("plumb_bob", "rational_polynomial", "brown conrady", "brown_conrady")


@dataclass(frozen=True)
class CameraModel:
    """A camera's pinhole intrinsics and its distortion (model name, coefficients)."""

    intrinsics: Intrinsics
    distortion_model: str
    coefficients: tuple[float, ...]

    @property
    def distorted(self) -> bool:
        return any(c != 0.0 for c in self.coefficients)


def _field(msg: Any, *names: str) -> Any:
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise BagError(f"a {type(msg).__name__} message has none of the fields {names}")


def camera_model(msg: Any, topic: str = "camera info") -> CameraModel:
    """Intrinsics and distortion of a ``sensor_msgs/CameraInfo`` message.

    Raises:
        BagError: K is not a pinhole matrix, binning or a region of interest
            is set, or the distortion model is one gdil does not handle.
    """
    K = np.asarray(_field(msg, "K", "k"), dtype=float).reshape(-1)
    D = tuple(float(x) for x in np.asarray(_field(msg, "D", "d"), dtype=float).reshape(-1))
    model = str(getattr(msg, "distortion_model", "") or "").strip()
    w, h = int(getattr(msg, "width", 0)), int(getattr(msg, "height", 0))
    if K.size != 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        raise BagError(f"{topic}: K = {K.tolist()} is not a camera matrix (fx, fy must be > 0)")
    if abs(K[1]) > 1e-9 or abs(K[3]) > 1e-9 or abs(K[8] - 1.0) > 1e-9:
        raise BagError(
            f"{topic}: K has skew or is not normalised ({K.tolist()}); gdil needs a "
            "pinhole K = [fx 0 cx; 0 fy cy; 0 0 1]"
        )
    bx, by = int(getattr(msg, "binning_x", 0)), int(getattr(msg, "binning_y", 0))
    roi = getattr(msg, "roi", None)
    if bx > 1 or by > 1 or (roi is not None and int(getattr(roi, "width", 0)) > 0):
        raise BagError(
            f"{topic}: binning or a region of interest is set; record the full, "
            "unbinned depth image"
        )
    if w <= 0 or h <= 0:
        raise BagError(f"{topic}: the image size is {w} x {h}; the CameraInfo must give it")
    name = model.lower()
    if any(D) and name not in BROWN_MODELS:
        raise BagError(
            f"{topic}: distortion model {model!r} with non-zero coefficients is not supported; "
            f"gdil undistorts {', '.join(BROWN_MODELS[:3])} (or record rectified depth)"
        )
    if any(D) and len(D) not in (4, 5, 8, 12, 14):
        raise BagError(f"{topic}: {len(D)} distortion coefficients for {model!r}; expected 5 or 8")
    K_ = Intrinsics(float(K[0]), float(K[4]), float(K[2]), float(K[5]), w, h)
    return CameraModel(K_, model, D)


def _distort(x: np.ndarray, y: np.ndarray, D: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's forward distortion of normalised coordinates (k1 k2 p1 p2 [k3 [k4 k5 k6]])."""
    d = list(D) + [0.0] * (8 - len(D))
    k1, k2, p1, p2, k3, k4, k5, k6 = d[:8]
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def undistort_depth(depth: np.ndarray, camera: CameraModel) -> np.ndarray:
    """Resample a distorted depth image onto the pinhole grid of the same K (nearest neighbour)."""
    if not camera.distorted:
        return depth
    K = camera.intrinsics
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    xd, yd = _distort((u - K.cx) / K.fx, (v - K.cy) / K.fy, camera.coefficients)
    us = np.rint(xd * K.fx + K.cx).astype(np.int64)
    vs = np.rint(yd * K.fy + K.cy).astype(np.int64)
    inside = (us >= 0) & (us < K.width) & (vs >= 0) & (vs < K.height)
    out = np.zeros_like(depth)
    out[inside] = depth[vs[inside], us[inside]]
    return out


def _raw_image(msg: Any, topic: str) -> tuple[np.ndarray, str]:
    enc = str(msg.encoding).strip()
    dt = DEPTH_ENCODINGS.get(enc.lower())
    if dt is None:
        raise BagError(
            f"{topic}: encoding {enc!r} is not a depth image; gdil reads 16UC1 / mono16 "
            "(depth units, mm by default) and 32FC1 (m); choose the depth topic"
        )
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dtype = np.dtype(dt).newbyteorder(">" if msg.is_bigendian else "<")
    data = np.asarray(msg.data, dtype=np.uint8)
    if h <= 0 or w <= 0 or step < w * dtype.itemsize or data.size < h * step:
        raise BagError(
            f"{topic}: a {w} x {h} {enc} image with step {step} holds {data.size} bytes; "
            "the message is truncated or malformed"
        )
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    img = np.ascontiguousarray(rows).view(dtype).reshape(h, w)
    return img, ("u2" if dt == "u2" else "f4")


def _png(data: bytes, topic: str) -> np.ndarray:
    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.format != "PNG":
                raise BagError(f"{topic}: compressed depth must be PNG, got {im.format}")
            arr = np.asarray(im)
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - PIL raises many types on corrupt data
        raise BagError(f"{topic}: the compressed depth image cannot be decoded ({exc})") from None
    if arr.ndim != 2:
        raise BagError(f"{topic}: the compressed depth PNG has {arr.ndim} channels, expected 1")
    return arr


def _compressed(msg: Any, topic: str) -> tuple[np.ndarray, str]:
    fmt = str(msg.format).lower()
    data = bytes(np.asarray(msg.data, dtype=np.uint8))
    if "compresseddepth" in fmt:
        if "rvl" in fmt:
            raise BagError(f"{topic}: compressedDepth rvl is not supported; record png")
        # compressed_depth_image_transport: a 12-byte ConfigHeader (format enum,
        # float depthQuantA, float depthQuantB), then the PNG.
        if len(data) < 12:
            raise BagError(f"{topic}: a compressedDepth message of {len(data)} bytes is truncated")
        qa, qb = np.frombuffer(data[4:12], dtype="<f4")
        arr = _png(data[12:], topic)
        if fmt.startswith("32fc1"):
            inv = arr.astype(np.float64)
            with np.errstate(divide="ignore"):
                z = np.where(inv > 0, qa / (inv - qb), np.nan)
            return z.astype(np.float32), "f4"
        return arr.astype(np.uint16), "u2"
    if "png" in fmt and not fmt.startswith(("8uc", "mono8", "rgb", "bgr")):
        arr = _png(data, topic)
        if arr.dtype not in (np.uint16, np.int32):
            raise BagError(f"{topic}: a {arr.dtype} PNG is not a 16-bit depth image")
        return arr.astype(np.uint16), "u2"
    raise BagError(
        f"{topic}: CompressedImage format {msg.format!r} is not a lossless depth image; "
        "record depth raw, or with compressed_depth_image_transport (png)"
    )


def depth_image(
    msg: Any,
    topic: str = "depth",
    *,
    depth_scale: float = 0.001,
    camera: CameraModel | None = None,
) -> np.ndarray:
    """Depth in metres (H, W) float32 from an Image or CompressedImage message; 0 = missing.

    ``depth_scale`` converts integer depth units to metres (16UC1 / mono16).
    ``camera`` (the CameraInfo's model) checks the size and undistorts.

    Raises:
        BagError: an encoding gdil does not read, a truncated message, a size
            that differs from the CameraInfo's.
    """
    if hasattr(msg, "encoding"):
        img, kind = _raw_image(msg, topic)
    else:
        img, kind = _compressed(msg, topic)
    if kind == "u2":
        depth = img.astype(np.float32) * np.float32(depth_scale)
    else:
        depth = img.astype(np.float32)
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    if camera is not None:
        K = camera.intrinsics
        if depth.shape != (K.height, K.width):
            raise BagError(
                f"{topic}: the depth image is {depth.shape[1]} x {depth.shape[0]} but its "
                f"CameraInfo says {K.width} x {K.height}; give the depth stream's camera_info topic"
            )
        depth = undistort_depth(depth, camera)
    return depth
