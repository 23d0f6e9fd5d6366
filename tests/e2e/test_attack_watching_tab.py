"""Attack: a watching tab uses controls that are disabled on its screen (issue 19, finding
6). viser delivers a disabled control's updates anyway; every handler checks that its tab
holds control (the e-stop excepted), and settings files stay in the sessions folder."""

from __future__ import annotations

import time
from pathlib import Path

from console.params import Params
from console.pipeline.states import State
from tests.consoles import eventually, running_console, signed_in, state, tab


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


def test_a_watching_tab_changes_nothing_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where a relative path would land
    with running_console(tmp_path) as app:
        holder = tab(app)
        assert signed_in(app, holder)
        watcher = tab(app)
        assert signed_in(app, watcher)
        holder_id = app.probe.holder
        keep_out = app.probe.snapshot().keep_out
        before = files_under(tmp_path)
        for name in ("../../escaped", str(tmp_path / "absolute"), "plain"):
            assert watcher.set("Settings name", name)
            assert watcher.click("Save settings")
            assert watcher.click("Load settings")
        assert watcher.set("Alpha", 0.9)
        assert watcher.set("Position only IK", True)
        assert watcher.set("Name", "<b>theirs</b>")
        for label in ("Add box", "Remove selected", "Reset to defaults", "Export CSV",
                      "Save answers", "Start trial", "Abort trial", "Start (S)", "Home",
                      "Pause / Resume (space)", "Switch", "Release control",
                      "Reset after emergency stop"):
            watcher.click(label)
        time.sleep(1.0)
        assert files_under(tmp_path) == before
        assert app.probe.snapshot().params == Params()
        assert app.probe.snapshot().keep_out == keep_out
        assert state(app) is State.WAITING and app.probe.holder == holder_id
        assert app.probe.session.robot.name == "hdt_adroit"
        assert any("Not in control" in t for t in watcher.texts())
        # The e-stop is the one control every signed-in tab has.
        assert watcher.click("EMERGENCY STOP (Esc)")
        eventually(lambda: state(app) is State.ESTOP)


def test_settings_files_stay_in_the_sessions_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with running_console(tmp_path) as app:
        holder = tab(app)
        assert signed_in(app, holder)
        folder = app.config.run.sessions / "settings"
        for name in ("../escaped", "/tmp/absolute", "a/b", ".hidden", "x" * 80, ""):
            holder.set("Settings name", name)
            holder.click("Save settings")
        time.sleep(0.5)
        assert not folder.exists() or list(folder.iterdir()) == []
        assert not (tmp_path / "escaped.json").exists()
        assert any("not a path" in t for t in holder.texts())
        holder.set("Settings name", "night-shift_2.v1")
        holder.click("Save settings")
        eventually(lambda: (folder / "night-shift_2.v1.json").is_file())
