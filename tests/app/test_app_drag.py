"""A dragged slider's moves are coalesced while an answer is in work (issue 8, item 5)."""

from manual_executor import ManualExecutor


def test_moves_during_a_run_wait_and_only_the_newest_is_applied(document):
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    pool = ManualExecutor()
    dash = Dashboard(executor=pool)
    pn.Column(*dash.sidebar(), *dash.main()).get_root(document)
    slider = dash.controls.lambda_m.slider
    slider.value = 1.45  # the drag's first move: a run starts at once
    assert dash.chain.lambda_m == 1.45 and len(pool.jobs) == 1
    for lam in (1.40, 1.35, 1.30, 0.85):  # moves while it runs: held, not requested
        slider.value = lam
    assert dash.chain.lambda_m == 1.45 and len(pool.jobs) == 1
    assert dash.scheduler.superseded == 0  # the run in work was not cancelled
    pool.finish(0)  # its answer is shown, then the newest position is applied
    assert dash.verdict == "stable" and dash.current.snapshot.lambda_m == 1.45
    assert dash.chain.lambda_m == 0.85 and len(pool.jobs) == 2
    pool.finish(1)
    assert dash.verdict == "stable" and dash.current.snapshot.lambda_m == 0.85
    assert not dash.scheduler.busy and dash.controls.lambda_m.pending is None
    # with nothing in work a move is applied at once
    slider.value = 1.15
    assert dash.chain.lambda_m == 1.15 and len(pool.jobs) == 3


def _served_like(document, pool):
    """A dashboard whose controls echo a setting with its answer, as served."""
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    dash = Dashboard(executor=pool)
    pn.Column(*dash.sidebar(), *dash.main()).get_root(document)
    dash.echo_with_answer = True
    return dash


def test_an_answer_during_a_drag_leaves_the_handle_where_the_hand_is(document):
    """Served, a control echoes its setting with the answer. An answer to an earlier
    position of a drag must not set the handle back: the release would apply it (seen
    in a browser: a drag released at lambda_M = 0.955 ended at 1.015)."""
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45
    lam.slider.value = 0.85  # the hand moves on while 1.45 is in work
    pool.finish(0)
    assert dash.current.snapshot.lambda_m == 1.45 and lam.box.value == 1.45
    assert lam.slider.value == 0.85  # not pulled back to 1.45
    assert dash.chain.lambda_m == 0.85  # the newest position, requested
    pool.finish(1)
    assert lam.slider.value == lam.box.value == dash.current.snapshot.lambda_m == 0.85


def test_the_echo_of_the_hands_own_value_is_not_sent_back_to_the_handle(document):
    """The hand's 1.0750000000000002 is the model's 1.075 (rounded): echoing it would
    send the handle a change, which, arriving after the hand has moved on, pulls the
    handle back (seen in a browser, 1 drag in 10)."""
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.0750000000000002
    assert dash.chain.lambda_m == 1.075
    pool.finish(0)
    assert lam.box.value == 1.075  # the other widget follows
    assert lam.slider.value == 1.0750000000000002  # no echo to the handle
    lam.box.value = 1.3  # typed: now the handle follows
    pool.finish(1)
    assert lam.slider.value == 1.3
    lam.box.value = 1.075  # typed back to the hand's old value: the handle follows too
    pool.finish(2)
    assert lam.slider.value == 1.075


def _watched_address(dash):
    from panel.io.location import Location

    loc = Location(pathname="/app", search="")
    dash._link_url(loc)
    searches = [loc.search]
    loc.param.watch(lambda e: searches.append(e.new), "search")
    return searches


def _release(slider):
    # what BokehJS sends when the hand lets go (value_throttled is read-only in Python)
    slider.set_from_json("value_throttled", slider.value)


