"""The page state in the URL query: which settings, how they are checked, and the sync.

A link such as ``/app?lambda_m=1.15&chi_bm=0.0015&segments=17`` reproduces a view. Every
value from the URL is checked by :func:`muscle_core.validation.coerce` against the
ranges declared on Muscle and Chain (and, for N and t_end, against the dashboard's
narrower :class:`DashboardLimits`), so a refusal reads like the CLI's:
"chi_bm must be a number in [0, 1]; got 2". Refused values are dropped from the URL
before Panel's ``location.sync`` sees them, and the page keeps the defaults for them.

A served page's Location is made here from the request (:func:`location_from_request`)
rather than by ``pn.state.location``: Panel 1.9.4 parses the query of every new
Location with ``int()`` on any all-digit value, which raises for more than
``sys.get_int_max_str_digits()`` (4300) digits, and the page would be blank
(panel/util/__init__.py ``parse_query``; not reported upstream yet). Such a Location
keeps the browser's own query until the page has loaded, so that the browser has
nothing to send back; then :func:`write` puts the applied settings into the address
bar (refused and unreadable values gone), and again with every result shown.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

import param

from muscle_core.chain import Chain
from muscle_core.muscle import Muscle
from muscle_core.validation import MODEL_PARAMETERS, allowed, coerce

__all__ = [
    "URL_FIELDS",
    "DashboardLimits",
    "apply",
    "link",
    "location_from_request",
    "parse",
    "split_query",
    "sync",
    "write",
]

#: a URL value longer than this is refused without being read
MAX_VALUE_CHARS = 64


class DashboardLimits(param.Parameterized):
    """Where the dashboard is narrower than the model: runs must stay interactive."""

    segments = param.Integer(17, bounds=(3, 1000), doc="Number of segments N.")
    t_end = param.Number(
        6.0, bounds=(0.0, 100.0), inclusive_bounds=(False, True), doc="Muscle time to run, s."
    )


#: URL query name -> (owner class, parameter name); the names are the paper's. The
#: physical constants and the frame count stay out of links: the dashboard keeps them.
URL_FIELDS: dict[str, tuple[type[param.Parameterized], str]] = {
    name: (MODEL_PARAMETERS[name], name)
    for name in (
        "lambda_m",
        "chi_bm",
        "segments",
        "kappa_ratio",
        "activation",
        "curves",
        "lame",
        "nu",
        "model",
        "perturbation",
        "t_end",
        "seed",
    )
}


def parse(name: str, raw: Any) -> Any:
    """The checked value of URL field ``name``; ValueError with the one-line refusal."""
    owner, pname = URL_FIELDS[name]
    if isinstance(raw, str):
        raw = raw.strip()
        if len(raw) > MAX_VALUE_CHARS:
            limits = DashboardLimits if pname in DashboardLimits.param else owner
            what = allowed(limits.param[pname])
            raise ValueError(f"{name} must be {what}; got a value of {len(raw)} characters")
    if pname in DashboardLimits.param:
        # the dashboard's range lies inside the model's: check it first, so the message
        # gives the range the page accepts
        raw = coerce(DashboardLimits, pname, raw, label=name)
    return coerce(owner, pname, raw, label=name)


def _key(name: str) -> str:
    return "".join(c for c in name.lower() if c.isalnum())


#: a query name that is not a setting but reads like one (case, separators, the paper's
#: symbol): told what the setting is called. Any other name is left alone (a link may
#: carry a site's own keys).
NEAR_NAMES: dict[str, str] = {
    **{_key(name): name for name in URL_FIELDS},
    "n": "segments",
    "segment": "segments",
    "lambda": "lambda_m",
    "lam": "lambda_m",
    "chi": "chi_bm",
    "kappa": "kappa_ratio",
    "kappasigma0": "kappa_ratio",
    "tend": "t_end",
}
#: at most this many of them are told
MAX_NEAR_NAMES = 3


def split_query(query: Mapping[str, Any]) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Accepted values by owner ({"Muscle": {...}, "Chain": {...}}) and the refusals."""
    accepted: dict[str, dict[str, Any]] = {"Muscle": {}, "Chain": {}}
    refusals: list[str] = []
    near = 0
    for name, raw in query.items():
        if name not in URL_FIELDS:
            setting = NEAR_NAMES.get(_key(name)) if len(name) <= MAX_VALUE_CHARS else None
            if setting is not None and near < MAX_NEAR_NAMES:
                near += 1
                shown = name if name.isprintable() else repr(name)
                refusals.append(
                    f"{shown} is not a setting of this page (ignored); did you mean {setting}?"
                )
            continue
        owner, pname = URL_FIELDS[name]
        try:
            accepted[owner.__name__][pname] = parse(name, raw)
        except ValueError as exc:
            refusals.append(str(exc))
    return accepted, refusals


