"""The cell bus: one message-bus interface (:class:`Bus`), an in-process implementation (the
default) and a Zenoh one for nodes as processes, typed messages and the keys of a cell
(``hatp/<cell>/...``, listed in :mod:`hatp.transport.keys`), and for several computers
authentication and access control per key (:mod:`hatp.transport.security`)."""

from hatp.transport.bus import Bus, Subscription, TransportError, on_loop
from hatp.transport.inproc import InProcBus
from hatp.transport.keys import CellKeys, key_matches
from hatp.transport.messages import MessageError, decode, encode

__all__ = [
    "Bus",
    "CellKeys",
    "InProcBus",
    "MessageError",
    "Subscription",
    "TransportError",
    "decode",
    "encode",
    "key_matches",
    "on_loop",
]