def test_the_address_is_written_at_a_drags_release_only(document):
    """During a drag no answer changes the address: each change is a history entry in
    the browser and a pushState on the page's busiest moments. The release does (the
    answer on screen's), or the answer still in work when it comes; a typed value's
    answer at once."""
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    searches = _watched_address(dash)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45
    lam.slider.value = 1.40  # waits
    pool.finish(0)  # 1.45 shown while 1.40 waits: no new address
    assert dash.current.snapshot.lambda_m == 1.45 and len(searches) == 1
    lam.slider.value = 1.35  # the drag goes on while 1.40 is in work
    pool.finish(1)
    assert len(searches) == 1
    pool.finish(2)  # the drag's last position, shown: the hand is still down
    assert dash.current.snapshot.lambda_m == 1.35 and len(searches) == 1
    _release(lam.slider)  # let go: the address of what is on screen
    assert len(searches) == 2 and "lambda_m=1.35" in searches[-1]
    lam.box.value = 1.2  # typed: its answer writes the address
    pool.finish(3)
    assert len(searches) == 3 and "lambda_m=1.2" in searches[-1]


def test_a_release_while_its_answer_is_in_work_leaves_the_address_to_that_answer(document):
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    searches = _watched_address(dash)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.3
    _release(lam.slider)  # a click on the track: moved and released at once
    assert len(searches) == 1  # nothing written before the answer
    pool.finish(0)
    assert len(searches) == 2 and "lambda_m=1.3" in searches[-1]
    lam.slider.value = 1.25  # a drag: in work
    lam.slider.value = 1.22  # waits
    pool.finish(1)  # shown; 1.22 starts
    lam.slider.value = 1.21  # the hand moves on while 1.22 is in work
    pool.finish(2)  # a drag's answer, the hand still down; 1.21 starts
    assert dash.current.snapshot.lambda_m == 1.22 and len(searches) == 2
    pool.finish(3)
    assert dash.current.snapshot.lambda_m == 1.21 and len(searches) == 2
    lam.slider.value = 1.2  # and lets go while 1.2 is in work
    _release(lam.slider)
    assert len(searches) == 2
    pool.finish(4)
    assert len(searches) == 3 and "lambda_m=1.2" in searches[-1]


def test_a_click_on_the_track_with_a_cached_answer_is_one_message(document):
    """Moved and released in one message, answered from the cache at once: the answer
    writes the address (a second message for the release cost the server 3 ms)."""
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    searches = _watched_address(dash)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.3
    pool.finish(0)
    lam.slider.value = 1.15  # back to the first answer's setting
    pool.finish(1)
    dash.scheduler.executor = None  # answered at once, as from the process's caches
    lam.slider.value = 1.3  # a click on the track...
    assert "lambda_m=1.3" in searches[-1]  # ...whose answer wrote the address
    n = len(searches)
    _release(lam.slider)  # ...and its release, read after: nothing more to write
    assert len(searches) == n


def test_the_release_supersedes_an_answer_in_work_for_an_older_position(document):
    """Let go while the answer to an older position is in work: that answer is stale for
    good, so the newest position is requested at once (the older run stops early) and
    only its answer is shown."""
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45  # in work
    lam.slider.value = 0.85  # waits
    assert len(pool.jobs) == 1 and lam.pending == 0.85
    _release(lam.slider)
    assert lam.pending is None and dash.chain.lambda_m == 0.85  # requested
    assert pool.jobs[0][-1][-1].is_set()  # the older run is asked to stop
    pool.finish(0)  # its answer: not shown; the newest position's run starts
    assert dash.scheduler.superseded == 1 and dash.current.snapshot.lambda_m != 1.45
    assert len(pool.jobs) == 2
    pool.finish(1)
    assert dash.current.snapshot.lambda_m == 0.85 and lam.slider.value == 0.85


class _Timers:
    """A stand-in for the session's loop: call_later's callbacks, run when the test says."""

    def __init__(self):
        self.due = []

    def call_later(self, delay, fn):
        self.due.append((delay, fn))

    def fire(self):
        due, self.due = self.due, []
        for _, fn in due:
            fn()


