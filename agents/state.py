"""The four states of the robots' finite-state machine (Fig. 2c of the paper)."""

from enum import IntEnum


class State(IntEnum):
    """FSM states of §2.1-2.4. The value is the paper's index (s1..s4)."""

    COVER = 1  #: s1, §2.1: spread uniformly over the working area
    ENGAGE = 2  #: s2, §2.2: move to intercept one engaged item
    UNLOAD = 3  #: s3, §2.3: carry the picked item to the unload area
    RETURN = 4  #: s4, §2.4: go back to the working area through the inlet corridor

    @property
    def label(self) -> str:
        return f"s{self.value}"


#: The transitions of Fig. 2c; no other transition ever happens.
TRANSITIONS = frozenset({
    (State.COVER, State.ENGAGE),
    (State.ENGAGE, State.COVER),
    (State.ENGAGE, State.UNLOAD),
    (State.UNLOAD, State.RETURN),
    (State.RETURN, State.COVER),
})
