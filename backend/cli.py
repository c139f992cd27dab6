"""`python -m backend`: migrate, serve,
user add|list|disable|enable|sign-out|set-password|set-role|set-subject,
rig add|list|rotate|revoke|assign [--remove], backup, restore,
recordings prune, audit verify|head, openapi, metric-catalogue,
assessment-catalogue."""

from __future__ import annotations

import argparse
import getpass
import json
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import ValidationError

from backend.settings import Settings
from contracts.tickets import ROLES

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from backend.db.models import Rig, User

__all__ = ["main"]

EXIT_USAGE = 2
EXIT_FAILED = 1


def _settings() -> Settings:

    try:
        return Settings()
    except ValidationError as exc:
        for err in exc.errors():
            field = ".".join(str(p) for p in err["loc"])
            # A rule across fields (e.g. DUET_SECRET_KEY in production) names its own.
            where = f"DUET_{field.upper()}: " if field else ""
            print(f"configuration error: {where}{err['msg']}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None


def cmd_migrate(_args: argparse.Namespace) -> int:
    from backend.db.migrate import upgrade
    from backend.recordings.store import open_recording_store

    settings = _settings()
    upgrade(settings.database_url, recording_store=open_recording_store(settings))
    print(f"database at head: {_redact(settings.database_url)}")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from backend.access_log import uvicorn_log_config
    from backend.app import create_app
    from backend.db.migrate import upgrade
    from backend.recordings.store import open_recording_store

    settings = _settings()
    upgrade(settings.database_url, recording_store=open_recording_store(settings))
    host = args.host or settings.host
    port = args.port or settings.port
    app = create_app(settings)
    print(
        f"Duet backend: http://{host}:{port}/  (database {_redact(settings.database_url)})",
        flush=True,
    )
    # The access log without a line per successful rig heartbeat (backend.access_log).
    # proxy_headers=False always: uvicorn would otherwise believe X-Forwarded-For from
    # its forwarded_allow_ips (127.0.0.1 by default). The backend reads that header
    # itself, only from DUET_TRUSTED_PROXIES (backend.auth.throttle.client_address).
    uvicorn.run(
        app,
        host=host,
        port=port,
        log_level=args.log_level,
        proxy_headers=False,
        server_header=False,
        log_config=uvicorn_log_config(),
    )
    return 0


def cmd_user_add(args: argparse.Namespace) -> int:
    from backend.db.session import create_db_engine, make_session_factory
    from backend.errors import ApiError
    from backend.schemas.users import UserCreate
    from backend.services.users import create_user

    settings = _settings()
    password = os.environ.get("DUET_NEW_USER_PASSWORD") or (
        getpass.getpass(f"Password for {args.email}: ")
        if sys.stdin.isatty()
        else sys.stdin.readline().strip()
    )
    try:
        body = UserCreate(
            email=args.email,
            password=password,
            role=args.role,
            full_name=args.name,
            subject_code=args.subject,
        )
    except ValidationError as exc:
        err = exc.errors()[0]
        print(f"error: {'.'.join(map(str, err['loc']))}: {err['msg']}", file=sys.stderr)
        return EXIT_USAGE
    engine = create_db_engine(settings.database_url)
    factory = make_session_factory(engine)
    try:
        with factory() as session, session.begin():
            user = create_user(
                session,
                email=str(body.email),
                password=body.password,
                role=body.role,
                full_name=body.full_name,
                subject_code=body.subject_code,
            )
            linked = f", linked to subject {user.subject.code}" if user.subject else ""
            print(f"created {user.role} {user.email} (id {user.id}{linked})")
    except ApiError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        engine.dispose()
    return 0


def _user_session(args: argparse.Namespace, action: Callable[[Session], str]) -> int:
    """Run one user action in a transaction; print its line, or a one-line error."""
    from backend.db.session import create_db_engine, make_session_factory
    from backend.errors import ApiError

    settings = _settings()
    engine = create_db_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            line = action(session)
    except ApiError as exc:
        detail = "; ".join(f"{k}: {v}" for k, v in exc.fields.items())
        print(f"error: {exc.message}" + (f" ({detail})" if detail else ""), file=sys.stderr)
        return EXIT_FAILED if exc.status == 409 else EXIT_USAGE
    finally:
        engine.dispose()
    print(line)
    return 0


def _user_by_email(session: Session, email: str) -> User:
    from backend.db.repositories.users import UserRepository
    from backend.errors import NotFound

    user = UserRepository(session).by_email(email)
    if user is None:
        raise NotFound(f"no user with email {email}")
    return user


def cmd_user_list(args: argparse.Namespace) -> int:
    from backend.services.users import list_users

    def action(session: Session) -> str:
        lines = [f"{'ID':>4}  {'EMAIL':<32} {'ROLE':<9} {'ACTIVE':<6} LAST LOGIN (UTC)"]
        for row in list_users(session):
            u = row.user
            last = row.last_login_at.strftime("%Y-%m-%d %H:%M") if row.last_login_at else "never"
            subject = f"  subject {u.subject.code}" if u.subject else ""
            lines.append(
                f"{u.id:>4}  {u.email:<32} {u.role:<9} {'yes' if u.is_active else 'no':<6} {last}"
                + subject
            )
        return "\n".join(lines)

    return _user_session(args, action)


def cmd_user_active(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.services.users import update_user

    active = args.user_cmd == "enable"

    def action(session: Session) -> str:
        user = _user_by_email(session, args.email)
        update_user(session, user, is_active=active, actor_id=None, now=utcnow())
        return f"{'enabled' if active else 'disabled'} {user.email}" + (
            "" if active else " (its sessions are revoked)"
        )

    return _user_session(args, action)


def cmd_user_sign_out(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.services.users import sign_out_everywhere

    def action(session: Session) -> str:
        user = _user_by_email(session, args.email)
        ended = sign_out_everywhere(session, user, actor_id=None, now=utcnow())
        return f"signed {user.email} out everywhere ({ended} session(s) ended)"

    return _user_session(args, action)


def cmd_user_set_role(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.services.users import update_user

    def action(session: Session) -> str:
        user = _user_by_email(session, args.email)
        update_user(session, user, role=args.role, actor_id=None, now=utcnow())
        return f"{user.email} is now {user.role}"

    return _user_session(args, action)


def cmd_user_set_subject(args: argparse.Namespace) -> int:
    from backend.services.users import set_subject

    if (args.code is None) == (not args.none):
        print("error: give a subject code, or --none to unlink", file=sys.stderr)
        return EXIT_USAGE

    def action(session: Session) -> str:
        user = _user_by_email(session, args.email)
        set_subject(session, user, None if args.none else args.code, actor_id=None)
        if user.subject is None:
            return f"{user.email} is not linked to a subject record"
        return f"{user.email} is linked to subject {user.subject.code}"

    return _user_session(args, action)


def cmd_user_set_password(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.services.users import set_password

    if args.password_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
    elif sys.stdin.isatty():
        password = getpass.getpass(f"New password for {args.email}: ")
        if getpass.getpass("Repeat it: ") != password:
            print("error: the passwords do not match", file=sys.stderr)
            return EXIT_USAGE
    else:
        print("error: no terminal to prompt on; pass --password-stdin", file=sys.stderr)
        return EXIT_USAGE

    def action(session: Session) -> str:
        user = _user_by_email(session, args.email)
        set_password(session, user, password, actor_id=None, now=utcnow())
        return f"password set for {user.email} (its sessions are revoked)"

    return _user_session(args, action)


def cmd_rig_add(args: argparse.Namespace) -> int:
    from backend.db.session import create_db_engine, make_session_factory
    from backend.errors import Conflict
    from backend.schemas.sessions import RigCreate
    from backend.services.rigs import register_rig

    settings = _settings()
    try:
        body = RigCreate(name=args.name)
    except ValidationError as exc:
        print(f"error: name: {exc.errors()[0]['msg']}", file=sys.stderr)
        return EXIT_USAGE
    engine = create_db_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            rig, token = register_rig(session, settings.secret_key, body.name, actor_id=None)
            rig_id = rig.id
    except Conflict as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        engine.dispose()
    print(f"registered rig {body.name} (id {rig_id})")
    print(f"DUET_RIG_TOKEN={token}")
    print("(the token is shown once; it is stored only as a digest)", file=sys.stderr)
    return 0


def _rig_session(args: argparse.Namespace, action: Callable[[Session, Settings], str]) -> int:
    """Run ``action`` on the rig named ``args.name`` in one transaction; print its line."""
    from backend.db.session import create_db_engine, make_session_factory
    from backend.errors import ApiError

    settings = _settings()
    engine = create_db_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            line = action(session, settings)
    except ApiError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        engine.dispose()
    print(line)
    return 0


def _rig_by_name(session: Session, name: str) -> Rig:
    from backend.db.repositories.sessions import RigRepository
    from backend.errors import NotFound

    rig = RigRepository(session).by_name(name)
    if rig is None or rig.retired_at is not None:
        raise NotFound(f"no rig named {name} (see `python -m backend rig list`)")
    return rig


def _when(value: object) -> str:
    from datetime import datetime

    return value.isoformat(timespec="seconds") if isinstance(value, datetime) else "never"


def cmd_rig_list(_args: argparse.Namespace) -> int:
    from backend.services.rigs import tokens_out

    def action(session: Session, _settings: Settings) -> str:
        lines = [
            f"{t.rig_id}\t{t.rig_name}"
            f"\t{'active' if t.active else 'revoked ' + _when(t.revoked_at)}"
            f"\tissued {_when(t.issued_at)}\tlast used {_when(t.last_used_at)}"
            f"\t{t.assigned_subjects} subject(s) assigned"
            for t in tokens_out(session)
        ]
        return "\n".join(lines) if lines else "no rigs registered"

    return _rig_session(_args, action)


def cmd_rig_rotate(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.services.rigs import rotate_token

    def action(session: Session, settings: Settings) -> str:
        rig = _rig_by_name(session, args.name)
        token = rotate_token(session, settings.secret_key, rig, actor_id=None, now=utcnow())
        print("(the token is shown once; the old one no longer works)", file=sys.stderr)
        return f"new token for rig {rig.name} (id {rig.id})\nDUET_RIG_TOKEN={token}"

    return _rig_session(args, action)


def cmd_rig_revoke(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.services.rigs import revoke_token

    def action(session: Session, _settings: Settings) -> str:
        rig = _rig_by_name(session, args.name)
        revoke_token(session, rig, actor_id=None, now=utcnow())
        return f"token of rig {rig.name} revoked (rotate to issue a new one)"

    return _rig_session(args, action)


def cmd_rig_assign(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.db.repositories.subjects import SubjectRepository
    from backend.errors import NotFound
    from backend.services.rigs import assign_subject, unassign_subject

    def action(session: Session, _settings: Settings) -> str:
        rig = _rig_by_name(session, args.name)
        subject = SubjectRepository(session).by_code(args.code)
        if subject is None:
            raise NotFound(f"no subject with code {args.code}")
        if args.remove:
            unassign_subject(session, rig, subject.id, actor_id=None)
            return f"subject {subject.code} no longer assigned to rig {rig.name}"
        _, created = assign_subject(session, rig, subject.id, actor_id=None, now=utcnow())
        return (
            f"subject {subject.code} {'assigned' if created else 'already assigned'} to rig "
            f"{rig.name}"
        )

    return _rig_session(args, action)


def cmd_demo_seed(args: argparse.Namespace) -> int:
    """Idempotent: a simulated rig (token written to a 0600 file) and a demo subject."""
    from backend.db.base import utcnow
    from backend.db.models import Subject
    from backend.db.repositories.sessions import RigRepository
    from backend.db.repositories.subjects import SubjectRepository
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import assign_subject, register_rig

    settings = _settings()
    token_file = Path(args.token_file)
    engine = create_db_engine(settings.database_url)
    created = False
    try:
        with make_session_factory(engine)() as session, session.begin():
            rig = RigRepository(session).by_name(args.rig)
            if rig is None or not token_file.exists():
                if rig is not None:  # token lost: retire the old registration, make a new one
                    rig.name = f"{rig.name}-retired-{rig.id}"
                    rig.retired_at = utcnow()
                    session.flush()
                _, token = register_rig(session, settings.secret_key, args.rig, actor_id=None)
                token_file.parent.mkdir(parents=True, exist_ok=True)
                token_file.write_text(token + "\n")
                token_file.chmod(0o600)
            subject = SubjectRepository(session).by_code(args.subject)
            if subject is None:
                subject = Subject(
                    code=args.subject,
                    year_of_birth=1958,
                    sex="undisclosed",
                    height_cm=172,
                    weight_kg=74,
                    dominant_hand="right",
                    impaired_side="left",
                    diagnosis="demo record (simulated subject)",
                    group_label="demo",
                    rom_left_min_deg=-10,
                    rom_left_max_deg=110,
                    rom_right_min_deg=-10,
                    rom_right_max_deg=120,
                )
                session.add(subject)
                session.flush()
                created = True
            # `make run` seeds its demo sessions as the rig (batch runs): assigned to it.
            demo_rig = RigRepository(session).by_name(args.rig)
            if demo_rig is not None and subject.archived_at is None:
                assign_subject(session, demo_rig, subject.id, actor_id=None, now=utcnow())
    finally:
        engine.dispose()
    print("new" if created else "existing")
    return 0


def cmd_backup(args: argparse.Namespace) -> int:
    from backend.db.base import utcnow
    from backend.recordings.store import open_recording_store
    from backend.services.backups import BackupError, backup

    settings = _settings()
    try:
        summary = backup(
            settings.database_url, open_recording_store(settings), Path(args.dest), now=utcnow
        )
    except BackupError as exc:
        print(f"backup failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    print(f"backup written to {summary.path}: {summary.line()}")
    return 0


def cmd_restore(args: argparse.Namespace) -> int:
    from backend.recordings.store import open_recording_store
    from backend.services.backups import BackupError, restore

    settings = _settings()
    try:
        summary = restore(
            Path(args.src), settings.database_url, open_recording_store(settings), force=args.force
        )
    except BackupError as exc:
        print(f"restore failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    print(
        f"restored {summary.path} into {_redact(settings.database_url)} "
        f"and {settings.recordings_dir}: {summary.line()}"
    )
    return 0


def cmd_recordings_prune(args: argparse.Namespace) -> int:
    from datetime import timedelta

    from backend.db.base import utcnow
    from backend.db.session import create_db_engine, make_session_factory
    from backend.recordings.store import open_recording_store, prune_unreferenced

    settings = _settings()
    engine = create_db_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as session:
            pruned = prune_unreferenced(
                session,
                open_recording_store(settings),
                now=utcnow(),
                min_age=timedelta(hours=args.min_age_h),
            )
    finally:
        engine.dispose()
    print(f"deleted {len(pruned)} unreferenced recordings from {settings.recordings_dir}")
    return 0


def cmd_audit_verify(args: argparse.Namespace) -> int:
    """Walk the whole audit chain; name the first broken row (exit 1) or print the head."""
    from backend.db.session import create_db_engine, make_session_factory, read_only_session
    from backend.services.audit import verify_chain
    from backend.services.audit_chain import parse_anchor

    try:
        anchors = [parse_anchor(a) for a in args.anchor or []]
    except ValueError as exc:
        print(f"error: --anchor: {exc}", file=sys.stderr)
        return EXIT_USAGE
    settings = _settings()
    engine = create_db_engine(settings.database_url)
    try:
        with read_only_session(make_session_factory(engine)) as session:
            result = verify_chain(session, anchors)
    finally:
        engine.dispose()
    if result.broken is not None:
        print(
            f"audit chain BROKEN at {result.broken.line()} ({result.rows} rows read)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    head = "empty" if result.head is None else f"head {result.head.id}:{result.head.hash}"
    anchored = f", {len(anchors)} anchor(s) matched" if anchors else ""
    print(f"audit chain intact: {result.rows} rows, {head}{anchored}")
    return 0


def cmd_audit_head(_args: argparse.Namespace) -> int:
    """Print the chain head as ID:HASH (keep it elsewhere; pass it to verify --anchor)."""
    from backend.db.session import create_db_engine, make_session_factory, read_only_session
    from backend.services.audit import chain_head

    settings = _settings()
    engine = create_db_engine(settings.database_url)
    try:
        with read_only_session(make_session_factory(engine)) as session:
            head = chain_head(session)
    finally:
        engine.dispose()
    print("empty" if head is None else f"{head.id}:{head.hash}")
    return 0


def cmd_openapi(_args: argparse.Namespace) -> int:
    from backend.app import create_app

    app = create_app(Settings(database_url="sqlite://"), bootstrap_admin=False)
    print(json.dumps(app.openapi(), indent=2, sort_keys=True))
    return 0


def cmd_metric_catalogue(_args: argparse.Namespace) -> int:
    from backend.services.metric_catalogue_ts import metric_catalogue_typescript

    sys.stdout.write(metric_catalogue_typescript())
    return 0


def cmd_assessment_catalogue(_args: argparse.Namespace) -> int:
    from backend.services.assessment_catalogue_ts import assessment_catalogue_typescript

    sys.stdout.write(assessment_catalogue_typescript())
    return 0


def cmd_keys_ticket_keypair(args: argparse.Namespace) -> int:
    """A websocket-ticket key pair: the backend signs with the private half, gateways
    verify with the public half (contracts/tickets.py)."""
    from backend.auth.ticket_keys import write_keypair
    from backend.auth.tickets import generate_keypair
    from contracts.tickets import one_line

    if args.out is None:
        private, public = generate_keypair()
        print("# the backend only (keep it secret):")
        print(f"DUET_TICKET_PRIVATE_KEY={one_line(private)}")
        print("# every gateway:")
        print(f"DUET_TICKET_PUBLIC_KEY={one_line(public)}")
        return 0
    try:
        private_path, public_path = write_keypair(Path(args.out), overwrite=args.force)
    except FileExistsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print("# the backend only (file mode 0600):")
    print(f"DUET_TICKET_PRIVATE_KEY_FILE={private_path.resolve()}")
    print("# every gateway:")
    print(f"DUET_TICKET_PUBLIC_KEY_FILE={public_path.resolve()}")
    return 0


def _redact(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m backend", description="Duet backend")
    sub = parser.add_subparsers(dest="command", required=True)

    sub.add_parser("migrate", help="upgrade the database to the latest schema").set_defaults(
        func=cmd_migrate
    )

    serve = sub.add_parser("serve", help="migrate, then serve the API and front end")
    serve.add_argument("--host", help="bind address (default DUET_HOST, 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default DUET_PORT, 8000)")
    serve.add_argument(
        "--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"]
    )
    serve.set_defaults(func=cmd_serve)

    user = sub.add_parser("user", help="manage users").add_subparsers(
        dest="user_cmd", required=True
    )
    add = user.add_parser("add", help="add a user (password from DUET_NEW_USER_PASSWORD or prompt)")
    add.add_argument("email")
    add.add_argument("--role", required=True, choices=ROLES)
    add.add_argument("--name", help="full name")
    add.add_argument("--subject", metavar="CODE", help="subject role: link to this subject record")
    add.set_defaults(func=cmd_user_add)
    user.add_parser("list", help="list users with role, active flag and last login").set_defaults(
        func=cmd_user_list
    )
    for name, text in (
        ("disable", "deactivate a user; their sessions end at once"),
        ("enable", "reactivate a user"),
    ):
        toggle = user.add_parser(name, help=text)
        toggle.add_argument("email")
        toggle.set_defaults(func=cmd_user_active)
    sign_out = user.add_parser(
        "sign-out", help="end every login of a user (sign out everywhere); the account stays"
    )
    sign_out.add_argument("email")
    sign_out.set_defaults(func=cmd_user_sign_out)
    set_pw = user.add_parser(
        "set-password", help="set a user's password (prompted, or one line on stdin)"
    )
    set_pw.add_argument("email")
    set_pw.add_argument(
        "--password-stdin", action="store_true", help="read the password from the first stdin line"
    )
    set_pw.set_defaults(func=cmd_user_set_password)
    set_role = user.add_parser("set-role", help="change a user's role")
    set_role.add_argument("email")
    set_role.add_argument("role", choices=ROLES)
    set_role.set_defaults(func=cmd_user_set_role)
    set_subject = user.add_parser(
        "set-subject", help="link a subject-role user to a subject record by its code"
    )
    set_subject.add_argument("email")
    set_subject.add_argument("code", nargs="?", help="the subject record's code")
    set_subject.add_argument("--none", action="store_true", help="unlink instead")
    set_subject.set_defaults(func=cmd_user_set_subject)

    rig = sub.add_parser("rig", help="manage rigs").add_subparsers(dest="rig_cmd", required=True)
    rig_add = rig.add_parser("add", help="register a rig and print its gateway token once")
    rig_add.add_argument("name")
    rig_add.set_defaults(func=cmd_rig_add)
    rig.add_parser(
        "list", help="list rigs with their token's state, issue time, last use, assignments"
    ).set_defaults(func=cmd_rig_list)
    rig_rotate = rig.add_parser(
        "rotate", help="issue a new token (printed once); the old one stops working at once"
    )
    rig_rotate.add_argument("name")
    rig_rotate.set_defaults(func=cmd_rig_rotate)
    rig_revoke = rig.add_parser("revoke", help="revoke a rig's token at once (rotate re-issues)")
    rig_revoke.add_argument("name")
    rig_revoke.set_defaults(func=cmd_rig_revoke)
    rig_assign = rig.add_parser(
        "assign", help="let a rig open sessions itself for a subject (batch runs, console starts)"
    )
    rig_assign.add_argument("name")
    rig_assign.add_argument("code", help="the subject's code")
    rig_assign.add_argument("--remove", action="store_true", help="unassign instead")
    rig_assign.set_defaults(func=cmd_rig_assign)

    demo = sub.add_parser("demo-seed", help="create the demo rig and subject for make run")
    demo.add_argument("--rig", default="sim-rig")
    demo.add_argument("--subject", default="DEMO-01")
    demo.add_argument("--token-file", default="var/sim-rig.token")
    demo.set_defaults(func=cmd_demo_seed)

    backup = sub.add_parser(
        "backup", help="write a consistent snapshot of the database and recordings to DEST"
    )
    backup.add_argument("dest", metavar="DEST", help="a new (or empty) directory")
    backup.set_defaults(func=cmd_backup)
    restore = sub.add_parser(
        "restore", help="restore a backup into this deployment's database and recording store"
    )
    restore.add_argument("src", metavar="SRC", help="a directory written by `backup`")
    restore.add_argument(
        "--force", action="store_true", help="replace a database that already holds rows"
    )
    restore.set_defaults(func=cmd_restore)

    recordings = sub.add_parser("recordings", help="the recording store").add_subparsers(
        dest="recordings_cmd", required=True
    )
    prune = recordings.add_parser(
        "prune", help="delete stored recordings no task references (rolled-back uploads)"
    )
    prune.add_argument(
        "--min-age-h",
        type=float,
        default=24.0,
        help="only objects older than this (an upload in flight stores its bytes first)",
    )
    prune.set_defaults(func=cmd_recordings_prune)

    keys = sub.add_parser("keys", help="key pairs").add_subparsers(dest="keys_cmd", required=True)
    keypair = keys.add_parser(
        "ticket-keypair",
        help="make an Ed25519 websocket-ticket key pair: printed as two env lines, or "
        "written to DIR/ticket-private.pem and DIR/ticket-public.pem with --out",
    )
    keypair.add_argument("--out", metavar="DIR", help="write PEM files here instead")
    keypair.add_argument("--force", action="store_true", help="replace existing files")
    keypair.set_defaults(func=cmd_keys_ticket_keypair)

    audit = sub.add_parser("audit", help="the audit trail").add_subparsers(
        dest="audit_cmd", required=True
    )
    verify = audit.add_parser(
        "verify", help="check the audit hash chain; exit 1 naming the first broken row"
    )
    verify.add_argument(
        "--anchor",
        action="append",
        metavar="ID:HASH",
        help="a head printed earlier by `audit head`: that row must still exist unchanged "
        "(detects rows cut off the end; repeatable)",
    )
    verify.set_defaults(func=cmd_audit_verify)
    audit.add_parser("head", help="print the chain head as ID:HASH").set_defaults(
        func=cmd_audit_head
    )

    sub.add_parser("openapi", help="print the OpenAPI schema as JSON").set_defaults(
        func=cmd_openapi
    )
    sub.add_parser(
        "metric-catalogue", help="print the metric catalogue as a TypeScript module"
    ).set_defaults(func=cmd_metric_catalogue)
    sub.add_parser(
        "assessment-catalogue",
        help="print the Fugl-Meyer and Ashworth catalogues as a TypeScript module",
    ).set_defaults(func=cmd_assessment_catalogue)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("alembic.runtime.plugins").setLevel(logging.WARNING)
    args = build_parser().parse_args(argv)
    from backend.services import audit

    # What a command changes is audited from the machine's console, not a network address
    # (the server's own requests bind their client address; its background work, none).
    token = audit.bind_context(None if args.func is cmd_serve else "cli")
    try:
        return int(args.func(args))
    finally:
        audit.reset_context(token)
