from __future__ import annotations

from fastapi import APIRouter, status

from backend.api.deps import AdminUser, ClockDep, SessionDep
from backend.api.params import IdPath
from backend.schemas.common import ErrorBody
from backend.schemas.users import (
    PasswordReset,
    SignOutResult,
    UserCreate,
    UserOut,
    UserUpdate,
)
from backend.services import users as user_service

router = APIRouter(tags=["users"])

_ADMIN_ERRORS: dict[int | str, dict[str, object]] = {
    401: {"model": ErrorBody},
    403: {"model": ErrorBody},
    404: {"model": ErrorBody},
}


def _out(row: user_service.UserRow) -> UserOut:
    return UserOut.model_validate(row.user).model_copy(update={"last_login_at": row.last_login_at})


# 422 names the field (e.g. an unknown subject_code); 409 a conflict (email taken,
# subject record already linked to another login, last active admin).
_WRITE_ERRORS: dict[int | str, dict[str, object]] = {
    409: {"model": ErrorBody},
    422: {"model": ErrorBody},
}


@router.get("/users", response_model=list[UserOut])
def list_users(session: SessionDep, _admin: AdminUser) -> list[UserOut]:
    return [_out(row) for row in user_service.list_users(session)]


@router.post(
    "/users",
    response_model=UserOut,
    status_code=status.HTTP_201_CREATED,
    responses={**_WRITE_ERRORS, 403: {"model": ErrorBody}},
)
def create_user(body: UserCreate, session: SessionDep, admin: AdminUser) -> UserOut:
    """Create a user. A subject-role user may be linked to a subject record by its
    ``subject_code`` (unknown code: 422 naming ``subject_code``; other roles take none).
    A password too easy to guess (zxcvbn), or containing the email, is a 422 naming
    ``password``."""
    user = user_service.create_user(
        session,
        email=str(body.email),
        password=body.password,
        role=body.role,
        full_name=body.full_name,
        subject_code=body.subject_code,
        actor_id=admin.id,
    )
    return UserOut.model_validate(user)


@router.patch(
    "/users/{user_id}",
    response_model=UserOut,
    responses={**_ADMIN_ERRORS, **_WRITE_ERRORS},
)
def update_user(
    user_id: IdPath, body: UserUpdate, session: SessionDep, admin: AdminUser, clock: ClockDep
) -> UserOut:
    """Change role, active flag and/or linked subject record (``subject_code``, null
    unlinks; a role other than subject unlinks too). Deactivating ends the user's
    sessions at once; a change that would leave no active admin is refused with 409.
    A ``subject_code`` for a user whose role is not subject, or one naming no subject
    record, is a 422 naming it."""
    user = user_service.update_user(
        session,
        user_service.get_user(session, user_id),
        role=body.role,
        is_active=body.is_active,
        subject_code=(
            body.subject_code if "subject_code" in body.model_fields_set else user_service.UNCHANGED
        ),
        actor_id=admin.id,
        now=clock(),
    )
    return _out(user_service.user_row(session, user))


@router.post(
    "/users/{user_id}/reset-password", response_model=PasswordReset, responses=_ADMIN_ERRORS
)
def reset_password(
    user_id: IdPath, session: SessionDep, admin: AdminUser, clock: ClockDep
) -> PasswordReset:
    """Generate a new password for the user, returned only in this response; the user's
    sessions end. Pass it on to the user, who should change it after signing in."""
    user = user_service.get_user(session, user_id)
    password = user_service.reset_password(session, user, actor_id=admin.id, now=clock())
    return PasswordReset(user_id=user.id, password=password)


@router.post("/users/{user_id}/sign-out", response_model=SignOutResult, responses=_ADMIN_ERRORS)
def sign_out_user(
    user_id: IdPath, session: SessionDep, admin: AdminUser, clock: ClockDep
) -> SignOutResult:
    """Sign the user out everywhere: every login of theirs ends at once (browsers,
    scripts, websocket ticket renewal); the account stays usable. Audited. Also
    ``python -m backend user sign-out EMAIL``."""
    user = user_service.get_user(session, user_id)
    ended = user_service.sign_out_everywhere(session, user, actor_id=admin.id, now=clock())
    return SignOutResult(sessions_ended=ended)
