"""User credentials and user tokens of the simulated Spot.

A client trades its user name and password for a user token (``AuthService.GetAuthToken``) and sends
the token as ``authorization: Bearer TOKEN`` metadata with every later call; the SDK re-mints the
token before it expires by presenting the old one. Tokens here are random strings known only to
this server (a real robot signs JWTs; nothing in the client reads the token's contents).
"""

from __future__ import annotations

import hmac
import secrets
import threading
from dataclasses import dataclass


@dataclass(frozen=True)
class TokenInfo:
    """Who a token belongs to and until when it holds (robot clock) [s]."""

    username: str
    expires_s: float


class AuthStore:
    """One user account and the tokens issued to it.

    Args:
        username: The account's user name.
        password: The account's password.
        token_lifetime_s: How long a token holds after it is issued [s].
    """

    def __init__(self, username: str, password: str, token_lifetime_s: float = 12 * 3600.0) -> None:
        self._username = username
        self._password = password
        self.token_lifetime_s = float(token_lifetime_s)
        self._tokens: dict[str, TokenInfo] = {}
        self._lock = threading.Lock()
        self.failed_logins = 0

    def _issue(self, username: str, now_s: float) -> str:
        token = secrets.token_urlsafe(32)
        self._tokens[token] = TokenInfo(username, now_s + self.token_lifetime_s)
        return token

    def login(self, username: str, password: str, now_s: float) -> str | None:
        """A new token for valid credentials, else ``None`` (compared in constant time)."""
        ok_user = hmac.compare_digest(username.encode(), self._username.encode())
        ok_password = hmac.compare_digest(password.encode(), self._password.encode())
        with self._lock:
            if ok_user and ok_password:
                return self._issue(username, now_s)
            self.failed_logins += 1
            return None

    def refresh(self, token: str, now_s: float) -> str | None:
        """A new token for a valid one (the SDK's periodic re-mint), else ``None``."""
        with self._lock:
            info = self._tokens.get(token)
            if info is None or info.expires_s < now_s:
                return None
            return self._issue(info.username, now_s)

    def check(self, token: str, now_s: float) -> TokenInfo | None:
        """The token's owner if it is valid now, else ``None``."""
        with self._lock:
            info = self._tokens.get(token)
        if info is None or info.expires_s < now_s:
            return None
        return info

    def revoke_all(self) -> None:
        """Forget every issued token (clients must log in again)."""
        with self._lock:
            self._tokens.clear()
