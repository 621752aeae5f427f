"""Draw what the detector found on a copy of the image."""

from __future__ import annotations

import cv2
import numpy as np

from pegbot.perception.target import Detection


def annotate(image: np.ndarray, detection: Detection) -> np.ndarray:
    """Circles in grey, the target's fitted edges in green, its centre as a red cross."""
    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for c in detection.circles:
        cv2.circle(out, (int(round(c.u)), int(round(c.v))), int(round(c.r)), (160, 160, 160), 1, cv2.LINE_AA)
    t = detection.target
    if t is None:
        cv2.putText(out, "no target", (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2, cv2.LINE_AA)
        return out
    for (cx, cy), (a, b), ang in t.ellipses:
        cv2.ellipse(out, ((cx, cy), (a, b), ang), (0, 200, 0), 1, cv2.LINE_AA)
    u, v = t.uv
    s = 8
    cv2.line(out, (int(u - s), int(v)), (int(u + s), int(v)), (0, 0, 255), 2, cv2.LINE_AA)
    cv2.line(out, (int(u), int(v - s)), (int(u), int(v + s)), (0, 0, 255), 2, cv2.LINE_AA)
    label = f"target ({u:.1f}, {v:.1f}) px, confidence {t.confidence:.2f}"
    cv2.putText(out, label, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2, cv2.LINE_AA)
    return out
