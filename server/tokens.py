"""The control token: what a usable one is, how to make one, how to compare one.

A control token lets a client steer the installation (mode, object, rotations). Anyone who
has read our docs knows the shipped placeholder, and a short token can be guessed, so the
server refuses both at start. Tokens are compared as SHA-256 digests with
`hmac.compare_digest`: equal-length inputs, so the time taken says nothing about how much of a
guess was right, nor about the real token's length.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

#: The shortest token the server accepts (a random one from `new_token` has 43).
MIN_TOKEN_LENGTH = 16
#: Placeholders our own files and docs have shipped with; never a real secret.
PLACEHOLDERS = frozenset({"changeme", "secret", "token", "yourtokenhere", "replaceme",
                          "controltoken", "password"})
#: How to make a usable token, for the one-line refusal.
HOW_TO_MAKE = "`hypercave serve --new-token` prints a random one"


def new_token() -> str:
    """A random token of 32 bytes (URL-safe base64, 43 characters)."""
    return secrets.token_urlsafe(32)


def token_problem(token: object) -> str | None:
    """Why `token` is not usable as a control token (never quoting it), or None if it is."""
    if not isinstance(token, str) or not token.strip():
        return "is empty"
    plain = "".join(c for c in token.lower() if c.isalnum())
    if plain in PLACEHOLDERS or plain.startswith(("changeme", "replaceme")):
        return "is a placeholder, not a secret"
    if len(token) < MIN_TOKEN_LENGTH:
        return f"is shorter than {MIN_TOKEN_LENGTH} characters"
    if token != token.strip() or any(ord(c) < 32 for c in token):
        return "has spaces or control characters at its ends or inside"
    return None


def _digest(token: str) -> bytes:
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).digest()


def tokens_match(given: str | None, expected: str) -> bool:
    """Whether `given` is `expected`, in time independent of either's content and length."""
    if given is None:
        given = ""
    return hmac.compare_digest(_digest(given), _digest(expected))
