"""Clinic journeys in real Chromium, against the stack as `make run` starts it (issue 13).

scripts/run.sh is started for real on ports of its own (backend 9640-9659,
gateway 9900-9919), with its database, outbox and run files in a temporary
directory and an admin chosen with DUET_ADMIN_EMAIL / DUET_ADMIN_PASSWORD. The
database is migrated and demo-seeded beforehand (so run.sh skips its three
fast demo runs) and holds two small cohort groups; everything else is done the
way people do it, in the browser:

* the admin creates a therapist and a subject-role login on the Users page;
  a deactivated user cannot sign in;
* the therapist creates a subject with its range of motion, starts a
  quick-demo session from the subject page, watches it on the console, pauses,
  resumes and lets it finish; meanwhile the patient signs in, lands on the
  training view, takes the limb, drives it with the arrow keys and sees a
  score; the therapist opens the report from the console, prints it to PDF
  (its text is checked) and downloads the ZIP from the page, which unzips and
  re-scores (training.cli metrics) to the stored scores;
* a cohort comparison shows a p-value.

No wall-clock assertions: every wait is for a condition, with a generous limit.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import signal
import socket
import subprocess
import urllib.request
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import ROOT, shots_dir
from tests.support.waiting import eventually

pytestmark = pytest.mark.browser

ADMIN_EMAIL, ADMIN_PASSWORD = "journey-admin@clinic.test", "journey-admin-password-1"
SHOTS = shots_dir("shots-journey")
START_DEADLINE_S = 90.0
PATIENT_SUBJECT = "JRN-LINK"  # an existing record the Users page links a login to


def _free_in(low: int, high: int) -> int:
    for port in range(low, high + 1):
        with socket.socket() as sock:
            if sock.connect_ex(("127.0.0.1", port)) != 0:
                try:
                    sock.close()
                    with socket.socket() as probe:
                        probe.bind(("127.0.0.1", port))
                    return port
                except OSError:
                    continue
    raise RuntimeError(f"no free port in {low}-{high}")


@dataclass
class RunStack:
    process: subprocess.Popen[bytes]
    port: int
    ws_port: int
    workdir: Path
    log: Path

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def database_url(self) -> str:
        return f"sqlite:///{self.workdir / 'duet.db'}"

    def output(self) -> str:
        return self.log.read_text(errors="replace")


def _seed_cohort(database_url: str) -> None:
    """Two groups of three subjects with two sessions each (robot gains 10/20/30 points,
    control 1/2/3), and the record a subject-role login will be linked to."""
    from backend.db.session import create_db_engine, make_session_factory
    from tests.backend.test_dashboards import add_attempt, add_rig, add_session, add_subject

    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as db, db.begin():
            rig = add_rig(db, "journey-history-rig")
            for group, gain in (("jrn-robot", 10.0), ("jrn-control", 1.0)):
                for i in range(3):
                    s = add_subject(db, f"JRN-{group[4:7].upper()}-{i}", group)
                    for day, score in ((1, 50.0), (2, 50.0 + gain * (i + 1))):
                        add_attempt(
                            db,
                            add_session(db, s, rig, day, [("active-assisted", "l", "b")]),
                            score=score,
                        )
            linked = add_subject(db, PATIENT_SUBJECT, "jrn-robot")
            for side in ("left", "right"):
                setattr(linked, f"rom_{side}_min_deg", -10.0)
                setattr(linked, f"rom_{side}_max_deg", 110.0)
    finally:
        engine.dispose()


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunStack]:
    workdir = tmp_path_factory.mktemp("journey")
    port, ws_port = _free_in(9640, 9659), _free_in(9900, 9919)
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUET_")}
    env.update(
        {
            "DUET_PORT": str(port),
            "DUET_GATEWAY_WS_PORT": str(ws_port),
            "DUET_DATABASE_URL": f"sqlite:///{workdir / 'duet.db'}",
            "DUET_GATEWAY_OUTBOX": str(workdir / "outbox"),
            "DUET_RECORDINGS_DIR": str(workdir / "recordings"),
            "DUET_RUN_DIR": str(workdir / "run"),
            "DUET_ADMIN_EMAIL": ADMIN_EMAIL,
            "DUET_ADMIN_PASSWORD": ADMIN_PASSWORD,
            "PYTHONUNBUFFERED": "1",
        }
    )
    py = str(ROOT / ".venv" / "bin" / "python")
    token = str(workdir / "run" / "sim-rig.token")
    for args in (["migrate"], ["demo-seed", "--token-file", token]):
        subprocess.run(
            [py, "-m", "backend", *args], cwd=ROOT, env=env, check=True, capture_output=True
        )
    _seed_cohort(env["DUET_DATABASE_URL"])
    log = workdir / "run.log"
    with log.open("wb") as out:
        process = subprocess.Popen(
            ["bash", str(ROOT / "scripts" / "run.sh")],
            cwd=ROOT,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    run = RunStack(process, port, ws_port, workdir, log)
    try:
        _wait_running(run)
        yield run
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def _wait_running(run: RunStack) -> None:
    def running() -> bool:
        if run.process.poll() is not None:
            raise AssertionError(f"run.sh exited ({run.process.returncode}):\n{run.output()}")
        return "Duet is running" in run.output()

    eventually(
        running,
        "run.sh to say it is running",
        timeout_s=START_DEADLINE_S,
        interval_s=0.2,
        detail=run.output,
    )
    with urllib.request.urlopen(run.url + "/api/v1/health", timeout=5) as r:
        assert r.status == 200


@pytest.fixture
def new_page(browser: Any) -> Iterator[Any]:
    """Pages in contexts of their own (one per person: admin, therapist, patient)."""
    contexts: list[Any] = []

    def make(width: int = 1280, height: int = 720) -> Any:
        context = browser.new_context(
            viewport={"width": width, "height": height}, accept_downloads=True
        )
        contexts.append(context)
        page = context.new_page()
        page.set_default_timeout(20_000)
        return page

    yield make
    for i, context in enumerate(contexts):
        for j, page in enumerate(context.pages):  # what each person last saw, pass or fail
            page.screenshot(path=str(SHOTS / f"last-{i}-{j}.png"), full_page=True)
        context.close()


def shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=True)


def sign_in(page: Any, stack: RunStack, email: str, password: str) -> None:
    page.goto(stack.url + "/login")
    page.get_by_label("Email").fill(email)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_function("() => !location.pathname.startsWith('/login')")


def api_create_user(page: Any, stack: RunStack, **body: Any) -> None:
    """A shortcut for the tests that are not about the Users page: the admin's own API."""
    response = page.request.post(
        stack.url + "/api/v1/users", data=body, headers={"Origin": stack.url}
    )
    assert response.status == 201, response.text()


