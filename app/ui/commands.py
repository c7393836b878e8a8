"""Undo commands: every edit of the project is one :class:`ProjectCommand` on the window's QUndoStack.

A command holds the project before and after (projects are immutable, so
this is cheap and exact). Commands with the same merge key (the moves of
one drag, the steps of one slider) merge into one undo step.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from PySide6.QtGui import QUndoCommand

from app.model.project import Project

_MERGE_IDS: dict[Hashable, int] = {}


def merge_id(key: Hashable | None) -> int:
    """The QUndoCommand id of a merge key (-1: never merges)."""
    if key is None:
        return -1
    return _MERGE_IDS.setdefault(key, len(_MERGE_IDS) + 1)


class ProjectCommand(QUndoCommand):
    """Replace the project ``before`` by ``after``; ``apply`` shows a project in the window."""

    def __init__(self, apply: Callable[[Project], None], before: Project, after: Project, text: str,
                 merge_key: Hashable | None = None) -> None:
        super().__init__(text)
        self.apply, self.before, self.after, self.merge_key = apply, before, after, merge_key

    def id(self) -> int:  # noqa: A003 - Qt's name
        return merge_id(self.merge_key)

    def mergeWith(self, other: QUndoCommand) -> bool:  # noqa: N802 - Qt's name
        if not isinstance(other, ProjectCommand) or other.merge_key != self.merge_key or self.merge_key is None:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        self.apply(self.after)

    def undo(self) -> None:
        self.apply(self.before)
