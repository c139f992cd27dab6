"""The production rule for DUET_SECRET_KEY: long and random, checked at startup.

The key turns login and rig tokens into the digests the database stores (an HMAC),
so whoever can guess it can check stolen digests offline. All three must hold, and no message ever
echoes the key:

* its length, at least :data:`MIN_SECRET_KEY_LENGTH` characters;
* the Shannon estimate (length × the entropy of the key's own character
  distribution) at least :data:`MIN_SECRET_KEY_BITS` bits: catches repeated and
  few-letter strings ("k" * 48, "abab…");
* zxcvbn's guess estimate (which knows words, keyboard rows, sequences and
  repeats) at least 10^:data:`MIN_SECRET_KEY_GUESSES_LOG10`: catches
  "abcdefghijklmnopqrstuvwxyz0123456789" and sentence-like keys.

``python -c "import secrets; print(secrets.token_urlsafe(48))"`` (64 characters,
384 random bits) passes with a wide margin; so does ``openssl rand -hex 32``.
"""

from __future__ import annotations

import math
from collections import Counter

from zxcvbn import zxcvbn

__all__ = [
    "GENERATE_HINT",
    "MIN_SECRET_KEY_BITS",
    "MIN_SECRET_KEY_GUESSES_LOG10",
    "MIN_SECRET_KEY_LENGTH",
    "secret_key_problem",
]

MIN_SECRET_KEY_LENGTH = 32
MIN_SECRET_KEY_BITS = 128
#: 10^30 guesses, about 100 bits, against a guesser who knows the usual patterns.
MIN_SECRET_KEY_GUESSES_LOG10 = 30
#: zxcvbn's matching grows quickly with length; a random prefix this long is enough.
_ESTIMATE_CHARS = 100

GENERATE_HINT = 'python -c "import secrets; print(secrets.token_urlsafe(48))"'


def shannon_bits(text: str) -> float:
    """Length × the entropy per character of the text's own character frequencies."""
    n = len(text)
    if n == 0:
        return 0.0
    return -sum(c / n * math.log2(c / n) for c in Counter(text).values()) * n


def secret_key_problem(key: str) -> str | None:
    """Why ``key`` is not good enough for production, naming the rule; None if it is."""
    rule = (
        f"DUET_SECRET_KEY must be at least {MIN_SECRET_KEY_LENGTH} random characters "
        f"in production (generate one with: {GENERATE_HINT})"
    )
    if len(key) < MIN_SECRET_KEY_LENGTH:
        return f"{rule}; this one has {len(key)} characters"
    bits = shannon_bits(key)
    if bits < MIN_SECRET_KEY_BITS:
        return (
            f"{rule}; this one is too repetitive: about {bits:.0f} bits of entropy, "
            f"at least {MIN_SECRET_KEY_BITS} needed"
        )
    guesses_log10 = float(zxcvbn(key[:_ESTIMATE_CHARS])["guesses_log10"])
    if guesses_log10 < MIN_SECRET_KEY_GUESSES_LOG10:
        return (
            f"{rule}; this one follows a guessable pattern (words, a sequence or a keyboard "
            f"row): about 10^{guesses_log10:.0f} guesses, at least "
            f"10^{MIN_SECRET_KEY_GUESSES_LOG10} needed"
        )
    return None