def admin_page(new_page: Any, stack: RunStack) -> Any:
    page = new_page()
    sign_in(page, stack, ADMIN_EMAIL, ADMIN_PASSWORD)
    return page


# --- admin: users --------------------------------------------------------------------------


def create_user_on_users_page(
    page: Any, email: str, name: str, role: str, password: str, subject_code: str | None = None
) -> None:
    form = page.get_by_test_id("new-user-form")
    form.get_by_label("Email").fill(email)
    form.get_by_label("Name").fill(name)
    form.get_by_label("Role").select_option(role)
    if subject_code is not None:
        form.get_by_label("Subject code").fill(subject_code)
    form.get_by_test_id("new-type-password").check()
    form.get_by_label("Password", exact=True).fill(password)
    form.get_by_test_id("new-user-submit").click()
    page.get_by_test_id(f"user-row-{email}").wait_for()


@pytest.mark.timeout(240)
def test_admin_creates_users_who_land_where_they_belong_and_a_deactivated_one_cannot_sign_in(
    new_page: Any, stack: RunStack
) -> None:
    admin = admin_page(new_page, stack)
    # The admin's menu has Users; no URL typed.
    admin.get_by_role("link", name="Users").click()
    admin.get_by_test_id("users-table").wait_for()
    create_user_on_users_page(
        admin, "jrn-therapist@clinic.test", "Journey Therapist", "therapist", "journey-therapist-pw"
    )
    create_user_on_users_page(
        admin,
        "jrn-patient@clinic.test",
        "Journey Patient",
        "subject",
        "journey-patient-pw",
        subject_code=PATIENT_SUBJECT,
    )
    patient_row = admin.get_by_test_id("user-row-jrn-patient@clinic.test")
    assert patient_row.get_by_test_id("user-subject").inner_text() == PATIENT_SUBJECT
    assert "ubject" in patient_row.get_by_test_id("user-role").inner_text()
    shot(admin, "users-page")

    # The therapist lands on the subject list; the subject-role login on its training view,
    # with no subject list, console or "New subject" to reach.
    therapist = new_page()
    sign_in(therapist, stack, "jrn-therapist@clinic.test", "journey-therapist-pw")
    therapist.wait_for_url("**/subjects")
    therapist.get_by_test_id("subject-row").first.wait_for()
    assert therapist.get_by_role("link", name="Users").count() == 0
    patient = new_page()
    sign_in(patient, stack, "jrn-patient@clinic.test", "journey-patient-pw")
    patient.wait_for_function("() => location.pathname.startsWith('/train')")
    patient.wait_for_selector("[data-testid=connection][data-state=open]")
    assert patient.get_by_role("link", name=re.compile("Subjects|Console")).count() == 0
    assert patient.get_by_text("New subject").count() == 0
    shot(patient, "patient-landing")

    # Deactivated: the open session stops working and a new sign-in is refused.
    row = admin.get_by_test_id("user-row-jrn-therapist@clinic.test")
    row.get_by_role("button", name="Deactivate").click()
    dialog = admin.get_by_role("dialog")
    assert "jrn-therapist@clinic.test" in dialog.inner_text()
    dialog.get_by_role("button", name="Deactivate").click()
    row.get_by_test_id("user-active").get_by_text("Deactivated").wait_for()
    assert therapist.request.get(stack.url + "/api/v1/me").status == 401
    therapist.goto(stack.url + "/login")
    therapist.get_by_label("Email").fill("jrn-therapist@clinic.test")
    therapist.get_by_label("Password").fill("journey-therapist-pw")
    therapist.get_by_role("button", name="Sign in").click()
    therapist.get_by_test_id("login-error").wait_for()
    assert therapist.url.startswith(stack.url + "/login")
    shot(therapist, "deactivated-login")


