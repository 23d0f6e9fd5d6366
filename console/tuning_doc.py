"""The tuning reference (``docs/tuning.md``), written from ``Params``' own metadata.

``python -m console.tuning_doc`` rewrites the page; a test checks the committed page is
what this writes, so the docs cannot drift from the code."""

from __future__ import annotations

from dataclasses import fields
from enum import StrEnum
from pathlib import Path
from typing import Any

from console.params import FOLDERS, MUST_EXCEED, PRESETS, Params, param_info

PAGE = Path(__file__).resolve().parent.parent / "docs" / "tuning.md"

INTRO = """# Tuning

<!-- Written by `python -m console.tuning_doc` from console/params.py; do not edit. -->

Every parameter of the control path, as the panel's Tuning section shows it: each changes
in the running loop at once (a refused value is said, and the field shows again what is in
force). Two presets: `adaptive` (the default) and `study` (the study's stages and values
exactly). On the command line, `--preset NAME`, `--params FILE.json` (the panel's Save
writes one) and `--set NAME=VALUE` (repeatable). *Slider* is the panel's range; *allowed*
is what a file or `--set` may give. Where a robot has its own speed, acceleration or jerk
limit (`robot.toml`, the URDF), the smaller one holds.
"""


def _value(v: Any) -> str:
    if isinstance(v, StrEnum):
        return f"`{v.value}`"
    if isinstance(v, bool):
        return "on" if v else "off"
    return f"{v:g}"


def _allowed(name: str, default: Any) -> str:
    if isinstance(default, StrEnum):
        return ", ".join(f"`{m.value}`" for m in type(default))
    if isinstance(default, bool):
        return "on, off"
    rule = param_info(name).rule
    if rule.low is None and rule.high is None:
        return "any (see the note)" if name in MUST_EXCEED else "any"
    return rule.text(isinstance(default, int))


def tuning_markdown() -> str:
    adaptive, study = PRESETS["adaptive"], PRESETS["study"]
    lines = [INTRO]
    for folder in (None, *FOLDERS):
        lines.append(f"## {folder or 'At the top of Tuning'}\n")
        lines.append("| parameter | panel | what it does | unit | `adaptive` | `study` "
                     "| slider | allowed |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for f in fields(Params):
            info = param_info(f.name)
            if info.folder != folder:
                continue
            default = getattr(adaptive, f.name)
            slider = (f"{info.low:g} .. {info.high:g} (step {info.step:g})"
                      if info.low is not None and info.high is not None else "")
            help_text = info.help
            if f.name in MUST_EXCEED:
                help_text += f" Must exceed `{MUST_EXCEED[f.name]}`."
            lines.append(f"| `{f.name}` | {info.label} | {help_text} | {info.unit} "
                         f"| {_value(default)} | {_value(getattr(study, f.name))} "
                         f"| {slider} | {_allowed(f.name, default)} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    PAGE.write_text(tuning_markdown())
    print(f"wrote {PAGE}")
