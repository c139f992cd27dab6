from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from email_validator import EmailNotValidError, validate_email
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from backend.schemas.common import StrictModel

__all__ = ["LoginRequest", "LoginResponse", "Me", "Role", "UserCreate", "UserOut"]

Role = Literal["admin", "therapist", "subject"]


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


Email = Annotated[str, Field(max_length=254), AfterValidator(_email)]


class Me(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    email: str
    full_name: str | None
    role: Role


class UserOut(Me):
    is_active: bool
    created_at: datetime


class UserCreate(StrictModel):
    email: Email
    password: str = Field(min_length=10, max_length=256)
    role: Role = "therapist"
    full_name: str | None = Field(default=None, max_length=200)


class LoginRequest(StrictModel):
    email: str = Field(min_length=1, max_length=254)
    password: str = Field(min_length=1, max_length=256)


class LoginResponse(BaseModel):
    access_token: str
    token_type: Literal["bearer"] = "bearer"
    expires_in_s: int
    user: Me