def raw_query(search: str) -> dict[str, str]:
    """The query string as text (Panel's own parser turns '1e3' and 'inf' into floats)."""
    return dict(parse_qsl(search.lstrip("?"), keep_blank_values=True))


def _readable(value: str) -> bool:
    """Whether Panel's query parser can read ``value`` (its ``int()`` of digit strings)."""
    return not value.isdigit() or (len(value) <= sys.get_int_max_str_digits() and value.isascii())


def location_from_request(doc: Any) -> Any:
    """A Location for this session's request, without Panel parsing its query yet.

    Made with the browser's own query (so that the browser, which sends its address
    once the page is shown, sends no change); :func:`link` cleans it after loading.
    """
    from panel.io.location import Location

    context = getattr(doc, "session_context", None)
    request = getattr(context, "request", None)
    uri = getattr(request, "uri", None)
    if uri is None:
        return Location()
    parts = urlsplit(uri)
    # href, hostname, protocol and port are read-only: the browser fills them in
    return Location(
        pathname=parts.path,
        search=f"?{parts.query}" if parts.query else "",
        hash="",
    )


def apply(location: Any, muscle: Muscle, chain: Chain) -> list[str]:
    """Apply the URL's accepted values to ``muscle``/``chain``; the refusal messages."""
    accepted, refusals = split_query(raw_query(location.search or ""))
    muscle.param.update(**accepted["Muscle"])
    chain.param.update(**accepted["Chain"])
    return refusals


def write(location: Any, muscle: Muscle, chain: Chain) -> None:
    """Put the settings in use in the URL (other readable query keys stay)."""
    query = {k: v for k, v in raw_query(location.search or "").items() if _readable(v)}
    for name, (cls, pname) in URL_FIELDS.items():
        owner = muscle if cls is Muscle else chain
        query[name] = str(getattr(owner, pname))
    clean = "?" + urlencode(query)
    if clean == location.search:
        return
    href = _address(location.href or "", location.pathname or "", clean, location.hash or "")
    if href is None:  # the browser has not said where it is yet
        location.search = clean
        return
    from panel.util import edit_readonly

    # A browser answers a new query with its new address (Panel's LocationView: pushState,
    # then href), a message that cost the server 4.7 ms per update. Told the address
    # first (href before search, in the same message), it finds href unchanged and
    # sends nothing. href is read-only in Panel; it edits it the same way (from_request).
    with edit_readonly(location):
        location.param.update(href=href, search=clean)


def _address(href: str, pathname: str, search: str, fragment: str) -> str | None:
    """The address the browser shows after ``pushState(pathname + search + fragment)``,
    from its current ``href``; None if ``href`` is not a full address (then the browser
    sends its address itself, as before)."""
    try:
        parts = urlsplit(href)  # the client's text: it may be anything
    except ValueError:  # e.g. "http://[::1/app" (an unclosed IPv6 host)
        return None
    if not parts.scheme or not parts.netloc or not pathname.startswith("/"):
        return None
    return f"{parts.scheme}://{parts.netloc}{pathname}{search}{fragment}"


def link(location: Any, muscle: Muscle, chain: Chain) -> None:
    """:func:`write`, then keep the URL and the model in sync both ways (Panel's
    ``location.sync``). A served dashboard calls :func:`write` with each result it shows
    instead: the address bar then changes in the same message as the views (one
    PATCH-DOC per update, not two), and it always shows the settings of the views."""
    write(location, muscle, chain)
    for owner in (muscle, chain):
        mapping = {
            pname: name for name, (cls, pname) in URL_FIELDS.items() if isinstance(owner, cls)
        }
        location.sync(owner, mapping)


def sync(location: Any, muscle: Muscle, chain: Chain) -> list[str]:
    """:func:`apply` then :func:`link`; the refusal messages to show."""
    refusals = apply(location, muscle, chain)
    link(location, muscle, chain)
    return refusals
