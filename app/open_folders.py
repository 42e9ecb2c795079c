"""Which folders each browser shows open (issue 19: send plot data only to charts that are visible).

viser's folders keep their open/closed state in the page (``client/src/components/Folder.tsx``, a
``useDisclosure``) and tell the server nothing. The page script (:mod:`app.page_script`) reports it: it types the
JSON list of the labels of the folders that are open *and* on screen (their header is laid out: not inside a closed
folder or a hidden tab) into one text control, which it hides. This module keeps each browser's last report and
answers :meth:`OpenFolders.is_open` for the union of the connected browsers (data are sent to every browser).

Until a browser has reported (no page script has run yet, e.g. a test without a browser) every folder counts as
open, so every plot is drawn as before.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from typing import Any

import viser

REPORT_LABEL = "open folders (page report)"
"""The hidden text control's label; the page script finds its input by it (:data:`app.page_script`)."""
MAX_REPORT_CHARS = 4000
"""A longer report is not one the page script writes (≈ 60 folder labels): it is ignored."""


class OpenFolders:
    """The open folders per browser, from the page script's reports; ``on_open`` runs (in viser's thread) after a
    report that opened a folder no browser had open."""

    def __init__(self, server: viser.ViserServer, on_open: Callable[[], None]) -> None:
        self._lock = threading.Lock()
        self._by_client: dict[int, frozenset[str]] = {}
        self._on_open = on_open
        self.handle = server.gui.add_text(REPORT_LABEL, initial_value="",
                                          hint="written by the page script; hidden on the page")
        self.handle.on_update(self._report)
        server.on_client_disconnect(lambda client: self._forget(client.client_id))

    def is_open(self, label: str) -> bool:
        """True if some connected browser shows folder ``label`` open, or no browser has reported yet."""
        with self._lock:
            return not self._by_client or any(label in labels for labels in self._by_client.values())

    def _report(self, event: Any) -> None:
        labels = parse_report(str(self.handle.value))
        if labels is None or event.client is None:
            return
        with self._lock:
            before = set().union(*self._by_client.values()) if self._by_client else None
            self._by_client[event.client.client_id] = labels
        if before is None or labels - before:
            self._on_open()

    def _forget(self, client_id: int) -> None:
        with self._lock:
            self._by_client.pop(client_id, None)


def parse_report(text: str) -> frozenset[str] | None:
    """The labels of a report (a JSON list of strings); None for anything else (ignored, never an error: only the
    page script writes it)."""
    if len(text) > MAX_REPORT_CHARS:
        return None
    try:
        labels = json.loads(text)
    except ValueError:
        return None
    if not isinstance(labels, list) or not all(isinstance(label, str) for label in labels):
        return None
    return frozenset(labels)
