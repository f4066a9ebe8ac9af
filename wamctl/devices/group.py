"""Several pucks addressed through one CAN group (group 4 = arm, group 5 = hand).

A group GET is one frame; every member answers on its own (spec §2.1), so the replies are
collected by source with one deadline. Members must agree on the property ids the group
uses (libbarrett ``PuckGroup::verifyProperty``); :meth:`PuckGroup.verify` checks that.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from wamctl.bus import Dispatcher
from wamctl.devices.puck import DEFAULT_GET_RETRIES, DEFAULT_GET_TIMEOUT, Puck, reply_matcher
from wamctl.errors import ConfigurationError, ProtocolError, PuckTimeoutError
from wamctl.puck import codec
from wamctl.puck.ids import HOST_ID, Group, can_id
from wamctl.puck.properties import Property

__all__ = ["PuckGroup"]


class PuckGroup:
    """Pucks that share a broadcast group.

    Parameters
    ----------
    group : int
        The CAN group the members listen to (4 for the arm, 5 for the hand).
    pucks : sequence of Puck
        The members, in the order results are returned.
    """

    def __init__(self, group: int, pucks: Sequence[Puck]):
        if not pucks:
            raise ConfigurationError(f"group {group} needs at least one puck")
        self.group = int(group)
        self.pucks: tuple[Puck, ...] = tuple(pucks)
        self.dispatcher: Dispatcher = self.pucks[0].dispatcher
        self.ids: tuple[int, ...] = tuple(p.id for p in self.pucks)

    def __len__(self) -> int:
        return len(self.pucks)

    def __iter__(self):
        return iter(self.pucks)

    def prop(self, name: str) -> Property:
        """The property all members share (raises ProtocolError if their tables disagree)."""
        first = self.pucks[0].prop(name)
        for p in self.pucks[1:]:
            other = p.prop(name)
            if other.id != first.id:
                raise ProtocolError(
                    f"pucks have incompatible property lists: {name} is id {first.id} on puck "
                    f"{self.pucks[0].id} but {other.id} on puck {p.id}"
                )
        return first

    def verify(self, names: Iterable[str]) -> None:
        """Check every name has the same id on every member (spec §3.1)."""
        for name in names:
            self.prop(name)

    def get(self, name: str, timeout: float = DEFAULT_GET_TIMEOUT,
            retries: int = DEFAULT_GET_RETRIES) -> dict[int, int]:
        """One group GET; returns ``{puck id: value}`` for every member.

        Missing replies are asked again (one group GET per retry, keeping what arrived).

        Raises
        ------
        PuckTimeoutError
            If some member never answered; the message names it.
        """
        p = self.prop(name)
        msg = codec.make_get(self.group, p.id, group=True)
        positional = p.id == codec.PROP_P
        fb = int(Group.MOTOR_POSITION if positional else Group.OTHER)
        match = None if positional else reply_matcher(p.id)
        values: dict[int, int] = {}
        for _attempt in range(max(0, int(retries)) + 1):
            keys = [(i, fb) for i in self.ids if i not in values]
            frames = self.dispatcher.request(msg, keys, timeout, match=match, partial=True)
            for (src, _g), frame in frames.items():
                data = bytes(frame.data)
                if positional:
                    v = codec.decode_position(data)
                    values[src] = v[0] if isinstance(v, tuple) else v
                else:
                    values[src] = codec.decode_reply(data, p.id)
            if len(values) == len(self.ids):
                return {i: values[i] for i in self.ids}
        missing = [i for i in self.ids if i not in values]
        raise PuckTimeoutError(
            f"group {self.group} GET {p.name}: no reply from puck(s) {missing} "
            f"in {retries + 1} attempt(s) of {timeout * 1e3:.0f} ms",
            puck=missing[0] if len(missing) == 1 else None,
            prop=p.name,
        )

    def set(self, name: str, value: int, *, blocking: bool = False,
            timeout: float = DEFAULT_GET_TIMEOUT) -> None:
        """One group SET (not acknowledged); ``blocking`` follows it with GET STAT to the group."""
        p = self.prop(name)
        frame = self.pucks[0].make_set(p, value)  # checks the width
        frame.arbitration_id = can_id(HOST_ID, self.group, group=True)
        self.dispatcher.send(frame)
        if blocking:
            self.get("STAT", timeout=timeout)

    def __repr__(self) -> str:
        return f"PuckGroup(group={self.group}, ids={list(self.ids)})"
