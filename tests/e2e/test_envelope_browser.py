"""A therapist entering a range of motion the rig cannot do is told so next to the field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import LiveServer
from tests.e2e.test_subjects_browser import sign_in

pytestmark = pytest.mark.browser


def test_a_rom_beyond_the_rig_is_refused_next_to_the_field(
    page: Any, live_server: LiveServer, tmp_path: Path
) -> None:
    sign_in(page, live_server)
    page.get_by_test_id("new-subject").click()
    page.get_by_test_id("subject-form").wait_for()
    page.get_by_test_id("field-code").fill("E2E-ROM")
    page.get_by_test_id("field-rom_left_min_deg").fill("-10")
    page.get_by_test_id("field-rom_left_max_deg").fill("170")
    page.get_by_test_id("subject-save").click()
    error = page.get_by_test_id("error-rom_left_max_deg")
    error.wait_for()
    text = error.inner_text()
    assert "170°" in text and "[-30, 150]°" in text, text
    page.screenshot(path=str(tmp_path / "rom-beyond-rig.png"), full_page=True)
    # Nothing was saved.
    body = page.request.get(live_server.url + "/api/v1/subjects?q=E2E-ROM").json()
    assert body["total"] == 0
    # Inside the rig's limits it saves.
    page.get_by_test_id("field-rom_left_max_deg").fill("140")
    page.get_by_test_id("subject-save").click()
    page.wait_for_function("() => !document.querySelector('[data-testid=error-rom_left_max_deg]')")
    body = page.request.get(live_server.url + "/api/v1/subjects?q=E2E-ROM").json()
    assert body["total"] == 1 and body["items"][0]["rom_left_max_deg"] == 140
