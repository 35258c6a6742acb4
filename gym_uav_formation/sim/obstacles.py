"""Fields of static vertical cylinders: the obstacle model of the paper's simulations.

A field is plain data, ``(K, 4)`` rows of ``(x, y, radius, height)`` in metres, with the
cylinder standing on the ground (z from 0 to height). It is independent of PyBullet, so the
maths modules (distance fields, sensing) can use it directly.

Defaults (the paper gives only the area and the counts; the rest is our choice):

==================  =========================  ================================================
parameter           default                    why
==================  =========================  ================================================
area                x 0..100 m, y -20..20 m    the paper's 100 m x 40 m environment
count presets       low 50, medium 75, high    the paper's Table I densities
                    100
radius_range        0.3 .. 0.8 m               tree trunks / poles; leaves gaps a 6-UAV
                                               formation must negotiate
height_range        4.0 .. 6.0 m               always taller than the 1.5-2 m flight altitude
                                               and the 5 m sensing window
min_gap             1.0 m                      free space between neighbouring surfaces
keepout             6 m around (5, 0)          the swarm's start
radius_step         0.05 m                     generated sizes lie on a grid so that PyBullet
height_step         0.5 m                      bodies are reused across resets (see World);
                                               0 draws continuous sizes
==================  =========================  ================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Union

import numpy as np

DENSITY_PRESETS: dict[str, int] = {"none": 0, "low": 50, "medium": 75, "high": 100}


@dataclass(frozen=True)
class CylinderField:
    """Immutable set of vertical cylinders, ``data`` is ``(K, 4)`` = ``(x, y, radius, height)``."""

    data: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def __post_init__(self) -> None:
        arr = np.array(self.data, dtype=np.float64).reshape(-1, 4) if np.size(self.data) else np.zeros((0, 4))
        if not np.all(np.isfinite(arr)):
            raise ValueError("obstacle rows must be finite (x, y, radius, height)")
        if np.any(arr[:, 2] <= 0) or np.any(arr[:, 3] <= 0):
            raise ValueError("obstacle radius and height must be positive")
        arr.setflags(write=False)
        object.__setattr__(self, "data", arr)

    def __len__(self) -> int:
        return self.data.shape[0]

    @property
    def xy(self) -> np.ndarray:
        return self.data[:, :2]

    @property
    def radius(self) -> np.ndarray:
        return self.data[:, 2]

    @property
    def height(self) -> np.ndarray:
        return self.data[:, 3]

    @classmethod
    def from_rows(cls, rows: Iterable[Iterable[float]]) -> "CylinderField":
        rows = [tuple(r) for r in rows]
        if any(len(r) != 4 for r in rows):
            raise ValueError("each obstacle must be (x, y, radius, height)")
        return cls(np.array(rows, dtype=np.float64).reshape(-1, 4))

    @classmethod
    def from_json(cls, path: str | Path) -> "CylinderField":
        """Read a JSON list of ``[x, y, radius, height]`` or of objects with those keys."""
        raw = json.loads(Path(path).read_text())
        if isinstance(raw, dict):
            raw = raw.get("obstacles", raw)
        rows = [[r["x"], r["y"], r["radius"], r["height"]] if isinstance(r, dict) else r for r in raw]
        return cls.from_rows(rows)

    def to_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps([dict(zip(("x", "y", "radius", "height"), map(float, r))) for r in self.data], indent=1))

    def horizontal_clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point ``(M, 2|3)`` to the nearest cylinder surface, ignoring tops.

        Negative inside a cylinder; ``inf`` for an empty field. Exact for points below the
        cylinder tops, which is where the swarm flies.
        """
        pts = np.asarray(points, dtype=np.float64)
        if len(self) == 0:
            return np.full(pts.shape[0], np.inf)
        d = np.linalg.norm(pts[:, None, :2] - self.xy[None], axis=-1) - self.radius[None]
        return d.min(axis=1)


@dataclass(frozen=True)
class FieldConfig:
    """Parameters of the random cylinder field generator (see module docstring)."""

    area: tuple[float, float, float, float] = (0.0, -20.0, 100.0, 20.0)  # xmin, ymin, xmax, ymax
    radius_range: tuple[float, float] = (0.3, 0.8)
    height_range: tuple[float, float] = (4.0, 6.0)
    min_gap: float = 1.0
    keepout_center: tuple[float, float] = (5.0, 0.0)
    keepout_radius: float = 6.0
    radius_step: float = 0.05
    height_step: float = 0.5
    max_tries: int = 200

    def validate(self) -> None:
        xmin, ymin, xmax, ymax = self.area
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"area {self.area} must have xmax > xmin and ymax > ymin")
        for name, (lo, hi) in (("radius_range", self.radius_range), ("height_range", self.height_range)):
            if not (0 < lo <= hi):
                raise ValueError(f"{name} {(lo, hi)} must satisfy 0 < low <= high")
        if self.min_gap < 0 or self.keepout_radius < 0 or self.radius_step < 0 or self.height_step < 0:
            raise ValueError("min_gap, keepout_radius, radius_step and height_step must be >= 0")


