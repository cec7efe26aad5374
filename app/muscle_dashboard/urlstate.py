"""The page state in the URL query: which settings, how they are checked, and the sync.

A link such as ``/app?lambda_m=1.15&chi_bm=0.0015&segments=17`` reproduces a view. Every
value from the URL is checked by :func:`muscle_core.validation.coerce` against the
ranges declared on Muscle and Chain (and, for N and t_end, against the dashboard's
narrower :class:`DashboardLimits`), so a refusal reads like the CLI's:
"chi_bm must be a number in [0, 1]; got 2". Refused values are dropped from the URL
before Panel's ``location.sync`` sees them, and the page keeps the defaults for them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any
from urllib.parse import parse_qsl, urlencode

import param

from muscle_core.chain import Chain
from muscle_core.muscle import Muscle
from muscle_core.validation import MODEL_PARAMETERS, coerce

__all__ = ["URL_FIELDS", "DashboardLimits", "parse", "rewrite", "split_query", "sync"]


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
    if pname in DashboardLimits.param:
        # the dashboard's range lies inside the model's: check it first, so the message
        # gives the range the page accepts
        raw = coerce(DashboardLimits, pname, raw, label=name)
    return coerce(owner, pname, raw, label=name)


def split_query(query: Mapping[str, Any]) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Accepted values by owner ({"Muscle": {...}, "Chain": {...}}) and the refusals."""
    accepted: dict[str, dict[str, Any]] = {"Muscle": {}, "Chain": {}}
    refusals: list[str] = []
    for name, raw in query.items():
        if name not in URL_FIELDS:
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


def sync(location: Any, muscle: Muscle, chain: Chain) -> list[str]:
    """Apply the URL to ``muscle``/``chain``, drop refused values, then keep both in sync.

    Returns the refusal messages to show.
    """
    query = raw_query(location.search or "")
    accepted, refusals = split_query(query)
    muscle.param.update(**accepted["Muscle"])
    chain.param.update(**accepted["Chain"])
    # Only valid values may reach location.sync (it would apply them wholesale).
    kept = {
        k: v
        for k, v in query.items()
        if k not in URL_FIELDS or URL_FIELDS[k][1] in accepted[URL_FIELDS[k][0].__name__]
    }
    clean = "?" + urlencode(kept) if kept else ""
    if clean != (location.search or ""):
        location.search = clean
    for owner in (muscle, chain):
        mapping = {
            pname: name for name, (cls, pname) in URL_FIELDS.items() if isinstance(owner, cls)
        }
        location.sync(owner, mapping)
    return refusals


def rewrite(location: Any, muscle: Muscle, chain: Chain) -> None:
    """Put the current settings in the URL (other query keys stay).

    At page load the browser sends its own address to the server, bad values included;
    called once the page has loaded, this shows the settings actually in use.
    """
    query = raw_query(location.search or "")
    for name, (cls, pname) in URL_FIELDS.items():
        owner = muscle if cls is Muscle else chain
        query[name] = str(getattr(owner, pname))
    clean = "?" + urlencode(query)
    if clean != location.search:
        location.search = clean
