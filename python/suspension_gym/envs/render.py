"""Rendering: a side view of the car on the road as it scrolls by (pygame, the ``render`` extra).

The environments render the way Gymnasium's ``classic_control`` ones do: ``render_mode="rgb_array"``
makes :meth:`render` return the frame as ``uint8 (H, W, 3)``, ``render_mode="human"`` draws it
in a window at ``metadata["render_fps"]`` (the control rate) after every step. Nothing here is
physics: the frame is drawn from what the engine reports (the state, the damping in effect from
the observation, the road heights under and around the car from ``road_around``).

What is drawn: the road profile across the frame (the bump too, when there is one), each wheel
on it, the body (pitching; the full car shows its left side, the side of the road profile drawn,
and a rear view of its roll with the four dampers), per wheel the spring and the damper,
coloured from blue (c_min) to red (c_max) by the damping in effect and labelled with its corner
and that damping, and a header with the time, the speed and the direction of travel. Vertical
motion and road heights are drawn ``VERTICAL_EXAGGERATION`` times larger than lengths
(centimetres of motion on metres of car); roll in the rear view likewise.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .. import extras

#: Frame size (pixels).
WIDTH, HEIGHT = 640, 320
#: Pixels per metre of length.
PIXELS_PER_METRE = 70.0
#: How many times larger vertical displacements are drawn than lengths.
VERTICAL_EXAGGERATION = 3.0
#: Road samples drawn (one polyline across the frame).
ROAD_POINTS = 160
#: Drawn sizes (m): wheel radius, body height, body overhang beyond the axles, static
#: suspension length (mount to wheel centre), quarter-car body length.
WHEEL_RADIUS, BODY_HEIGHT, OVERHANG, SUSPENSION_LENGTH, QUARTER_BODY = 0.32, 0.45, 0.8, 0.75, 1.4

_BACKGROUND = (245, 245, 240)
_ROAD = (90, 90, 90)
_GROUND = (200, 195, 185)
_BODY = (60, 110, 170)
_WHEEL = (40, 40, 40)
_SPRING = (30, 30, 30)
_TEXT = (20, 20, 20)


def _pygame() -> Any:
    extras.require("rendering", "pygame")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    return pygame


def damper_colour(fraction: float) -> tuple[int, int, int]:
    """The damper's colour for damping `fraction` of its range (0 = c_min: blue, 1 = c_max: red)."""
    f = float(min(max(fraction, 0.0), 1.0))
    return (int(40 + 200 * f), int(90 - 50 * f), int(220 - 190 * f))