def _draw(rng: np.random.Generator, lo: float, hi: float, step: float, size: int) -> np.ndarray:
    if step <= 0 or hi - lo < step:
        return rng.uniform(lo, hi, size) if hi > lo else np.full(size, lo)
    levels = np.arange(0, np.floor((hi - lo) / step + 1e-9) + 1) * step + lo
    return rng.choice(levels, size)


def generate_field(count: int, rng: np.random.Generator, config: FieldConfig = FieldConfig()) -> CylinderField:
    """Random non-overlapping cylinders by rejection sampling (vectorized in batches).

    Raises ``ValueError`` when the requested count cannot be placed, naming the limit.
    """
    if count < 0:
        raise ValueError(f"obstacle count must be >= 0, got {count}")
    config.validate()
    xmin, ymin, xmax, ymax = config.area
    placed = np.zeros((0, 4))
    attempts = 0
    while len(placed) < count:
        attempts += 1
        if attempts > config.max_tries:
            raise ValueError(
                f"could place only {len(placed)} of {count} cylinders in area {config.area} with "
                f"min_gap={config.min_gap} and radius_range={config.radius_range}: lower the count, "
                "the radii or the gap"
            )
        batch = max(32, 2 * (count - len(placed)))
        r = _draw(rng, *config.radius_range, config.radius_step, batch)
        h = _draw(rng, *config.height_range, config.height_step, batch)
        x = rng.uniform(xmin + r, xmax - r) if xmax - xmin > 2 * config.radius_range[1] else rng.uniform(xmin, xmax, batch)
        y = rng.uniform(ymin + r, ymax - r) if ymax - ymin > 2 * config.radius_range[1] else rng.uniform(ymin, ymax, batch)
        cand = np.stack([x, y, r, h], axis=1)
        ko = np.hypot(x - config.keepout_center[0], y - config.keepout_center[1]) >= config.keepout_radius + r
        for row in cand[ko]:  # sequential acceptance keeps the result independent of batch order effects
            if len(placed) == count:
                break
            if len(placed):
                gap = np.hypot(*(placed[:, :2] - row[:2]).T) - placed[:, 2] - row[2]
                if np.any(gap < config.min_gap):
                    continue
            placed = np.vstack([placed, row])
    return CylinderField(placed)


ObstacleSpec = Union[str, int, CylinderField, np.ndarray, list, Path, None]


def resolve_obstacles(spec: ObstacleSpec, rng: np.random.Generator, config: FieldConfig = FieldConfig()) -> CylinderField:
    """Turn a user obstacle spec into a field.

    ``spec`` may be a density preset (``"none"``, ``"low"``, ``"medium"``, ``"high"``), a count,
    a :class:`CylinderField`, an ``(K, 4)`` array or list of rows, or a path to a ``.json`` file.
    Presets and counts draw a fresh random field from ``rng``; the others are fixed.
    """
    if spec is None:
        return CylinderField()
    if isinstance(spec, CylinderField):
        return spec
    if isinstance(spec, (bool, np.bool_)):
        raise TypeError("obstacles must be a preset name, a count, rows or a JSON path, not a bool")
    if isinstance(spec, (int, np.integer)):
        return generate_field(int(spec), rng, config)
    if isinstance(spec, Path) or (isinstance(spec, str) and spec.endswith(".json")):
        return CylinderField.from_json(spec)
    if isinstance(spec, str):
        if spec not in DENSITY_PRESETS:
            raise ValueError(f"unknown obstacle preset {spec!r}; choose one of {sorted(DENSITY_PRESETS)} or give a count")
        return generate_field(DENSITY_PRESETS[spec], rng, config)
    return CylinderField.from_rows(np.asarray(spec, dtype=np.float64).reshape(-1, 4) if np.size(spec) else [])


def is_random_spec(spec: ObstacleSpec) -> bool:
    """True when ``spec`` draws a new field on each reset."""
    return isinstance(spec, (int, np.integer, str)) and not (isinstance(spec, str) and spec.endswith(".json")) and not isinstance(spec, bool)
