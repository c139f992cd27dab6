from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from email_validator import EmailNotValidError, validate_email
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from backend.auth.passwords import MIN_PASSWORD_LENGTH as _POLICY_MIN_LENGTH
from backend.schemas.common import StrictModel
from contracts.tickets import Role

__all__ = [
    "MAX_PASSWORD_LENGTH",
    "MIN_PASSWORD_LENGTH",
    "LoginRequest",
    "LoginResponse",
    "Me",
    "MeTraining",
    "PasswordChange",
    "PasswordReset",
    "SubjectRef",
    "UserCreate",
    "UserOut",
    "UserUpdate",
]

#: The one password-length rule (the services apply it to CLI input too, and the
#: strength policy to every password set: backend.auth.passwords.password_problem).
MIN_PASSWORD_LENGTH = _POLICY_MIN_LENGTH
MAX_PASSWORD_LENGTH = 256


def _email(value: str) -> str:
    # Clinics often run internal domains (.local, .lan): accept special-use
    # domains, check only the syntax, never the DNS.
    try:
        result = validate_email(
            value, check_deliverability=False, globally_deliverable=False, test_environment=True
        )
    except EmailNotValidError as exc:
        raise ValueError(str(exc)) from None
    return result.normalized.lower()


#: format "email" in the OpenAPI schema: clients and fuzzers know the form expected.
Email = Annotated[
    str, Field(max_length=254, json_schema_extra={"format": "email"}), AfterValidator(_email)
]


class SubjectRef(BaseModel):
    """The subject record a subject-role login trains (its code is what people see)."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    code: str


class Me(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    email: str
    full_name: str | None
    role: Role
    # True after an admin reset the password: the front end should ask for a new one.
    must_change_password: bool = False
    # Subject role only: the one subject record this login trains; None if not linked.
    subject: SubjectRef | None = None


class MeTraining(BaseModel):
    """GET /me/training: a subject-role user's own training context."""

    subject_code: str | None
    # The linked subject's session now scheduled or in progress (None if none), so the
    # training view can tell the patient's own run from another person's.
    session_id: str | None


#: Why a presented login is no longer valid (the 401 ``code`` of the same check).
SessionEndReason = Literal["session_idle", "session_expired", "session_revoked"]


class AuthSession(BaseModel):
    """GET /auth/session: the signed-in user, or None when nobody is signed in."""

    user: Me | None
    ended: SessionEndReason | None = Field(
        default=None,
        description="When the request carried a login that has ended: how it ended (as the "
        "401 error code elsewhere). The front end says it on the login page.",
    )
    ended_message: str | None = Field(
        default=None, description="The same in a sentence for the person signing in."
    )


class SignOutResult(BaseModel):
    """Sign out everywhere: how many logins (browsers, scripts) were ended."""

    sessions_ended: int


class UserOut(Me):
    is_active: bool
    created_at: datetime
    # Derived from the user's latest login session; None if they never signed in.
    last_login_at: datetime | None = None


NewPassword = Annotated[str, Field(min_length=MIN_PASSWORD_LENGTH, max_length=MAX_PASSWORD_LENGTH)]


SubjectCode = Annotated[str, Field(min_length=1, max_length=32)]


class UserCreate(StrictModel):
    email: Email
    password: NewPassword
    role: Role = "therapist"
    full_name: str | None = Field(default=None, max_length=200)
    # Subject role only: the code of the subject record this login trains.
    subject_code: SubjectCode | None = None


class UserUpdate(StrictModel):
    """Fields an admin may change; omitted fields stay as they are.

    ``subject_code``: link a subject-role user to the subject record with this code;
    ``null`` unlinks. Changing the role away from subject unlinks too.
    """

    role: Role | None = None
    is_active: bool | None = None
    subject_code: SubjectCode | None = None


class PasswordReset(BaseModel):
    """A generated one-time password: shown to the admin once, stored only as a hash."""

    user_id: int
    password: str


class PasswordChange(StrictModel):
    current_password: str = Field(min_length=1, max_length=MAX_PASSWORD_LENGTH)
    new_password: NewPassword


class LoginRequest(StrictModel):
    email: str = Field(min_length=1, max_length=254)
    password: str = Field(min_length=1, max_length=256)


class LoginResponse(BaseModel):
    access_token: str
    token_type: Literal["bearer"] = "bearer"
    expires_in_s: int
    user: Me