class SideView:
    """Draws frames of one environment from its facts (``env.unwrapped.facts``: the model, the
    state's and the observation's entries, the vehicle parameters, the dampers' range)."""

    def __init__(self, facts: Any) -> None:
        self.pygame = _pygame()
        self.model = facts.model
        params = dict(facts.params)
        observation_names = facts.observation_layout.names
        self.state_index = {name: k for k, name in enumerate(facts.state_names)}
        self.damping_index = [k for k, n in enumerate(observation_names) if n.startswith("damping")]
        # Each damper's corner from its entry's suffix ("damping_front_left": "front left").
        suffixes = [observation_names[k].removeprefix("damping") for k in self.damping_index]
        self.corner_labels = [suffix.removeprefix("_").replace("_", " ") or "damper" for suffix in suffixes]
        self.c_min, self.c_max = np.asarray(facts.c_min), np.asarray(facts.c_max)
        self.mr = facts.damper_model == "mr"
        if self.model == "quarter":
            # One wheel at x = 0.
            self.drawn = [("x2", 0.0, 0)]
            self.rear_lever = self.front_lever = 0.0
        else:
            a, b = params["cg_to_front_axle"], params["cg_to_rear_axle"]
            # (wheel state, its x from the CG along the car, its damper's index): front, rear of
            # the left (or only) side; the car drives to the right.
            wheel_states = ("x2f", "x2r") if self.model == "half" else ("x2fl", "x2rl")
            dampers = (0, 1) if self.model == "half" else (0, 2)
            self.drawn = [(wheel_states[0], a, dampers[0]), (wheel_states[1], -b, dampers[1])]
            self.rear_lever, self.front_lever = -b, a
        self.half_track = 0.5 * params.get("track_width_front", 0.0)
        self.surface = self.pygame.Surface((WIDTH, HEIGHT))
        self.font: Any = None  # pygame Fonts once the first label is drawn
        self.small_font: Any = None
        self.window: Any = None
        self.clock: Any = None

    # --- geometry ------------------------------------------------------------------------
    def _x(self, along: Any) -> Any:
        """Screen x of a point `along` metres from the CG (forward positive); also of an array."""
        return WIDTH * 0.45 + along * PIXELS_PER_METRE

    def _y(self, height: Any, base: float) -> Any:
        """Screen y of a vertical displacement `height` (m, exaggerated) above level `base` (m);
        also of an array."""
        return HEIGHT * 0.78 - (base + VERTICAL_EXAGGERATION * height) * PIXELS_PER_METRE

    def road_offsets(self) -> np.ndarray:
        """The offsets from the front wheel (m) at which the road is drawn: the frame's width."""
        left = -WIDTH * 0.45 / PIXELS_PER_METRE - self.front_lever
        return np.linspace(left - 0.1, left + WIDTH / PIXELS_PER_METRE + 0.1, ROAD_POINTS)

    # --- drawing -------------------------------------------------------------------------
    def draw(
        self,
        state: np.ndarray,
        observation: np.ndarray | None,
        road_heights: np.ndarray,
        travelled: float,
        motion: tuple[float, float] | None = None,
        caption: str = "",
    ) -> Any:
        """Draw one frame on :attr:`surface` and return it: `state` (the env's ``state``), the
        damping in effect from `observation`, the road at :meth:`road_offsets` (`road_heights`,
        from the env's ``road_around``) with the distance `travelled`, the time (s) and speed
        (m/s) of `motion` (the env's ``motion``) in the header; `caption` before them."""
        pg, surf = self.pygame, self.surface
        surf.fill(_BACKGROUND)
        s = {name: float(state[k]) for name, k in self.state_index.items()}
        offsets = self.road_offsets()
        front = self.front_lever
        # The road, and the ground below it.
        # The screen formulas over the arrays at once (a Python loop took half the frame).
        points = np.column_stack((self._x(front + offsets), self._y(np.asarray(road_heights), 0.0))).tolist()
        pg.draw.polygon(surf, _GROUND, points + [(points[-1][0], HEIGHT), (points[0][0], HEIGHT)])
        pg.draw.aalines(surf, _ROAD, False, points)
        # Distance markers every 2 m of road, so that the motion shows on a flat road too.
        for k in range(int(np.floor((travelled + offsets[0]) / 2.0)), int((travelled + offsets[-1]) / 2.0) + 1):
            x = self._x(front + 2.0 * k - travelled)
            pg.draw.line(surf, _ROAD, (x, HEIGHT * 0.78 + 10), (x, HEIGHT * 0.78 + 18), 2)
        damping = (
            np.asarray(observation, dtype=np.float64)[self.damping_index]
            if observation is not None and self.damping_index
            else np.zeros(len(self.corner_labels))
        )
        heave, pitch = s["x1"], s.get("theta", 0.0)
        roll = s.get("phi", 0.0)
        mount_base = WHEEL_RADIUS + SUSPENSION_LENGTH

        def mount(along: float) -> float:
            """The body's displacement (m) at `along` on the drawn side (eqs 4.10-4.13 signs:
            positive pitch lowers the front; positive roll raises the left side)."""
            return heave - along * pitch + self.half_track * roll

        # Body: a quadrilateral through the mount line, from overhang to overhang.
        rear_end, front_end = self.rear_lever - OVERHANG, self.front_lever + OVERHANG
        if self.model == "quarter":
            rear_end, front_end = -0.5 * QUARTER_BODY, 0.5 * QUARTER_BODY
        body = [
            (self._x(x), self._y(mount(x), mount_base + dy))
            for x, dy in ((rear_end, 0.0), (front_end, 0.0), (front_end, BODY_HEIGHT), (rear_end, BODY_HEIGHT))
        ]
        pg.draw.polygon(surf, _BODY, body)
        # Wheels, springs and dampers.
        for wheel_state, along, damper in self.drawn:
            wheel = s[wheel_state]
            cx, cy = self._x(along), self._y(wheel, WHEEL_RADIUS)
            top = self._y(mount(along), mount_base)
            spring_x = cx - 9
            zigzag = [(spring_x + (6 if i % 2 else -6) * (0 < i < 9), cy + (top - cy) * i / 9) for i in range(10)]
            pg.draw.lines(surf, _SPRING, False, zigzag, 2)
            fraction = float(damping[damper]) if damper < len(damping) else 0.0
            damper_x = cx + 9
            pg.draw.line(surf, _SPRING, (damper_x, cy), (damper_x, top), 2)
            middle = 0.5 * (cy + top)
            pg.draw.rect(surf, damper_colour(fraction), pg.Rect(damper_x - 5, middle - 12, 10, 24))
            pg.draw.circle(surf, _WHEEL, (cx, cy), WHEEL_RADIUS * PIXELS_PER_METRE)
            pg.draw.circle(surf, (150, 150, 150), (cx, cy), 0.4 * WHEEL_RADIUS * PIXELS_PER_METRE)
            self._text(self.corner_labels[damper], (damper_x + 9, middle - 14), small=True)
            self._text(self._damping_text(damping, damper), (damper_x + 9, middle + 1), small=True)
        if self.model == "full":
            self._rear_view(roll, damping)
        self._header(motion, caption)
        return surf

    def _damping_text(self, damping: np.ndarray, damper: int) -> str:
        """The damping in effect of `damper`: its coefficient (N*s/m), or for the MR damper its
        share of the range (the coefficient depends on the stroke velocity)."""
        if damper >= len(damping):
            return ""
        fraction = float(damping[damper])
        if self.mr:
            return f"{100 * fraction:.0f} % of range"
        return f"{self.c_min[damper] + fraction * (self.c_max[damper] - self.c_min[damper]):,.0f} N*s/m"

    def _rear_view(self, roll: float, damping: np.ndarray) -> None:
        """The body seen from behind, rolled (left on the left), in the top-right panel, with
        the roll angle and every damper's damping."""
        pg, surf = self.pygame, self.surface
        left, top, width, height = WIDTH - 252, 24, 244, 114
        pg.draw.rect(surf, (232, 232, 226), pg.Rect(left, top, width, height))
        pg.draw.rect(surf, _ROAD, pg.Rect(left, top, width, height), 1)
        title = f"rear view: roll {np.degrees(roll):+.2f} deg (drawn x{VERTICAL_EXAGGERATION:g})"
        self._text(title, (left + 6, top + 4), small=True)
        cx, cy, half = left + width / 2, top + 40, 70
        # The ground, and the level the body rolls about.
        pg.draw.line(surf, _ROAD, (cx - half - 10, cy + 22), (cx + half + 10, cy + 22), 1)
        pg.draw.line(surf, (170, 170, 170), (cx - half, cy), (cx + half, cy), 1)
        angle = VERTICAL_EXAGGERATION * roll
        # Positive roll raises the left side; seen from behind, the left is on the left.
        dx, dy = half * np.cos(angle), half * np.sin(angle)
        pg.draw.line(surf, _BODY, (cx - dx, cy - dy), (cx + dx, cy + dy), 10)
        self._text("left", (left + 6, cy - 5), small=True)
        self._text("right", (left + width - 32, cy - 5), small=True)
        for k, label in enumerate(self.corner_labels):
            x, y = left + 6 + (k % 2) * (width / 2), top + 72 + (k // 2) * 18
            colour = damper_colour(float(damping[k])) if k < len(damping) else _TEXT
            pg.draw.rect(surf, colour, pg.Rect(x, y, 6, 16))
            self._text(label, (x + 9, y - 1), small=True)
            self._text(self._damping_text(damping, k), (x + 9, y + 8), small=True)

    def _header(self, motion: tuple[float, float] | None, caption: str) -> None:
        """The model, the time, the speed and an arrow in the direction of travel."""
        words = [caption] if caption else []
        words.append(f"{self.model} car")
        if motion is not None:
            time_s, speed = motion
            words += [f"t = {time_s:.2f} s", f"{3.6 * speed:.0f} km/h"]
        text = "   ".join(words) + "   travelling"
        right = self._text(text, (8, 6))
        pg = self.pygame
        y = 13
        pg.draw.line(self.surface, _TEXT, (right + 6, y), (right + 34, y), 2)
        pg.draw.polygon(self.surface, _TEXT, [(right + 40, y), (right + 32, y - 5), (right + 32, y + 5)])

    def _text(self, text: str, at: tuple[float, float], small: bool = False) -> int:
        """Draw `text` with its top-left corner `at`; the x where it ends."""
        if self.font is None:
            self.pygame.font.init()
            self.font = self.pygame.font.Font(None, 20)
            self.small_font = self.pygame.font.Font(None, 16)
        rendered = (self.small_font if small else self.font).render(text, True, _TEXT)
        self.surface.blit(rendered, at)
        return int(at[0] + rendered.get_width())

    # --- output --------------------------------------------------------------------------
    def rgb_array(self) -> np.ndarray:
        """The last frame as ``uint8 (H, W, 3)``."""
        # tobytes writes the rows in order: the (H, W, 3) array without a strided transpose.
        data = self.pygame.image.tobytes(self.surface, "RGB")
        return np.frombuffer(data, dtype=np.uint8).reshape(HEIGHT, WIDTH, 3).copy()

    def show(self, fps: float) -> None:
        """Put the last frame in the window (opened on first use) and keep to `fps`."""
        pg = self.pygame
        if self.window is None:
            pg.display.init()
            pg.display.set_caption("suspension_gym")
            self.window = pg.display.set_mode((WIDTH, HEIGHT))
            self.clock = pg.time.Clock()
        pg.event.pump()
        self.window.blit(self.surface, (0, 0))
        pg.display.flip()
        self.clock.tick(fps)

    def close(self) -> None:
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None


def write_video(frames: list[np.ndarray], path: str | os.PathLike[str], fps: float) -> None:
    """Write `frames` (``uint8 (H, W, 3)`` each) as an MP4 video with moviepy (the ``render``
    extra), as gymnasium's ``RecordVideo`` does."""
    extras.require("writing videos", "moviepy")
    try:
        from moviepy import ImageSequenceClip  # moviepy >= 2
    except ImportError:
        from moviepy.video.io.ImageSequenceClip import ImageSequenceClip  # moviepy 1
    clip = ImageSequenceClip(list(frames), fps=fps)
    clip.write_videofile(str(path), logger=None)
    clip.close()