# --- therapist and patient: a session from subject page to filed report -------------------


def rescored(csv_bytes: bytes, tmp_path: Path) -> dict[str, float]:
    from training import cli as training_cli

    path = tmp_path / "task.csv"
    path.write_bytes(csv_bytes)
    out = io.StringIO()
    assert training_cli.main(["metrics", str(path)], out=out) == 0
    result: dict[str, float] = json.loads(out.getvalue())
    return result


LIVE_THETA1 = "window.__duetLive.stats().theta1"


def steer(page: Any, target_deg: float, tolerance_deg: float = 1.5) -> None:
    """Drive the left handle to `target_deg` with short arrow-key presses (a long hold runs
    on past the target, and past the range of motion the rig stops), checking after each."""
    for _ in range(80):
        theta = float(page.evaluate(f"() => {LIVE_THETA1}"))
        if abs(theta - target_deg) <= tolerance_deg:
            return
        key = "ArrowUp" if theta < target_deg else "ArrowDown"
        page.keyboard.down(key)
        page.wait_for_timeout(40)  # how long the key is held, not a wait for the page
        page.keyboard.up(key)
        page.wait_for_timeout(120)
    raise AssertionError(f"the handle did not reach {target_deg}° (at {theta}°)")


def wait_session_completed(page: Any, stack: RunStack, session_id: str) -> None:
    import time

    deadline = time.monotonic() + 60
    status = None
    while time.monotonic() < deadline:
        report = page.request.get(f"{stack.url}/api/v1/sessions/{session_id}/report")
        status = report.json()["session"]["status"] if report.ok else report.status
        if status == "completed":
            return
        page.wait_for_timeout(500)
    raise AssertionError(f"session {session_id} not completed in the backend: {status}")


def protocol_status(page: Any) -> str:
    return str(page.get_by_test_id("protocol-status").inner_text())


def wait_status(page: Any, *values: str, timeout: int = 60_000) -> None:
    page.wait_for_function(
        "(vals) => vals.includes("
        "document.querySelector('[data-testid=protocol-status]')?.textContent)",
        arg=list(values),
        timeout=timeout,
    )


