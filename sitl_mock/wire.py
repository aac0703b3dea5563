"""The MAVLink wire: pymavlink's MAVLink2 ardupilotmega dialect (which includes common).

Importing the generated v20 dialect directly (rather than through ``mavutil``) makes the mock
speak MAVLink2 whatever ``MAVLINK20`` says in the environment.
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
MAVLinkMessage = mavlink.MAVLink_message


class _Sink:
    """File-like object that pymavlink writes one packed frame to per ``send``."""

    def __init__(self, write: Callable[[bytes], None]) -> None:
        self.write = write


def encoder(sysid: int, compid: int, write: Callable[[bytes], None]) -> mavlink.MAVLink:
    """A MAVLink2 encoder for one (system, component) on one channel: its own sequence numbers."""
    return mavlink.MAVLink(_Sink(write), srcSystem=sysid, srcComponent=compid)


def parser() -> mavlink.MAVLink:
    """A parser that turns bad frames into ``MAVLink_bad_data`` instead of raising."""
    p = mavlink.MAVLink(None, srcSystem=0, srcComponent=0)
    p.robust_parsing = True
    return p
