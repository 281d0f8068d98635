"""Each named terrain's task: its default start, heading and goal and a one-line description,
read from the `manifest.yaml` beside its file.

A folder on the terrain search path (the shipped terrains/, each folder of
$BIPEDNAV_TERRAIN_PATH) may hold one `manifest.yaml`; it describes the terrain files of that
folder, by name (the file name without its terrain suffix). The format, all four keys required,
angles in degrees in the file and radians in code:

    terrains:
      N17E102:
        description: one line shown by `bipednav terrains list` and `show`
        start: [-5.0, -6.0]        # x, y in metres
        heading_deg: 45            # the robot's heading at the start, counter-clockwise from +x
        goal: [6.0, 6.0]           # x, y in metres
        side_m: 100                # optional: the map is this square, centred on the origin,
                                   # at the paper's 0.4 m grid (side_m / 0.4 nodes a side);
                                   # without it, the paper's 20 m map of 50 x 50 nodes

`registry.load_named` applies the entry of the manifest in the resolved file's folder (`with_task`);
a terrain with no entry keeps `Terrain`'s generic default start and goal. A malformed manifest, or
an entry whose start or goal lies off its terrain, is a one-line `TerrainError` naming the file.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import yaml

from ..errors import TerrainError
from .grid import Terrain

MANIFEST_NAME = "manifest.yaml"
"""The file name of a folder's manifest."""
ENTRY_KEYS = ("description", "start", "heading_deg", "goal")
"""The keys every manifest entry has."""
OPTIONAL_KEYS = ("side_m",)
"""The keys an entry may add."""
GRID_SPACING_M = 0.4
"""The paper's grid spacing, near enough (20 m over 50 nodes): a `side_m` map has
round(side_m / GRID_SPACING_M) nodes a side."""


@dataclasses.dataclass(frozen=True)
class TerrainTask:
    """One manifest entry: where a run on the terrain starts and ends when it names neither."""

    start_xy: tuple[float, float]
    """(x, y) of the robot's start, metres."""
    heading_rad: float
    """The robot's heading at the start, radians counter-clockwise from +x (heading_deg pi / 180)."""
    goal_xy: tuple[float, float]
    """(x, y) of the goal, metres."""
    description: str
    """One line describing the terrain."""
    side_m: float | None = None
    """The side of the square map, centred on the origin; None: the paper's 20 m."""

    @property
    def extent_m(self) -> tuple[float, float, float, float] | None:
        """(x_min, x_max, y_min, y_max) of a `side_m` map, or None."""
        if self.side_m is None:
            return None
        half = self.side_m / 2
        return (-half, half, -half, half)

    @property
    def grid(self) -> tuple[int, int] | None:
        """(ny, nx) = round(side_m / GRID_SPACING_M) nodes a side, or None."""
        if self.side_m is None:
            return None
        n = int(round(self.side_m / GRID_SPACING_M))
        return (n, n)

    @property
    def start(self) -> tuple[float, float, float]:
        """(x m, y m, heading rad), the form of `Terrain.default_start`."""
        return (*self.start_xy, self.heading_rad)


def read_manifest(path: Path) -> dict[str, TerrainTask]:
    """Name -> `TerrainTask` of the manifest file `path` (format in the module docstring);
    heading_rad = heading_deg pi / 180. Anything malformed raises a one-line `TerrainError`
    naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TerrainError(f"{path}: cannot read terrain manifest ({_reason(exc)})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise TerrainError(f"{path}: malformed terrain manifest: not YAML ({_reason(exc)})") from None
    if not isinstance(data, dict) or set(data) != {"terrains"} or not isinstance(data["terrains"], dict):
        raise _malformed(path, "expected one top-level key 'terrains' mapping names to entries")
    return {str(name): _entry(path, str(name), entry) for name, entry in data["terrains"].items()}


def folder_manifest(folder: Path) -> dict[str, TerrainTask]:
    """`read_manifest(folder / MANIFEST_NAME)`, or {} when the folder has none."""
    path = Path(folder) / MANIFEST_NAME
    return read_manifest(path) if path.is_file() else {}


def with_task(terrain: Terrain, task: TerrainTask, manifest: Path) -> Terrain:
    """`terrain` with the default start, goal and description of `task`; a start or goal off the
    terrain's extent raises a one-line `TerrainError` naming `manifest`."""
    for label, (x, y) in (("start", task.start_xy), ("goal", task.goal_xy)):
        if not terrain.contains_at(x, y):
            raise TerrainError(
                f"{manifest}: terrain {terrain.name!r}: {label} ({x:g}, {y:g}) lies outside its "
                f"extent {terrain.extent_m}"
            )
    return dataclasses.replace(terrain, default_start=task.start, default_goal=task.goal_xy,
                               description=task.description)


def _entry(path: Path, name: str, entry: Any) -> TerrainTask:
    if not isinstance(entry, dict):
        raise _malformed(path, f"terrain {name!r}: expected a mapping with {', '.join(ENTRY_KEYS)}")
    missing = [key for key in ENTRY_KEYS if key not in entry]
    unknown = [str(key) for key in entry if key not in ENTRY_KEYS + OPTIONAL_KEYS]
    if missing or unknown:
        wrong = [f"{kind} {', '.join(keys)}" for kind, keys in (("missing", missing), ("unknown", unknown))
                 if keys]
        raise _malformed(path, f"terrain {name!r}: {'; '.join(wrong)} "
                               f"(keys: {', '.join(ENTRY_KEYS)}; optional: {', '.join(OPTIONAL_KEYS)})")
    description = entry["description"]
    if not isinstance(description, str) or not description.strip() or "\n" in description.strip():
        raise _malformed(path, f"terrain {name!r}: description must be one non-empty line")
    heading_deg = _number(path, name, "heading_deg", entry["heading_deg"])
    side_m = None
    if "side_m" in entry:
        side_m = _number(path, name, "side_m", entry["side_m"])
        if not side_m >= 2 * GRID_SPACING_M:
            raise _malformed(path, f"terrain {name!r}: side_m must be at least {2 * GRID_SPACING_M:g} m")
    return TerrainTask(
        start_xy=_point(path, name, "start", entry["start"]),
        heading_rad=math.radians(heading_deg),
        goal_xy=_point(path, name, "goal", entry["goal"]),
        description=description.strip(),
        side_m=side_m,
    )


def _point(path: Path, name: str, key: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _malformed(path, f"terrain {name!r}: {key} must be [x, y] in metres, got {value!r}")
    x, y = (_number(path, name, key, v) for v in value)
    return (x, y)


def _number(path: Path, name: str, key: str, value: Any) -> float:
    # YAML reads "yes" and "true" as booleans, which Python would take for 1
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _malformed(path, f"terrain {name!r}: {key} must hold finite numbers, got {value!r}")
    return float(value)


def _malformed(path: Path, what: str) -> TerrainError:
    return TerrainError(f"{path}: malformed terrain manifest: {what}")


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
