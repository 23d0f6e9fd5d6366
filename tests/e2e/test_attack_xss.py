"""Attack: stored script in what the console shows (issue 19, finding 7). viser renders
markdown with raw HTML, so a keep-out volume's name, or an operator name kept in
trials.json, could run script in every tab. Both are tried in real Chromium tabs: the
text must show as text, and no script may run."""

from __future__ import annotations

import json

from console.pipeline.trial import TrialPhase, TrialStatus
from console.recording.trial_results import TrialRecord, TrialResults
from console.web.escape import md
from tests.browser_tabs import VIEW, wait_for
from tests.consoles import eventually, running_console, signed_in, tab

PAYLOADS = ['<img src=x onerror="window.__pwned=1">',
            '<iframe srcdoc="<script>parent.__pwned=2</script>"></iframe>',
            '[click](javascript:window.__pwned=3)', "| a | b |\n|---|---|"]


def test_md_shows_text_as_text():
    assert md("<b>x</b>") == "&lt;b&gt;x&lt;/b&gt;"
    assert md("[a](javascript:x)") == r"\[a\]\(javascript\:x\)"
    assert "\n" not in md("one\ntwo") and md("a|b") == r"a\|b"
    assert md("x" * 600).endswith("…") and len(md("x" * 600)) == 501


def test_a_keep_out_name_and_an_operator_name_stay_text(browser, tmp_path):
    sessions = tmp_path / "sessions"
    # An operator name already in trials.json, as `trial --operator '<...>'` left it.
    results = TrialResults(sessions)
    status = TrialStatus(TrialPhase.ABORTED, 3.0, None, None, None, None, frozenset(),
                         "aborted")
    results.add(TrialRecord.of(status, operator=PAYLOADS[1], input_spec=PAYLOADS[0],
                               robot="hdt_adroit", preset="defaults", params={}))
    with running_console(tmp_path, sessions=sessions) as app:
        holder = tab(app)
        assert signed_in(app, holder)
        for k, payload in enumerate(PAYLOADS):
            holder.set("Name", payload)
            holder.set("Centre (m, base frame)", (0.5 + 0.3 * k, 0.9, -0.6))
            holder.click("Add box")
            eventually(lambda k=k: len(app.probe.snapshot().keep_out) == 2 + k)
        page = browser.new_page(viewport=VIEW)
        try:
            page.goto(app.url)
            wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1,
                     30)
            page.get_by_text("Keep-out volumes").click()
            page.get_by_text("Buoy trial").click()
            page.wait_for_timeout(1500)
            text = page.inner_text("body")
            for payload in PAYLOADS[:3]:
                assert payload in text, payload
            assert page.evaluate("window.__pwned") is None
            assert page.locator("iframe").count() == 0
            assert page.locator("img[src='x']").count() == 0
            assert page.locator("a[href^='javascript']").count() == 0
        finally:
            page.close()
        holder.close()
    kept = json.loads((sessions / "trials.json").read_text())
    assert kept["trials"][0]["operator"] == PAYLOADS[1]  # kept as given; shown escaped
