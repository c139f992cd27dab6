"""Argon2id password hashing (argon2-cffi's defaults follow RFC 9106's recommendations),
and the password policy: a minimum length plus zxcvbn's strength estimate."""

from __future__ import annotations

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError
from zxcvbn import zxcvbn

__all__ = [
    "DUMMY_HASH",
    "MIN_PASSWORD_LENGTH",
    "MIN_PASSWORD_SCORE",
    "hash_password",
    "needs_rehash",
    "password_problem",
    "verify_password",
]

#: The one password-length rule (request schemas, services, CLI, DUET_ADMIN_PASSWORD).
MIN_PASSWORD_LENGTH = 10
#: zxcvbn's score runs 0-4; 3 is "safely unguessable: moderate protection from an
#: offline slow-hash scenario" (its documentation), the usual bar for accounts.
MIN_PASSWORD_SCORE = 3
#: zxcvbn's matching grows quickly with length; the first characters decide the score
#: of anything longer (a long password is not weak for its tail). 72 is zxcvbn's own
#: max_length: past it zxcvbn raises ValueError (a 500 for any longer password).
_ESTIMATE_CHARS = 72

_hasher = PasswordHasher()

#: Verified against when the account does not exist, so the response time does
#: not reveal which emails are registered.
DUMMY_HASH = _hasher.hash("duet-no-such-account")


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(password_hash, password)
    except (VerifyMismatchError, VerificationError, InvalidHashError):
        return False


def needs_rehash(password_hash: str) -> bool:
    return _hasher.check_needs_rehash(password_hash)


def password_problem(
    password: str, *, email: str | None = None, other_inputs: tuple[str, ...] = ()
) -> str | None:
    """Why this password may not be set, in a sentence naming the field; None if fine.

    Too short; equal to or containing the account's email (or equal to its part
    before the @); or easy to guess by zxcvbn's estimate (which also knows the email and
    ``other_inputs``, e.g. the person's name). The sentence carries zxcvbn's own
    warning and advice ("Password is too easy to guess: Repeats like ...").
    """
    if len(password) < MIN_PASSWORD_LENGTH:
        return f"Password is too short: use at least {MIN_PASSWORD_LENGTH} characters."
    lowered = password.lower()
    inputs = [item for item in other_inputs if item]
    if email:
        address = email.strip().lower()
        local = address.split("@", 1)[0]
        # The part before the @ is zxcvbn's to weigh (it knows it as a user input):
        # "admin-passphrase-41" for admin@... is not the email.
        if address in lowered or lowered == local:
            return "Password is too easy to guess: it must not contain your email address."
        inputs += [address, local]
    result = zxcvbn(password[:_ESTIMATE_CHARS], user_inputs=inputs)
    if result["score"] >= MIN_PASSWORD_SCORE:
        return None
    feedback = result.get("feedback") or {}
    advice = (
        " ".join(
            part.strip()
            for part in [feedback.get("warning") or "", *(feedback.get("suggestions") or [])[:1]]
            if part and part.strip()
        )
        or "Add another word or two. Uncommon words are better."
    )
    return f"Password is too easy to guess: {advice}"
