"""The keys of a session's edits, with undo and redo interleaved with the edits' own.

Keys belong to an edit: the edit at a position of a shape's stack. Setting keys is an action
like pushing an edit: undo takes back whichever of the two came last. Each key action
remembers how many edits the session had then; it is the newest action exactly while the
session has that many again (an edit made after it raised the count; undoing that edit
lowers it back).
"""

from __future__ import annotations

from .edits.keys import Keys


class KeyTable:
    """Keys per shape and edit position, and the undo/redo logs of key actions."""

    def __init__(self, shapes):
        self.keys: dict[str, dict[int, Keys]] = {s: {} for s in shapes}
        self._undo: list[tuple] = []  # (edit count then, shape, index, before, after)
        self._redo: list[tuple] = []

    def of(self, shape: str) -> dict[int, Keys]:
        return self.keys[shape]

    def set(self, shape: str, index: int, keys: Keys, edit_count: int) -> None:
        """Replace one edit's keys (an undoable action; clears what could be redone)."""
        before = self.keys[shape].get(index, Keys())
        self._put(shape, index, keys)
        self._undo.append((edit_count, shape, index, before, keys))
        self._redo.clear()

    def _put(self, shape: str, index: int, keys: Keys) -> None:
        if keys:
            self.keys[shape][index] = keys
        else:
            self.keys[shape].pop(index, None)

    def newest_to_undo(self, edit_count: int) -> bool:
        """Whether the newest action is a key action (see the module notes)."""
        return bool(self._undo) and self._undo[-1][0] == edit_count

    def newest_to_redo(self, edit_count: int) -> bool:
        return bool(self._redo) and self._redo[-1][0] == edit_count

    def undo(self) -> tuple[str, int]:
        """Take back the newest key action; returns its (shape, edit position)."""
        entry = self._undo.pop()
        _, shape, index, before, _ = entry
        self._put(shape, index, before)
        self._redo.append(entry)
        return shape, index

    def redo(self) -> tuple[str, int]:
        entry = self._redo.pop()
        _, shape, index, _, after = entry
        self._put(shape, index, after)
        self._undo.append(entry)
        return shape, index

    def edit_pushed(self, shape: str, index: int) -> None:
        """A new edit at ``index`` of ``shape``: keys of edits undone there are gone for good."""
        for i in [i for i in self.keys[shape] if i >= index]:
            del self.keys[shape][i]
        self._redo.clear()

    def replace_all(self, keys: dict[str, dict[int, Keys]]) -> None:
        """New keys for every shape (an edit file loaded): no key action to undo."""
        self.keys = {s: dict(keys.get(s, {})) for s in self.keys}
        self._undo.clear()
        self._redo.clear()
