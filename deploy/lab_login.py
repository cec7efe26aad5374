"""The login form of the lab server: same-site redirects only, throttled per client.

Panel 1.9.4's ``BasicLoginHandler`` has two faults that matter for a class sharing one
password on one server:

* **Open redirect.** ``/login?next=///evil.example.com`` passes Panel's check
  (``urlparse`` sees no scheme or host in ``///host``) and, after a successful
  login, the browser is sent to ``//evil.example.com``: another site.
  :func:`safe_next` accepts only a path on this server (one leading ``/``, no
  ``//`` or ``\\`` after it, no control characters, inside the URL prefix); anything
  else is dropped, logged, and the login goes to the default page.
* **No throttling.** Any number of password guesses per second. :class:`LoginThrottle`
  lets each client address (an IPv6 client by its /64 network) make
  :data:`FREE_ATTEMPTS` failed attempts; each failure after those locks the address
  out for a delay that doubles (1 s, 2 s, 4 s, ... up to :data:`MAX_DELAY`). A
  locked-out attempt is refused with HTTP 429 and ``Retry-After`` without looking at
  the password, and logged (the first of each lock-out and every hundredth). Each
  server process keeps its own counts; behind the image's nginx the login form goes
  by client address, so one process sees all of an address's guesses. A success, or
  :data:`FORGET_AFTER` seconds without a failure, clears the address. Behind a proxy
  the address is the one the proxy forwards (``PANEL_USE_XHEADERS=true``).

The password check compares in constant time. The login page shows only its own
error message (Panel's shows the text of ``?error=``), and the login and logout pages
take their favicon and logo from this server instead of Panel's CDN (no internet
needed).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import math
import os
import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from bokeh.server.auth_provider import AuthProvider
from panel.auth import STATE_COOKIE_NAME, BasicAuthProvider, BasicLoginHandler, LogoutHandler
from panel.config import config
from panel.io.resources import LOCAL_DIST
from panel.io.state import state

log = logging.getLogger("muscle_core.lab.login")

FREE_ATTEMPTS = 5
FIRST_DELAY = 1.0
MAX_DELAY = 60.0
FORGET_AFTER = 900.0
MAX_TRACKED = 10000
MAX_NEXT = 2048  # a longer next URL is no link of ours (and would not fit in a cookie)
ERROR_TEXT = "Invalid username or password!"
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_LOGIN_COOKIES = ("user", "id_token", "access_token", "refresh_token", "oauth_expiry")


def safe_next(next_url: str | None, prefix: str = "") -> str | None:
    """``next_url`` if it is a path on this server (under ``prefix``), else None.

    Browsers read ``//host``, ``///host``, ``/\\host`` and ``\\\\host`` as another
    site, and drop tabs and newlines from URLs before they parse them, so all of those
    are refused, as are absolute URLs and paths outside the prefix.
    """
    if not next_url or len(next_url) > MAX_NEXT:
        return None
    if _CONTROL.search(next_url) or "\\" in next_url:
        return None
    if not next_url.startswith("/") or next_url.startswith("//"):
        return None
    parts = urlsplit(next_url)
    if parts.scheme or parts.netloc:
        return None
    prefix = prefix.rstrip("/")
    if prefix and not (next_url == prefix or next_url.startswith(prefix + "/")):
        return None
    return next_url


def client_key(address: str) -> str:
    """The throttling key of a client address: the address, or an IPv6 address's /64."""
    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        return address
    if isinstance(ip, ipaddress.IPv6Address):
        if ip.ipv4_mapped is not None:
            return str(ip.ipv4_mapped)
        return str(ipaddress.ip_network(f"{ip}/64", strict=False))
    return str(ip)


@dataclass
class _Record:
    failures: int = 0
    last_failure: float = 0.0
    locked_until: float = 0.0
    refused: int = 0  # attempts refused during the current lock-out


