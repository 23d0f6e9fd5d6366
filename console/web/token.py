"""The access token: who may control the console (or watch a replay) from the network.

One rule for every place a token comes in (the console's ``--token``, the replay
viewer's, a ``WebConfig`` built in code): at least ``MIN_TOKEN_CHARS`` characters, since
an empty or short token is guessed; off loopback without one, one is generated.
"""

from __future__ import annotations

import secrets

from console.web.origin import is_loopback

MIN_TOKEN_CHARS = 12
GENERATED_TOKEN_BYTES = 12  # token_urlsafe(12): 16 characters, 96 bits


def check_token(token: str | None, what: str = "--token") -> str | None:
    """``token`` itself when it is long enough (or None); ValueError naming ``what``."""
    if token is not None and len(token) < MIN_TOKEN_CHARS:
        raise ValueError(f"{what} must be at least {MIN_TOKEN_CHARS} characters (an empty "
                         "or short token is easily guessed)")
    return token


def token_for(host: str, token: str | None) -> str | None:
    """The token to require on ``host``: the one given (checked), else a generated one
    when ``host`` is not loopback, else None (loopback: no sign-in)."""
    token = check_token(token)
    if token is None and not is_loopback(host):
        token = secrets.token_urlsafe(GENERATED_TOKEN_BYTES)
    return token
