"""The URL query: a link restores the settings; a bad value is refused, visibly."""

from urllib.parse import parse_qsl

import pytest
from muscle_dashboard import urlstate
from panel.io.location import Location

from muscle_core import Chain, Muscle


@pytest.mark.parametrize(
    ("query", "message"),
    [
        ({"chi_bm": "2"}, "chi_bm must be a number in [0, 1]; got 2"),
        ({"lambda_m": "abc"}, "lambda_m must be a number in [0.4, 1.8]; got 'abc'"),
        ({"lambda_m": "nan"}, "lambda_m must be a number in [0.4, 1.8]; got nan"),
        ({"segments": "5000"}, "segments must be a whole number in [3, 1000]; got 5000"),
        ({"segments": "17.5"}, "segments must be a whole number in [3, 1000]; got '17.5'"),
        ({"curves": "hill"}, "curves must be one of sfu, degroote2016, thelen2003; got 'hill'"),
        ({"model": ""}, "model must be one of inertial, overdamped; got ''"),
        ({"t_end": "0"}, "t_end must be a number in (0, 100]; got 0"),
        # a whole number's range in full: 4.29497e+09 is not the largest seed
        ({"seed": "-1"}, "seed must be a whole number in [0, 4294967295]; got -1"),
        # what float() also reads is not a number in a URL: digit separators, other
        # scripts' digits; an overflow is echoed as written, not as "inf"
        ({"lambda_m": "1_0"}, "lambda_m must be a number in [0.4, 1.8]; got '1_0'"),
        (
            {"segments": "\u0661\u0667"},
            "segments must be a whole number in [3, 1000]; got '\u0661\u0667'",
        ),
        ({"lambda_m": "1e309"}, "lambda_m must be a number in [0.4, 1.8]; got '1e309'"),
    ],
)
def test_refusals_name_the_parameter_and_its_range(query, message):
    accepted, refusals = urlstate.split_query(query)
    assert refusals == [message]
    assert accepted == {"Muscle": {}, "Chain": {}}


def test_good_values_are_parsed_to_the_parameter_types():
    accepted, refusals = urlstate.split_query(
        {
            "lambda_m": "1.45",
            "segments": "20",
            "seed": "7",
            "curves": "thelen2003",
            "chi_bm": "1.5e-3",
            "unrelated": "x",
        }
    )
    assert refusals == []
    assert accepted == {
        "Muscle": {"curves": "thelen2003", "chi_bm": 0.0015},
        "Chain": {"lambda_m": 1.45, "segments": 20, "seed": 7},
    }
    assert isinstance(accepted["Chain"]["segments"], int)


def test_a_negative_zero_is_read_as_zero():
    # "-0" is in range for chi_bm, activation and nu; a signed zero would be written
    # back to the address bar and shown as "-0"
    loc = Location(search="?chi_bm=-0&activation=-0.0&nu=-0")
    muscle = Muscle()
    assert urlstate.sync(loc, muscle, Chain(muscle)) == []
    query = dict(parse_qsl(loc.search[1:]))
    assert (query["chi_bm"], query["activation"], query["nu"]) == ("0.0", "0.0", "0.0")


def test_sync_applies_good_values_drops_bad_ones_and_writes_the_state_back():
    loc = Location(search="?lambda_m=0.85&chi_bm=2&segments=20&theme=dark")
    muscle = Muscle()
    chain = Chain(muscle)
    refusals = urlstate.sync(loc, muscle, chain)
    assert refusals == ["chi_bm must be a number in [0, 1]; got 2"]
    assert (chain.lambda_m, chain.segments, muscle.chi_bm) == (0.85, 20, 0.0)
    query = dict(parse_qsl(loc.search[1:]))
    assert query["chi_bm"] == "0.0" and query["lambda_m"] == "0.85" and query["theme"] == "dark"
    # later changes go to the URL
    chain.lambda_m = 1.2
    assert dict(parse_qsl(loc.search[1:]))["lambda_m"] == "1.2"


def test_dashboard_from_a_link(document):
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    loc = Location(search="?lambda_m=1.45&chi_bm=0.0015&segments=20&curves=degroote2016&seed=4")
    dash = Dashboard(location=loc, executor=None)
    pn.Column(*dash.main()).get_root(document)
    assert dash.controls.lambda_m.value == 1.45
    assert dash.controls.segments.value == 20
    assert dash.controls.curves.value == "degroote2016"
    assert dash.current.result.stretch.shape[1] == 20
    assert dash.current.result.chain.seed == 4
    assert not dash.messages.visible


