"""Hold a page's changes so they reach the browser as one message, without losing any.

Panel's ``hold`` sends what changed inside it as one PATCH-DOC. Panel 1.9.4 drops the
changes of a hold that ends before Panel has handled the page's ``document_ready``:
it assumes the browser has not pulled the document yet. But the browser pulls it when
its websocket opens and announces ``document_ready`` only once it has built the views,
and with ``--num-threads`` Panel handles the announcement on its thread pool, later
still. A change in that window never reached the page: a link's first answer (the page
said "Computing these settings…" for good), a click's answer
(docs/upstream-panel-hold-before-ready.md). Until then Bokeh's own ``Document.hold``
is used: one message per change, none dropped (none sent before the pull: the pull
serialises the whole document).
"""

from __future__ import annotations

import weakref
from collections.abc import Iterator
from contextlib import contextmanager

import panel as pn
from bokeh.document import Document

#: documents whose document_ready Panel has begun to handle (its hold sends from then)
_READY: weakref.WeakSet[Document] = weakref.WeakSet()


def track(doc: Document) -> None:
    """Note when Panel has handled ``doc``'s document_ready. Call while building the page
    (``pn.state.curdoc`` is ``doc``)."""
    ref = weakref.ref(doc)

    def ready() -> None:
        # Panel runs onload callbacks after it has marked the document connected
        loaded = ref()
        if loaded is not None:
            _READY.add(loaded)

    pn.state.onload(ready)


@contextmanager
def held(doc: Document | None) -> Iterator[None]:
    """Everything changed inside goes to the browser together, and nothing is lost."""
    if doc is None:
        yield
    elif doc in _READY:
        with pn.io.hold(doc):
            yield
    elif doc.callbacks.hold_value:
        yield  # an outer hold sends it
    else:
        doc.hold("combine")
        try:
            yield
        finally:
            doc.unhold()


@contextmanager
def unseen(doc: Document | None) -> Iterator[None]:
    """Changes that no browser can have seen: made by a page's first build while it holds
    the document's lock (Dashboard.in_turns), so before any pull, which carries them.
    Panel's hold does not send them before document_ready, saving the build's second
    serialisation (some 70 kB, 11-15 ms of a page open) for a client whose websocket has
    opened; once the page is ready (a test's page), they are sent as :func:`held` does."""
    if doc is None:
        yield
    else:
        with pn.io.hold(doc):
            yield