@pytest.mark.timeout(420)
def test_a_session_from_the_subject_page_to_a_filed_report(
    new_page: Any, stack: RunStack, tmp_path: Path
) -> None:
    admin = admin_page(new_page, stack)
    api_create_user(
        admin,
        stack,
        email="jrn-t2@clinic.test",
        password="journey-t2-password",
        role="therapist",
        full_name="Dr Journey",
    )

    # The therapist creates a subject with its range of motion.
    therapist = new_page()
    sign_in(therapist, stack, "jrn-t2@clinic.test", "journey-t2-password")
    therapist.get_by_role("link", name="New subject").click()
    form = therapist.get_by_test_id("subject-form")
    form.wait_for()
    therapist.get_by_test_id("field-code").fill("JRN-NEW")
    therapist.get_by_test_id("field-group_label").fill("jrn-robot")
    for name, value in (
        ("rom_left_min_deg", "-5"),
        ("rom_left_max_deg", "95"),
        ("rom_right_min_deg", "-5"),
        ("rom_right_max_deg", "100"),
    ):
        therapist.get_by_test_id(f"field-{name}").fill(value)
    therapist.get_by_test_id("subject-save").click()
    # Saved: the subject's page, with its range of motion.
    therapist.wait_for_url(re.compile(r".*/subjects/\d+$"))
    subject_id = int(therapist.url.rsplit("/", 1)[1])
    therapist.get_by_test_id("subject-details").wait_for()
    details = therapist.get_by_test_id("subject-details").inner_text()
    assert "95" in details and "100" in details
    shot(therapist, "subject-page")

    # The patient's login is linked to the new record (admin, over the API: the Users page
    # has its own journey above).
    api_create_user(
        admin,
        stack,
        email="jrn-p2@clinic.test",
        password="journey-p2-password",
        role="subject",
        full_name="Journey Patient Two",
        subject_code="JRN-NEW",
    )

    # Start a session → the console, with the subject chosen.
    therapist.get_by_role("link", name="Start a session").click()
    therapist.wait_for_url(f"**/console?subject={subject_id}")
    therapist.wait_for_selector("[data-testid=connection][data-state=open]")
    assert therapist.get_by_test_id("console-subject").input_value() == str(subject_id)
    therapist.get_by_test_id("console-protocol").select_option("quick-demo")
    # The simulated rig make run registered, online once its gateway's heartbeat is in.
    therapist.wait_for_function(
        "() => [...document.querySelectorAll('[data-testid=console-rig] option')]"
        ".some((o) => o.textContent.trim() === 'sim-rig (online)')",
        timeout=60_000,
    )
    therapist.get_by_role("combobox", name="Rig", exact=True).select_option(
        label="sim-rig (online)"
    )
    assert therapist.get_by_test_id("console-recording").get_attribute("data-recorded") == "true"
    therapist.get_by_test_id("console-start").click()
    wait_status(therapist, "running")
    shot(therapist, "console-running")

    # The patient signs in, lands on the training view of this session, takes the limb and
    # drives it with the arrow keys.
    patient = new_page()
    sign_in(patient, stack, "jrn-p2@clinic.test", "journey-p2-password")
    patient.wait_for_function("() => location.pathname.startsWith('/train')")
    patient.wait_for_selector("[data-testid=connection][data-state=open]")
    patient.get_by_label("I'll drive").check()
    patient.wait_for_function("() => document.querySelector('.training')?.dataset.driver === 'me'")
    live = "() => window.__duetLive && window.__duetLive.stats().theta1"
    patient.wait_for_function(live + " !== undefined")
    before = patient.evaluate(live)
    steer(patient, before + 4.0)  # up: the handle follows the keys
    shot(patient, "patient-driving")
    # Back to the start angle (0°) and still: the rig starts each task only then.
    steer(patient, 0.0)

    # The therapist pauses and resumes from the console.
    therapist.get_by_test_id("console-pause").click()
    wait_status(therapist, "paused")
    assert "paused" in protocol_status(therapist)
    therapist.get_by_test_id("console-resume").click()
    wait_status(therapist, "running")

    # The patient holds still now and sees a score after the task.
    score = patient.wait_for_selector("[data-testid=score]", timeout=120_000)
    assert 0 <= float(score.get_attribute("data-score") or "nan") <= 100
    shot(patient, "patient-score")
    # The limb back to the virtual subject, who follows the band: the remaining tasks pass
    # at their first attempt, so the session ends without a retry per task.
    patient.get_by_label("Virtual subject").check()

    # The session finishes; the console links to its report.
    wait_status(therapist, "completed", "finished", timeout=240_000)
    therapist.get_by_test_id("console-report-link").click()
    therapist.get_by_test_id("session-report").wait_for()
    session_id = therapist.url.split("/sessions/")[1].split("/")[0]
    # The gateway closes the session in the backend just after its protocol ends: wait for
    # that (polling the report's API), then show the report as filed.
    wait_session_completed(therapist, stack, session_id)
    therapist.reload()
    therapist.get_by_test_id("attempt-row").first.wait_for()
    # Every recorded attempt's printed trajectory has loaded.
    therapist.wait_for_function(
        "() => document.querySelectorAll('[data-testid=print-trajectory]').length >= 3"
    )
    shot(therapist, "report")

    # Printed to PDF: a document a clinic can file.
    from pypdf import PdfReader

    therapist.emulate_media(media="print")
    pdf = therapist.pdf(format="A4")
    therapist.emulate_media(media="screen")
    (tmp_path / "report.pdf").write_bytes(pdf)
    text = "\n".join(p.extract_text() or "" for p in PdfReader(io.BytesIO(pdf)).pages)
    for expected in (
        "Session report — JRN-NEW",
        "Therapist Dr Journey",
        "Protocol quick-demo",
        "Printed ",
        "Session started",
        "Practice 1 started",
        "Task 1 started",
        "Paused by the therapist",
        "Session completed",
    ):
        assert expected in text, (expected, text[:3000])

    # The ZIP from the page: it unzips and re-scores to the stored scores.
    with therapist.expect_download(timeout=60_000) as download_info:
        therapist.get_by_role("button", name=re.compile("ZIP")).click()
    path = tmp_path / "session.zip"
    download_info.value.save_as(path)
    archive = zipfile.ZipFile(path)
    assert archive.testzip() is None
    names = archive.namelist()
    assert "data-dictionary.md" in names and "metrics.csv" in names
    stored = {
        row["task_id"]: float(row["score"])
        for row in csv.DictReader(io.StringIO(archive.read("metrics.csv").decode()))
        if row.get("score")
    }
    task_csvs = [n for n in names if "/tasks/" in n or n.startswith("tasks/")]
    task_csvs = [n for n in task_csvs if n.endswith(".csv")]
    assert task_csvs, names
    checked = 0
    for name in task_csvs:
        task_id = next((t for t in stored if t[:8] in name.rsplit("/", 1)[-1]), None)
        if task_id is None:
            continue
        assert rescored(archive.read(name), tmp_path)["score"] == pytest.approx(
            stored[task_id], abs=1e-6
        ), name
        checked += 1
    assert checked >= 2, (names, list(stored))
    reports = therapist.request.get(f"{stack.url}/api/v1/sessions/{session_id}/report")
    assert reports.status == 200


# --- cohort ----------------------------------------------------------------------------------


@pytest.mark.timeout(180)
def test_a_cohort_comparison_shows_a_p_value(new_page: Any, stack: RunStack) -> None:
    admin = admin_page(new_page, stack)
    api_create_user(
        admin, stack, email="jrn-t3@clinic.test", password="journey-t3-password", role="therapist"
    )
    page = new_page()
    sign_in(page, stack, "jrn-t3@clinic.test", "journey-t3-password")
    page.get_by_role("link", name=re.compile("Cohort")).click()
    page.get_by_test_id("cohort-form").wait_for()
    page.get_by_test_id("group-a-label").select_option("jrn-robot")
    page.get_by_test_id("group-b-label").select_option("jrn-control")
    page.get_by_test_id("cohort-compare").click()
    p_value = page.get_by_test_id("ranksum-p")
    p_value.wait_for()
    assert 0 < float(p_value.inner_text()) <= 1
    shot(page, "cohort")