def test_served_a_drags_answers_are_paced_and_its_release_is_not(document):
    """Served, a drag's next position waits DRAG_PACE_S after an answer is shown: a
    browser drawing in software takes longer to draw an answer than the server takes
    to make the next, and the release's answer queued behind them. The release, a
    typed value and a new drag's first move are applied at once."""
    from muscle_dashboard.dashboard import DRAG_PACE_S

    pool = ManualExecutor()
    dash = _served_like(document, pool)
    timers = dash._loop = _Timers()
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45  # in work
    lam.slider.value = 1.40  # waits
    pool.finish(0)  # shown, the hand still down: 1.40 waits for the pace
    assert len(pool.jobs) == 1 and lam.pending == 1.40
    assert [delay for delay, _ in timers.due].count(DRAG_PACE_S) == 1  # (and the busy timer)
    lam.slider.value = 1.35  # nothing in work, but paced: waits too
    assert len(pool.jobs) == 1 and lam.pending == 1.35
    timers.fire()  # the newest position, once
    assert dash.chain.lambda_m == 1.35 and len(pool.jobs) == 2 and lam.pending is None
    pool.finish(1)
    lam.slider.value = 1.30  # paced
    _release(lam.slider)  # let go: applied at once, without waiting for the timer
    assert dash.chain.lambda_m == 1.30 and len(pool.jobs) == 3
    pool.finish(2)  # the release's answer: not a drag's, nothing paced after it
    timers.fire()  # the earlier pace ends: nothing waits
    assert len(pool.jobs) == 3 and DRAG_PACE_S not in [delay for delay, _ in timers.due]
    lam.slider.value = 1.20  # a new drag's first move: at once
    assert dash.chain.lambda_m == 1.20 and len(pool.jobs) == 4
    pool.finish(3)
    lam.box.value = 1.1  # typed: at once
    assert dash.chain.lambda_m == 1.1 and len(pool.jobs) == 5


def test_a_hand_back_at_the_models_value_drops_the_position_that_waited(document):
    """A drag moves on while 1.45 is in work, then comes back to exactly 1.45: the
    position that waited is not the hand's any more, and must not be applied (it would
    leave the handle at 1.45 and the plots, box and address at 1.40)."""
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45  # in work
    lam.slider.value = 1.40  # waits
    lam.slider.value = 1.45  # back where the model is
    assert lam.pending is None
    pool.finish(0)
    assert len(pool.jobs) == 1 and dash.chain.lambda_m == 1.45
    assert dash.current.snapshot.lambda_m == 1.45


def test_a_drag_whose_release_never_comes_ends_when_the_hand_rests(document, monkeypatch):
    """BokehJS sends value_throttled only when it changes: a drag released where the
    previous release was sends nothing. After DRAG_IDLE_S without a move the drag has
    ended (its answers are not paced, the address is written)."""
    from muscle_dashboard import controls

    clock = [100.0]
    monkeypatch.setattr(controls.time, "monotonic", lambda: clock[0])
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    timers = dash._loop = _Timers()
    searches = _watched_address(dash)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45
    lam.slider.value = 1.40  # waits
    pool.finish(0)  # shown during the drag: paced
    timers.fire()  # the pace ends: 1.40 requested; the hand still down (a moment ago)
    pool.finish(1)  # 1.40 shown, the drag's last position; no release comes
    assert dash.current.snapshot.lambda_m == 1.40 and len(searches) == 1
    assert lam.dragging
    clock[0] += controls.DRAG_IDLE_S / 2
    assert lam.dragging  # a hand holding still for a moment is still dragging
    clock[0] += controls.DRAG_IDLE_S
    assert not lam.dragging and not dash.controls.dragging()
    timers.fire()  # the rest check after the last answer: the address of what is shown
    assert len(searches) == 2 and "lambda_m=1.4" in searches[-1]
    lam.slider.value = 1.2  # a later move is a new drag's first: at once
    assert dash.chain.lambda_m == 1.2 and len(pool.jobs) == 3


def test_an_older_pace_leaves_a_newer_one_alone(document):
    """Each answer of a drag starts its own pace; the timer of an earlier one, firing
    late, must not end the newer pace early."""
    from muscle_dashboard.dashboard import DRAG_PACE_S

    pool = ManualExecutor()
    dash = _served_like(document, pool)
    timers = dash._loop = _Timers()
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45
    lam.slider.value = 1.40
    pool.finish(0)  # pace 1
    old = [fn for delay, fn in timers.due if delay == DRAG_PACE_S]
    lam.slider.value = 1.35
    dash._paced(dash._paces)  # pace 1 ends: 1.35 requested
    pool.finish(1)  # pace 2 begins
    lam.slider.value = 1.30  # waits for pace 2
    for fn in old:
        fn()  # pace 1's timer, late
    assert lam.pending == 1.30 and len(pool.jobs) == 2  # still paced
