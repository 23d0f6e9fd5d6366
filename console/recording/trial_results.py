"""Buoy-trial results that last across runs: one JSON file in a sessions folder.

Each finished trial is a record (operator, input, robot, settings preset, times, outcome,
and later the study's five-question questionnaire). The file is rewritten whole through a
temporary file and an atomic rename, so a crash mid-write leaves the previous version; a
file that cannot be read is moved aside (never overwritten) and the store starts afresh.
CSV export and the per-input comparison (the study's analysis, section 3.4) read the same
records.
"""

from __future__ import annotations

import csv
import io
import json
import os
import statistics
import time
import uuid
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from console.pipeline.trial import TrialStatus

TRIALS_FILE = "trials.json"
# The study's questionnaire (section 3.3): each rated 1 (low) to 5 (high).
QUESTIONS: dict[str, str] = {
    "intuitive": "How intuitive was it to use?",
    "easy_break": "How easy was it to take a break?",
    "tired_or_sore": "How tired or sore did it leave you?",
    "precise": "How precise was it?",
    "in_control": "How much in control did you feel?",
}


@dataclass(frozen=True)
class TrialRecord:
    id: str
    started_at: str  # ISO 8601, UTC
    operator: str
    input: str
    robot: str
    preset: str  # the settings: "defaults", a settings file's name, or "custom"
    outcome: str  # completed, failed or aborted
    left_buoy_s: float | None
    right_buoy_s: float | None
    total_s: float | None
    elapsed_s: float
    reason: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    questionnaire: dict[str, int] | None = None

    @staticmethod
    def of(status: TrialStatus, *, operator: str, input_spec: str, robot: str, preset: str,
           params: dict[str, Any]) -> TrialRecord:
        if not status.ended:
            raise ValueError("only a finished trial can be recorded")
        return TrialRecord(
            id=uuid.uuid4().hex[:12],
            started_at=time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                     time.gmtime(time.time() - status.elapsed_s)),
            operator=operator.strip() or "anonymous", input=input_spec, robot=robot,
            preset=preset, outcome=status.phase.value, left_buoy_s=_round(status.left_buoy_s),
            right_buoy_s=_round(status.right_buoy_s), total_s=_round(status.total_s),
            elapsed_s=round(status.elapsed_s, 3), reason=status.reason, params=params)


def _round(v: float | None) -> float | None:
    return None if v is None else round(v, 3)


def validate_answers(answers: dict[str, Any]) -> dict[str, int]:
    missing = sorted(set(QUESTIONS) - set(answers))
    extra = sorted(set(answers) - set(QUESTIONS))
    if missing or extra:
        raise ValueError(f"the questionnaire has {', '.join(QUESTIONS)}"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; unknown {', '.join(extra)}" if extra else ""))
    out = {}
    for name, value in answers.items():
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or value != int(value) or not 1 <= value <= 5:
            raise ValueError(f"{name}: a rating is a whole number from 1 to 5, not {value!r}")
        out[name] = int(value)
    return out


class TrialResults:
    """The trials file of one sessions folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.path = folder / TRIALS_FILE
        self.note = ""  # what happened when the file was read, for the operator
        self._records: list[TrialRecord] = self._read()

    def _read(self) -> list[TrialRecord]:
        if not self.path.exists():
            return []
        try:
            data = json.loads(self.path.read_text())
            names = {f.name for f in fields(TrialRecord)}
            return [TrialRecord(**{k: v for k, v in r.items() if k in names})
                    for r in data["trials"]]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            aside = self.path.with_name(f"{TRIALS_FILE}.unreadable-{int(time.time())}")
            self.path.rename(aside)
            self.note = f"{self.path} could not be read ({exc}); kept it as {aside.name}"
            return []

    @property
    def records(self) -> tuple[TrialRecord, ...]:
        return tuple(self._records)

    def _write(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({"trials": [asdict(r) for r in self._records]}, indent=1))
        os.replace(tmp, self.path)

    def add(self, record: TrialRecord) -> None:
        self._records.append(record)
        self._write()

    def set_questionnaire(self, trial_id: str, answers: dict[str, Any]) -> TrialRecord:
        clean = validate_answers(answers)
        for i, r in enumerate(self._records):
            if r.id == trial_id:
                self._records[i] = replace(r, questionnaire=clean)
                self._write()
                return self._records[i]
        raise ValueError(f"no trial {trial_id!r}")

    @staticmethod
    def _cell(value: Any) -> Any:
        """A cell a spreadsheet shows as text: one starting with = + - @ (a formula to
        Excel or LibreOffice) gets a leading apostrophe; numbers stay numbers."""
        if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
            return "'" + value
        return value

    def csv_text(self) -> str:
        out = io.StringIO()
        columns = ["id", "started_at", "operator", "input", "robot", "preset", "outcome",
                   "left_buoy_s", "right_buoy_s", "total_s", "elapsed_s", "reason",
                   *QUESTIONS]
        w = csv.writer(out)
        w.writerow(columns)
        for r in self._records:
            d = asdict(r)
            answers = r.questionnaire or {}
            w.writerow([("" if d[c] is None else self._cell(d[c])) for c in columns[:12]]
                       + [answers.get(q, "") for q in QUESTIONS])
        return out.getvalue()

    def export_csv(self, path: Path | None = None) -> Path:
        path = path or self.folder / "trials.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.csv_text())
        return path


@dataclass(frozen=True)
class InputSummary:
    input: str
    trials: int
    completed: int
    total_mean_s: float | None  # over completed trials
    total_sd_s: float | None
    left_mean_s: float | None
    questionnaire_means: dict[str, float]  # over the trials that have answers

    @property
    def completion_rate(self) -> float:
        return self.completed / self.trials if self.trials else 0.0


def compare_inputs(records: tuple[TrialRecord, ...] | list[TrialRecord]) -> list[InputSummary]:
    """Per input: trials, completion rate, mean and spread of the total time (completed
    trials), mean time to the left buoy, and the questionnaire means. Aborted trials are
    left out: the operator stopped them, the input did not fail."""
    out = []
    for name in sorted({r.input for r in records}):
        rs = [r for r in records if r.input == name and r.outcome != "aborted"]
        if not rs:
            continue
        done = [r for r in rs if r.outcome == "completed" and r.total_s is not None]
        totals = [r.total_s for r in done if r.total_s is not None]
        lefts = [r.left_buoy_s for r in rs if r.left_buoy_s is not None]
        answered = [r.questionnaire for r in rs if r.questionnaire]
        out.append(InputSummary(
            input=name, trials=len(rs), completed=len(done),
            total_mean_s=statistics.fmean(totals) if totals else None,
            total_sd_s=statistics.stdev(totals) if len(totals) > 1 else
            (0.0 if totals else None),
            left_mean_s=statistics.fmean(lefts) if lefts else None,
            questionnaire_means={q: statistics.fmean(a[q] for a in answered)
                                 for q in QUESTIONS} if answered else {},
        ))
    return out