def test_dashboard_with_a_bad_link_says_so_and_works(document):
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    loc = Location(search="?lambda_m=1.15&segments=-4")
    dash = Dashboard(location=loc, executor=None)
    pn.Column(*dash.main()).get_root(document)
    assert dash.messages.visible
    assert "segments must be a whole number in [3, 1000]; got -4" in dash.messages.object
    assert dash.chain.segments == 17 and dash.verdict == "splits"
    dash.chain.lambda_m = 0.85  # the page keeps working
    assert dash.verdict == "stable"
    dash.clear_messages()
    assert not dash.messages.visible


def test_a_value_of_5000_digits_is_refused_like_any_bad_value():
    """Issue 9 item 10: Panel's own query parser raises on more than 4300 digits."""
    accepted, refusals = urlstate.split_query({"segments": "1" * 5000, "lambda_m": "0.9"})
    assert refusals == [
        "segments must be a whole number in [3, 1000]; got a value of 5000 characters"
    ]
    assert accepted["Chain"] == {"lambda_m": 0.9}


class _Request:
    def __init__(self, uri):
        self.uri, self.host, self.protocol = uri, "127.0.0.1:5006", "http"


class _Context:
    def __init__(self, uri):
        self.request = _Request(uri)


class _Doc:
    def __init__(self, uri):
        self.session_context = _Context(uri)


def test_the_served_location_cleans_up_after_the_page_has_loaded():
    long = "1" * 5000
    loc = urlstate.location_from_request(_Doc(f"/app?segments={long}&chi_bm=2&other={long}"))
    # the browser's own query until the page has loaded (nothing for it to send back)
    assert long in loc.search
    muscle = Muscle()
    chain = Chain(muscle)
    refusals = urlstate.apply(loc, muscle, chain)
    assert len(refusals) == 2 and chain.segments == 17 and muscle.chi_bm == 0.0
    urlstate.link(loc, muscle, chain)  # once the page has loaded
    query = dict(parse_qsl(loc.search[1:]))
    assert query["segments"] == "17" and query["chi_bm"] == "0.0"
    assert "other" not in query  # Panel could not read it
    chain.lambda_m = 1.3
    assert dict(parse_qsl(loc.search[1:]))["lambda_m"] == "1.3"


def test_the_new_address_is_written_with_the_query_when_the_browser_has_said_its_own():
    """The browser sets href after every new query; given it first, it has nothing to
    send. Until the browser has said where it is, only the query is written."""
    muscle, chain = Muscle(), Chain(lambda_m=1.2)
    loc = Location(pathname="/app", search="", hash="")
    urlstate.write(loc, muscle, chain)
    assert loc.href == "" and "lambda_m=1.2" in loc.search
    with urlstate_edit(loc):
        loc.href = "https://lab.example.org:8443/app" + loc.search
    chain.lambda_m = 0.95
    urlstate.write(loc, muscle, chain)
    assert loc.search.startswith("?lambda_m=0.95&")
    assert loc.href == "https://lab.example.org:8443/app" + loc.search
    # what a client sent as its address is only a hint: nonsense writes the query alone
    for sent in ("http://[::1/app", "javascript:alert(1)", "/app", "x" * 10_000):
        with urlstate_edit(loc):
            loc.href = sent
        chain.lambda_m += 0.01
        urlstate.write(loc, muscle, chain)
        assert loc.href == sent and f"lambda_m={chain.lambda_m}" in loc.search


def urlstate_edit(loc):
    from panel.util import edit_readonly

    return edit_readonly(loc)


def test_a_name_that_reads_like_a_setting_is_told_what_the_setting_is_called():
    # ?n=-3 was ignored without a word (a new user's trial): N is `segments` in a link
    accepted, refusals = urlstate.split_query(
        {"n": "-3", "Lambda_M": "1.2", "chi": "0.1", "unrelated": "x", "lambda_m": "0.9"}
    )
    assert refusals == [
        "n is not a setting of this page (ignored); did you mean segments?",
        "Lambda_M is not a setting of this page (ignored); did you mean lambda_m?",
        "chi is not a setting of this page (ignored); did you mean chi_bm?",
    ]
    assert accepted == {"Muscle": {}, "Chain": {"lambda_m": 0.9}}
    # told at most three times, however many such names a link holds
    many = {("N" + "_" * k): "5" for k in range(50)}
    assert len(urlstate.split_query(many)[1]) == urlstate.MAX_NEAR_NAMES
    assert urlstate.split_query({"n\x00": "5"})[1] == [
        "'n\\x00' is not a setting of this page (ignored); did you mean segments?"
    ]