class LoginThrottle:
    """Failed logins per client key, and the growing delay they earn (thread-safe)."""

    def __init__(
        self,
        free: int = FREE_ATTEMPTS,
        first_delay: float = FIRST_DELAY,
        max_delay: float = MAX_DELAY,
        forget_after: float = FORGET_AFTER,
        max_tracked: int = MAX_TRACKED,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.free = free
        self.first_delay = first_delay
        self.max_delay = max_delay
        self.forget_after = forget_after
        self.max_tracked = max_tracked
        self.clock = clock
        self._records: OrderedDict[str, _Record] = OrderedDict()
        self._lock = threading.Lock()

    def retry_after(self, key: str) -> float:
        """Seconds until ``key`` may try again (0: it may try now)."""
        now = self.clock()
        with self._lock:
            rec = self._records.get(key)
            if rec is None:
                return 0.0
            if now - rec.last_failure > self.forget_after:
                del self._records[key]
                return 0.0
            return max(0.0, rec.locked_until - now)

    def refused(self, key: str) -> int:
        """Count an attempt refused during a lock-out; how many this lock-out has had."""
        with self._lock:
            rec = self._records.get(key)
            if rec is None:
                return 0
            rec.refused += 1
            return rec.refused

    def failed(self, key: str) -> tuple[int, float]:
        """Record a failed attempt; (failures so far, lock-out seconds it earned)."""
        now = self.clock()
        with self._lock:
            rec = self._records.pop(key, None)
            if rec is None or now - rec.last_failure > self.forget_after:
                rec = _Record()
            rec.failures += 1
            rec.last_failure = now
            over = rec.failures - self.free
            delay = 0.0 if over <= 0 else min(self.max_delay, self.first_delay * 2 ** (over - 1))
            rec.locked_until = now + delay
            rec.refused = 0
            self._records[key] = rec  # most recent last
            while len(self._records) > self.max_tracked:
                self._records.popitem(last=False)
            return rec.failures, delay

    def succeeded(self, key: str) -> None:
        with self._lock:
            self._records.pop(key, None)


def password_matches(auth_info: Any, username: str, password: str) -> bool:
    """Panel's rule (one password for any user, or a user -> password map), in constant time."""
    if isinstance(auth_info, str) and os.path.isfile(auth_info):
        with open(auth_info, encoding="utf-8") as fh:
            auth_info = json.load(fh)
    if isinstance(auth_info, dict):
        expected = auth_info.get(username)
        if not isinstance(expected, str):
            hmac.compare_digest(password.encode(), password.encode())  # same work either way
            return False
    elif isinstance(auth_info, str):
        expected = auth_info
    else:
        return False
    return hmac.compare_digest(password.encode(), expected.encode())


THROTTLE = LoginThrottle()


class LabLoginHandler(BasicLoginHandler):
    """Panel's login form with :func:`safe_next`, :class:`LoginThrottle` and local images."""

    throttle = THROTTLE
    prefix = ""

    def _default_next(self) -> str:
        return safe_next(state.base_url or "/", self.prefix) or (self.prefix or "") + "/"

    def _next_from(self, value: str | None, source: str) -> str:
        good = safe_next(value, self.prefix)
        if value and good is None:
            log.warning("login: ignored a next URL that leaves this site (%s): %r", source, value)
        return good or self._default_next()

    def get(self) -> None:
        # The page shows our own message only: Panel shows whatever ?error= says, which
        # lets a link put any text ("the server moved to ...") on this server's login page.
        errormessage = ERROR_TEXT if self.get_argument("error", None) is not None else ""
        requested = self.get_argument("next", None)
        if requested is not None:
            self.set_cookie("next_url", self._next_from(requested, "query"), httponly=True)
        self.write(
            self._login_template.render(
                login_endpoint=self._login_endpoint,
                errormessage=errormessage,
                PANEL_CDN=f"./{LOCAL_DIST}",
            )
        )

    def post(self) -> None:
        key = client_key(self.request.remote_ip or "")
        wait = self.throttle.retry_after(key)
        if wait > 0:
            seconds = math.ceil(wait)
            n = self.throttle.refused(key)
            if n == 1 or n % 100 == 0:  # not one log line per attempt of a flood
                log.warning(
                    "login refused for %s: locked out for %d s more (%d refused so far)",
                    key,
                    seconds,
                    n,
                )
            self.set_status(429)
            self.set_header("Retry-After", str(seconds))
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.write(f"Too many failed logins from your address. Try again in {seconds} s.\n")
            return
        username = self.get_argument("username", "")
        password = self.get_argument("password", "")
        if self._validate(username, password):
            self.throttle.succeeded(key)
            self.set_current_user(username)
            self.redirect(self._next_from(self.get_cookie("next_url"), "cookie"))
            return
        failures, delay = self.throttle.failed(key)
        if delay > 0:
            log.warning(
                "login failed for %s (user %r): %d failures, locked out for %g s",
                key,
                username[:64],
                failures,
                delay,
            )
        else:
            log.info("login failed for %s (user %r): %d failures", key, username[:64], failures)
        self.redirect(f".{self._login_endpoint}?error=1")

    def _validate(self, username: str, password: str) -> bool:
        # `panel serve --basic-auth` sets config.basic_auth (a password or a file's path)
        return password_matches(config.basic_auth, username, password)


class LabLogoutHandler(LogoutHandler):
    """Panel's logout page (the same cookies cleared) with its images served locally."""

    def get(self) -> None:
        for name in (*_LOGIN_COOKIES, STATE_COOKIE_NAME):
            self.clear_cookie(name)
        self.write(
            self._logout_template.render(
                PANEL_CDN=f"./{LOCAL_DIST}", LOGIN_ENDPOINT=self._login_endpoint
            )
        )


class LabBasicAuth(AuthProvider):
    """Panel's ``BasicAuthProvider`` (users, cookies) with the lab's login and logout pages."""

    def __init__(self, inner: BasicAuthProvider, prefix: str = "") -> None:
        self._inner = inner
        inner.login_handler  # noqa: B018  (Panel sets the endpoint and template on access)
        inner.logout_handler  # noqa: B018
        self._login = type("LoginHandler", (LabLoginHandler,), {"prefix": prefix})
        super().__init__()

    @property
    def get_user(self) -> Any:
        return self._inner.get_user

    @property
    def get_user_async(self) -> Any:
        return self._inner.get_user_async

    @property
    def login_url(self) -> Any:
        return self._inner.login_url

    @property
    def get_login_url(self) -> Any:
        return self._inner.get_login_url

    @property
    def login_handler(self) -> Any:
        return self._login

    @property
    def logout_url(self) -> Any:
        return self._inner.logout_url

    @property
    def logout_handler(self) -> Any:
        return LabLogoutHandler
