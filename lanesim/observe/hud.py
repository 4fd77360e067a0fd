"""The heads-up display on frames meant for people (``render()``, ``--video``).

A small translucent panel of text lines — speed, target speed, lane, the action
taken, step and time, reward, and lane-detection figures when detection runs —
placed in the corner beside the road with the most room, so it never covers the
lanes around the ego. Observations never carry it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class HudState:
    """What the HUD shows for one decision."""

    speed_mps: float
    target_speed_mps: float
    lane_index: int  # SUMO's: 0 is the rightmost lane
    lane_count: int
    action: str  # the action taken, or "-" at reset
    step: int
    time_s: float  # since the ego entered
    reward: float
    episode_return: float
    detection: str | None = None  # lane-detection summary line, when detection runs

    def lines(self) -> list[str]:
        lines = [
            f"{self.speed_mps * 3.6:.0f} km/h set {self.target_speed_mps * 3.6:.0f}",
            f"lane {self.lane_index + 1}/{self.lane_count} from R",
            f"act {self.action}",
            f"#{self.step}  {self.time_s:.1f} s",
            f"r {self.reward:+.2f} sum {self.episode_return:+.1f}",
        ]
        if self.detection:
            lines.append(self.detection)
        return lines


def draw_hud(frame: np.ndarray, hud: HudState, road_u_px: tuple[float, float]) -> np.ndarray:
    """``frame`` (RGB) with the HUD drawn beside the road, which spans columns ``road_u_px``."""
    height, width = frame.shape[:2]
    lines = hud.lines()
    left_room, right_room = road_u_px[0] - 4, width - road_u_px[1] - 4
    room = max(left_room, right_room, width * 0.2)
    scale = max(width / 900.0, 0.32)
    widest = max(cv2.getTextSize(t, _FONT, scale, 1)[0][0] for t in lines)
    scale = max(scale * min(1.0, room / (widest + 2 * max(round(8 * scale), 3))), 0.25)
    sizes = [cv2.getTextSize(t, _FONT, scale, 1)[0] for t in lines]
    line_h = max(h for _, h in sizes) + max(round(6 * scale), 3)
    pad = max(round(8 * scale), 3)
    panel_w = max(w for w, _ in sizes) + 2 * pad
    panel_h = line_h * len(lines) + pad
    x0 = 2 if left_room >= right_room else width - panel_w - 2
    y0 = 2
    out = frame.copy()
    x1, y1 = min(x0 + panel_w, width), min(y0 + panel_h, height)
    out[y0:y1, max(x0, 0):x1] = (out[y0:y1, max(x0, 0):x1] * 0.35).astype(np.uint8)
    for k, text in enumerate(lines):
        org = (x0 + pad, y0 + pad // 2 + line_h * (k + 1) - max(round(4 * scale), 2))
        cv2.putText(out, text, org, _FONT, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out
