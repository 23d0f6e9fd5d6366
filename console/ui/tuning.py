"""The panel's control of each pipeline parameter, derived from ``Params``' own metadata
(``console.params.param_info``): the slider ranges, the pickers' options, the switches and
the folders, in the panel's order."""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import StrEnum

from console.params import FOLDERS, Params, param_info


@dataclass(frozen=True)
class Range:
    label: str
    low: float
    high: float
    step: float


def _controls() -> tuple[dict[str, Range], dict[str, tuple[str, tuple[str, ...]]],
                         dict[str, str]]:
    ranges: dict[str, Range] = {}
    choices: dict[str, tuple[str, tuple[str, ...]]] = {}
    switches: dict[str, str] = {}
    defaults = Params()
    for f in fields(Params):
        info, value = param_info(f.name), getattr(defaults, f.name)
        if isinstance(value, bool):
            switches[f.name] = info.label
        elif isinstance(value, StrEnum):
            choices[f.name] = (info.label, tuple(m.value for m in type(value)))
        else:
            if info.low is None or info.high is None or info.step is None:
                raise TypeError(f"parameter {f.name} has no slider range")
            ranges[f.name] = Range(info.label, info.low, info.high, info.step)
    return ranges, choices, switches


RANGES, CHOICES, SWITCHES = _controls()

# How the panel lays the parameters out: those with no folder first (what an operator
# changes first, after the preset), then one folder per stage of the pipeline, collapsed.
FIRST: tuple[str, ...] = tuple(f.name for f in fields(Params)
                               if param_info(f.name).folder is None)
GROUPS: dict[str, tuple[str, ...]] = {
    folder: tuple(f.name for f in fields(Params) if param_info(f.name).folder == folder)
    for folder in FOLDERS}


def group_of(name: str) -> str | None:
    """The folder a parameter's control is in (None: at the top of Tuning)."""
    return param_info(name).folder


def panel_order() -> tuple[str, ...]:
    """Every parameter, in the order the panel adds its control."""
    return FIRST + tuple(n for names in GROUPS.values() for n in names)


def hint(name: str) -> str:
    """The control's tooltip: what it does, its unit and what values it takes."""
    info = param_info(name)
    parts = [info.help]
    if info.unit:
        parts.append(f"Unit: {info.unit}.")
    if info.low is not None and info.high is not None:
        parts.append(f"Slider {info.low:g} to {info.high:g}.")
    return " ".join(parts)


def all_controls_cover_params() -> bool:
    names = set(Params().to_dict())
    order = panel_order()
    return names == set(RANGES) | set(CHOICES) | set(SWITCHES) == set(order) \
        and len(order) == len(set(order)) and all(param_info(n).folder in (None, *FOLDERS)
                                                  for n in names)
