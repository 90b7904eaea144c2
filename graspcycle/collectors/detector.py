"""Object detectors behind one interface: the simulator's mask, or OpenCV on the RGB image alone.

Both give the bounding box, the paper's centre (eq. 1: C = (x1 + w/2, y1 + h/2)), the depth at
the centre and a square crop around it.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import cv2
import numpy as np

from graspcycle.collectors.camera import Frame
from graspcycle.datasets.schema import DEFAULT_CROP_SIZE


@dataclasses.dataclass
class Detection:
    bbox: np.ndarray  # (4,) x1, y1, x2, y2 in pixels, x2/y2 exclusive
    center: np.ndarray  # (2,) u, v
    depth: float  # metres at the centre
    crop: np.ndarray  # (S, S, 3) uint8
    mask: np.ndarray  # (H, W) bool, the object's pixels

    @property
    def centroid(self) -> np.ndarray:
        """The paper's I vector: (u, v, depth)."""
        return np.array([self.center[0], self.center[1], self.depth], dtype=np.float64)


class Detector(Protocol):
    def detect(self, frame: Frame) -> Detection | None: ...


@dataclasses.dataclass
class CropConfig:
    size: int = DEFAULT_CROP_SIZE
    margin: float = 0.25  # extra side, as a fraction of max(w, h)
    # The paper crops the bounding box itself. Stretched to a square, a tight crop of a long
    # object at angle t has the box's aspect |cos t| : |sin t| squashed to 1 : 1, so every
    # orientation but 0 and 90 degrees shows as the same diagonal. The square crop (side
    # max(w, h) plus a margin, centred on C) keeps the object's true angle in the image.
    tight: bool = False


def make_crop(rgb: np.ndarray, bbox: np.ndarray, config: CropConfig) -> np.ndarray:
    x1, y1, x2, y2 = (float(b) for b in bbox)
    if config.tight:
        patch = rgb[int(y1):int(y2), int(x1):int(x2)]
    else:
        side = max(x2 - x1, y2 - y1) * (1 + config.margin)
        cu, cv = (x1 + x2) / 2, (y1 + y2) / 2
        left, top = int(round(cu - side / 2)), int(round(cv - side / 2))
        n = max(int(round(side)), 1)
        pad = n  # pad by a full side so any window near a border stays inside
        padded = cv2.copyMakeBorder(rgb, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        patch = padded[top + pad:top + pad + n, left + pad:left + pad + n]
    interpolation = cv2.INTER_AREA if patch.shape[0] > config.size else cv2.INTER_LINEAR
    return cv2.resize(patch, (config.size, config.size), interpolation=interpolation)


def _detection_from_mask(frame: Frame, mask: np.ndarray, crop: CropConfig) -> Detection | None:
    if mask.sum() < 4:
        return None
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    bbox = np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.float64)
    w, h = bbox[2] - bbox[0], bbox[3] - bbox[1]
    center = np.array([bbox[0] + w / 2, bbox[1] + h / 2])
    u = min(int(center[0]), frame.depth.shape[1] - 1)
    v = min(int(center[1]), frame.depth.shape[0] - 1)
    return Detection(bbox=bbox, center=center, depth=float(frame.depth[v, u]),
                     crop=make_crop(frame.rgb, bbox, crop), mask=mask)


class SegmentationDetector:
    """Ground-truth detector: the simulator's segmentation mask of the object's body."""

    def __init__(self, object_body: callable, crop: CropConfig | None = None):
        self.object_body = object_body  # returns the current object's body id
        self.crop = crop or CropConfig()

    def detect(self, frame: Frame) -> Detection | None:
        mask = (frame.segmentation & ((1 << 24) - 1)) == self.object_body()
        return _detection_from_mask(frame, mask, self.crop)


class ContourDetector:
    """OpenCV on the RGB image alone, as it would run on a real camera.

    Pixels inside the workspace whose colour is far from the workspace's own colour (its median,
    so no reference image is needed) are foreground; the largest contour is the object.
    """

    def __init__(self, workspace_mask: np.ndarray, crop: CropConfig | None = None,
                 threshold: float = 60.0, min_area: int = 12):
        self.workspace_mask = workspace_mask.astype(bool)
        self.crop = crop or CropConfig()
        self.threshold = threshold
        self.min_area = min_area

    def detect(self, frame: Frame) -> Detection | None:
        rgb = frame.rgb.astype(np.int16)
        background = np.median(rgb[self.workspace_mask], axis=0)
        distance = np.abs(rgb - background).sum(axis=2)
        foreground = ((distance > self.threshold) & self.workspace_mask).astype(np.uint8)
        contours, _ = cv2.findContours(foreground, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        largest = max(contours, key=cv2.contourArea)
        if cv2.contourArea(largest) < self.min_area:
            return None
        mask = np.zeros_like(foreground)
        cv2.drawContours(mask, [largest], -1, 1, thickness=cv2.FILLED)
        return _detection_from_mask(frame, mask.astype(bool), self.crop)


def workspace_mask(camera, corners_xy: np.ndarray, inset: float = 0.01) -> np.ndarray:
    """Pixels of the image inside the workspace rectangle (projected table corners)."""
    center = corners_xy.mean(axis=0)
    shrunk = center + (corners_xy - center) * (1 - inset)
    pixels = camera.world_to_pixel(np.c_[shrunk, np.zeros(len(shrunk))])[:, :2]
    mask = np.zeros((camera.config.height, camera.config.width), dtype=np.uint8)
    cv2.fillConvexPoly(mask, np.round(pixels).astype(np.int32), 1)
    return mask.astype(bool)
