"""A contained fix for Panel 1.9.4: a message queued during another's write was never sent.

Panel writes a hold's changes as one message. When the websocket is busy, it queues the
message (``schedule_write_events``) and a task writes the queue (``_dispatch_msgs``).
That task writes, *awaits* the writes, and then clears the document's write block. A
message queued during that await sets the block and starts its own task, which runs after
the block is cleared and returns at once: the message stays in the queue until some
later write of the same page. On the lab command that was a click's whole answer (its
status, plots and address): the page showed nothing until the next move. Light clients, ten
pages opened at once, each clicking a track right after document_ready (four runs of
40-60 clicks, benchmarks' harness): 16 of 200 clicks unanswered within 10 s without
this, none of 200 with it. A server log showed each lost answer queued while the
page's previous message was being written.

:func:`dispatch_msgs` runs Panel's task, then writes what was queued meanwhile. It is put
in place only on the Panel versions it was checked on (:data:`CHECKED`); on any other, or
with ``MUSCLE_DASHBOARD_PANEL_FIXES=0``, Panel is left as it is. The upstream report:
docs/upstream-panel-stranded-writes.md. tests/app/test_app_panel_fixes.py reproduces the
race with Panel's own functions.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import panel
import panel.io.document as panel_document

__all__ = ["CHECKED", "ORIGINAL", "dispatch_msgs", "install", "installed", "uninstall"]

log = logging.getLogger(__name__)

#: the Panel versions whose ``_dispatch_msgs`` this was checked against
CHECKED = ("1.9.4",)
ORIGINAL = panel_document._dispatch_msgs


def _queued(doc: Any) -> bool:
    return any(panel_document._WRITE_MSGS.get(doc, {}).values())


async def dispatch_msgs(doc: Any) -> None:
    """Panel's ``_dispatch_msgs``, then the messages queued while it awaited its writes."""
    await ORIGINAL(doc)
    # the block gone but messages queued: their own task found no block and returned
    while doc not in panel_document._WRITE_BLOCK and _queued(doc):
        panel_document._WRITE_BLOCK[doc] = True
        await ORIGINAL(doc)


def installed() -> bool:
    return panel_document._dispatch_msgs is dispatch_msgs


def install() -> bool:
    """Put :func:`dispatch_msgs` in Panel's place if this Panel is one it was checked on.
    Returns whether it is in use."""
    if installed():
        return True
    if os.environ.get("MUSCLE_DASHBOARD_PANEL_FIXES", "1").strip() == "0":
        return False
    if panel.__version__ not in CHECKED:
        log.warning(
            "panel %s: its queued websocket writes are left as they are (the fix was "
            "checked on %s); an answer may wait for the next one",
            panel.__version__,
            ", ".join(CHECKED),
        )
        return False
    panel_document._dispatch_msgs = dispatch_msgs
    return True


def uninstall() -> None:
    """Panel's own task again (for tests)."""
    panel_document._dispatch_msgs = ORIGINAL
