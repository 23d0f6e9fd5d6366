"""Where robot descriptions live: this repository's ``robot_description/`` and the
example-robot-data wheel (data only, under ``cmeel.prefix/share`` in site-packages)."""

from __future__ import annotations

import site
import sys
from functools import cache
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
ROBOT_DESCRIPTION_DIR = REPO_ROOT / "robot_description"
ERD_PREFIX = "erd:"
ERD_PACKAGE = "package://example-robot-data/"


@cache
def example_robot_data_dir() -> Path:
    """The share folder of example-robot-data (holding ``robots/``)."""
    candidates = [*site.getsitepackages(), site.getusersitepackages(), *sys.path]
    for base in candidates:
        p = Path(base) / "cmeel.prefix" / "share" / "example-robot-data"
        if (p / "robots").is_dir():
            return p
    raise FileNotFoundError(
        "example-robot-data not found in site-packages (pip install example-robot-data)"
    )


def resolve_urdf(ref: str, relative_to: Path) -> Path:
    """``erd:panda_description/urdf/panda.urdf`` or a path relative to the settings file."""
    if ref.startswith(ERD_PREFIX):
        return example_robot_data_dir() / "robots" / ref[len(ERD_PREFIX):]
    p = Path(ref)
    return p if p.is_absolute() else (relative_to / p)


def resolve_package_uri(uri: str) -> Path | None:
    """Map a ``package://example-robot-data/...`` mesh URI to a file, if it is one of those."""
    if uri.startswith(ERD_PACKAGE):
        return example_robot_data_dir() / uri[len(ERD_PACKAGE):]
    return None
