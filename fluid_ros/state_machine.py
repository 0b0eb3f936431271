"""A state machine given by its transition table: (state, event) → next state.

The one mechanism behind the loop's start-up and shutdown (graph/startup.py) and the
pump supervisor's lifecycle driving (pump/supervision.py): each writes its states and
events as enums and its table as a dict, so the table in msg_docs is the code's, and a
pair the table does not list changes nothing (it is kept in the history, for the record).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, Mapping, TypeVar

S = TypeVar('S')
E = TypeVar('E')


@dataclass
class StateMachine(Generic[S, E]):
    """A state and its table.

    Parameters
    ----------
    table : mapping
        ``(state, event) → next state``; a state that no pair leaves is terminal.
    state : S
        The initial state.
    """

    table: Mapping[tuple[S, E], S]
    state: S
    history: list[tuple[S, E, S]] = field(default_factory=list)

    def fire(self, event: E) -> S | None:
        """Apply ``event``: the state it leads to, or None.

        A self-transition returns the same state; a pair the table does not list returns
        None and changes nothing.
        """
        nxt = self.table.get((self.state, event))
        self.history.append((self.state, event, self.state if nxt is None else nxt))
        if nxt is not None:
            self.state = nxt
        return nxt

    @property
    def terminal(self) -> bool:
        """Whether no pair of the table leaves the current state."""
        return not any(s == self.state for s, _ in self.table)
