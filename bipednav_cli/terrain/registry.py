"""Named terrains: files found on a search path, looked up by name, with their manifest's task.

The search path is the shipped folder (the synthetic `hills`, `rolling`, `ridge` and the grids of
the paper's N17E102, N24W102, N37W112 made from its images), then every
folder of the environment variable BIPEDNAV_TERRAIN_PATH (separated by `os.pathsep`; missing
folders are skipped). A terrain's name is its file name without the terrain suffix
("N17E102.png" -> "N17E102", "N37W112.hgt.gz" -> "N37W112"). When two folders hold a file of one
name the earlier folder wins, as on a shell's PATH; two files of one name in the same folder
(h.csv and h.png) make the name ambiguous, and it is refused: give the file's path.

The shipped folder is the repository's top-level terrains/. A wheel carries it as the package
data `bipednav_cli._terrains`; a source checkout or editable install reaches it through that
package or, failing that, as <repository>/terrains beside the package.

Each folder of the search path may hold a `manifest.yaml` (see `manifest`) giving its terrains'
default start, heading, goal and description; `load_named` applies the entry for the loaded
file when the file lies in a search-path folder, whether it was asked for by name or by path.
A file elsewhere, or one its folder's manifest does not name, keeps the generic default.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from ..errors import TerrainError
from .grid import Terrain
from .loaders import load_terrain, terrain_stem, terrain_suffix
from .manifest import MANIFEST_NAME, TerrainTask, folder_manifest, with_task

ENV_VAR = "BIPEDNAV_TERRAIN_PATH"
DEFAULT_TERRAIN = "hills"
EMBEDDED_TERRAINS = ("hills", "rolling", "ridge")
_SHIPPED_PACKAGE = "bipednav_cli._terrains"


def shipped_folder() -> Path | None:
    """The folder of the terrains that ship with bipednav, or None if it cannot be found."""
    try:
        spec = importlib.util.find_spec(_SHIPPED_PACKAGE)
    except (ImportError, ValueError):
        spec = None
    for location in (spec.submodule_search_locations or []) if spec else []:
        if Path(location).is_dir():
            return Path(location).resolve()
    checkout = Path(__file__).resolve().parents[2] / "terrains"
    return checkout if checkout.is_dir() else None


def search_path() -> list[Path]:
    """The shipped folder, then each existing folder of $BIPEDNAV_TERRAIN_PATH, in order."""
    folders = []
    shipped = shipped_folder()
    if shipped is not None:
        folders.append(shipped)
    for entry in os.environ.get(ENV_VAR, "").split(os.pathsep):
        if entry and Path(entry).expanduser().is_dir():
            folders.append(Path(entry).expanduser())
    return folders


def available() -> dict[str, Path]:
    """Every named terrain on the search path, name -> file; earlier folders win.

    Hidden files (a leading ".", such as a half-written ".x.npy.partial-...") are skipped.
    """
    return {name: files[0] for name, files in _named().items()}


def ambiguous() -> dict[str, list[Path]]:
    """Names whose winning folder holds more than one terrain file of that name: name -> the
    files, in sorted order."""
    return {name: files for name, files in _named().items() if len(files) > 1}


def _named() -> dict[str, list[Path]]:
    """Every name on the search path -> the terrain files of that name in the first folder that
    holds one (earlier folders win), sorted."""
    found: dict[str, list[Path]] = {}
    for folder in search_path():
        for name, files in _by_name(folder).items():
            found.setdefault(name, files)
    return found


def _by_name(folder: Path) -> dict[str, list[Path]]:
    """The terrain files of `folder` (hidden ones skipped), grouped by name, each group sorted."""
    groups: dict[str, list[Path]] = {}
    try:
        entries = sorted(folder.iterdir())
    except OSError:
        return groups
    for path in entries:
        if not path.name.startswith(".") and path.is_file() and terrain_suffix(path):
            groups.setdefault(terrain_stem(path), []).append(path)
    return groups


def ambiguity_message(name: str, files: list[Path]) -> str:
    """One line: `name` names several files of one folder, so a path must say which."""
    return (f"terrain name {name!r} is ambiguous: {files[0].parent} holds "
            f"{', '.join(p.name for p in files)}; give the file's path")


def resolve(name_or_path: str | Path) -> Path:
    """The file of terrain `name_or_path`: an existing file as is, else the named terrain.

    Names match exactly, or else case-insensitively when that match is unique.
    """
    candidate = Path(name_or_path).expanduser()
    if candidate.is_file() and terrain_suffix(candidate) is not None:
        return candidate
    name = str(name_or_path)
    names = _named()
    folded = [n for n in names if n.lower() == name.lower()]
    chosen = name if name in names else folded[0] if len(folded) == 1 else None
    if chosen is not None:
        if len(names[chosen]) > 1:
            raise TerrainError(ambiguity_message(chosen, names[chosen]))
        return names[chosen][0]
    if candidate.is_file():
        return candidate  # load_terrain names the file and the suffixes it supports
    if candidate.is_dir():
        raise TerrainError(f"{name} is a folder, not a terrain file (to add its terrains by name, put it on {ENV_VAR})")
    if candidate.exists():
        raise TerrainError(f"{name} is not a regular file (a device or a pipe), not a terrain file")
    if os.sep in name or (os.altsep and os.altsep in name) or terrain_suffix(candidate):
        raise TerrainError(f"no such terrain file: {name}")
    raise TerrainError(
        f"unknown terrain {name!r}; available: {', '.join(names) or 'none'} "
        f"(set {ENV_VAR} to a folder of terrain files to add more)"
    )


def load_named(name_or_path: str | Path, **kwargs) -> Terrain:
    """`load_terrain(resolve(name_or_path), name=..., **kwargs)`, named after the registry entry,
    with the task of its folder's manifest (`manifest_entry`) when it has one: its start, goal
    and description, and with a `side_m` its map's size (the grid and extent, unless given).

    `load_named(name, rescale=True)` min-maxes an array terrain (.npy, .csv) to 0 to 0.5 m."""
    path = resolve(name_or_path)
    kwargs.setdefault("name", terrain_stem(path))
    task = manifest_entry(path)
    if task is not None and task.side_m is not None:
        kwargs.setdefault("grid", task.grid)
        kwargs.setdefault("extent_m", task.extent_m)
    terrain = load_terrain(path, **kwargs)
    if task is None:
        return terrain
    return with_task(terrain, task, path.parent / MANIFEST_NAME)


def manifest_entry(path: Path) -> TerrainTask | None:
    """The `TerrainTask` of terrain file `path` in the manifest of its folder, if that folder is on
    the search path and its manifest names the file's stem; else None."""
    folder = Path(path).resolve().parent
    if folder not in {f.resolve() for f in search_path()}:
        return None
    return folder_manifest(folder).get(terrain_stem(Path(path)))
