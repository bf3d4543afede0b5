"""The worlds, scenarios (and vehicle presets) shipped inside the package.

The repository's top-level `worlds/` folder is installed as the package `drake_quad.worlds`
(pyproject.toml maps it), and is read here with `importlib.resources`, never relative to a
module's own file, so a bundled name works after `pip install .` from any directory.

Any command that takes a world or scenario file also takes a bundled name: `seed_case2` or
`seed_case2.yaml` mean the bundled file when no such file exists in the working directory.
"""

import importlib.resources
import pathlib

# The package that holds the bundled data (pyproject.toml: package-dir).
DATA_PACKAGE = "drake_quad.worlds"
# File endings of bundled worlds and scenarios.
DATA_SUFFIXES = (".yaml", ".txt", ".json")


def _data_root() -> pathlib.Path:
    # A wheel installs the package as plain files, so the Traversable is a real folder.
    return pathlib.Path(str(importlib.resources.files(DATA_PACKAGE)))


def bundled_files() -> dict[str, pathlib.Path]:
    """Returns {file name: path} of every bundled world and scenario, sorted by name."""
    root = _data_root()
    return {p.name: p for p in sorted(root.iterdir()) if p.suffix in DATA_SUFFIXES and p.is_file()}


def bundled_folder(name: str) -> pathlib.Path:
    """The bundled data subfolder `name` (e.g. "vehicles", the vehicle presets)."""
    return _data_root() / name


def bundled_path(name: str) -> pathlib.Path | None:
    """The bundled file called `name` (with or without its ending), or None."""
    files = bundled_files()
    if name in files:
        return files[name]
    matches = [files[name + suffix] for suffix in DATA_SUFFIXES if name + suffix in files]
    return matches[0] if matches else None


def resolve_input(name_or_path) -> pathlib.Path:
    """A path as given when it names an existing file, else the bundled file of that name.

    Returns the given path unchanged when neither exists, so the loader's own error (which
    names the path) reports it.
    """
    path = pathlib.Path(name_or_path)
    if path.exists():
        return path
    if path.parent == pathlib.Path("."):
        bundled = bundled_path(path.name)
        if bundled is not None:
            return bundled
    return path
