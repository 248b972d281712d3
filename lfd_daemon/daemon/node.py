"""The daemon's Zenoh node (shell): health, events, the learned skills, and the robot link.

- `<prefix>/health/daemon`: a liveliness token while the daemon runs, and a health JSON put;
- `<prefix>/events/<kind>`: one JSON put per voice event, segment and skill update;
- `<prefix>/skills/<name>`: queryable; each learned skill as `skills.json` records it. The
  reply comes from a snapshot the loop replaces after each skill update, so Zenoh's thread
  never reads a model the loop is changing. A query is a bare key: one with a payload,
  parameters or an attachment is answered with an error reply and counted as rejected
  (`queries_rejected` in health), never raised in Zenoh's thread.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from lfd_daemon.config import ZenohConfig
from lfd_daemon.contracts import EventKind, Health, to_json
from lfd_daemon.messages import RobotState
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import RobotLink, wait_alive
from lfd_daemon.transport.session import open_session, session_config

log = logging.getLogger(__name__)

NODE = "daemon"


class DaemonNode:
    """One peer session; `link` is the robot's link when the mode teleoperates."""

    def __init__(self, zc: ZenohConfig, keys: Keys, *, teleop: bool,
                 on_state: Callable[[RobotState, float], None] | None = None) -> None:
        self.keys = keys
        self.session = open_session(session_config(zc, "node"))
        self._skills: dict[str, Any] = {}  # skill name → its JSON-ready dict
        self._encoded: tuple[dict[str, Any], dict[str, bytes]] = ({}, {})  # for which, what
        self._query_lock = threading.Lock()  # Zenoh may answer queries on several threads
        self.queries_answered = 0
        self.queries_rejected = 0
        self._event_pubs: dict[str, zenoh.Publisher] = {}
        self._health_pub = self.session.declare_publisher(keys.health(NODE))
        self._token = self.session.liveliness().declare_token(keys.health(NODE))
        self._queryable = self.session.declare_queryable(f"{keys.prefix}/skills/*",
                                                         self._on_skills_query)
        self.link = RobotLink(self.session, keys, on_state) if teleop else None

    def wait_for_sim(self, timeout_s: float) -> bool:
        """Whether the sim's liveliness token shows up within `timeout_s` (logged if not)."""
        if wait_alive(self.session, self.keys, "sim", timeout_s):
            return True
        log.warning("no sim on %s within %g s; sending targets anyway (its deadman holds "
                    "until they arrive)", self.keys.health("sim"), timeout_s)
        return False

    def event(self, kind: EventKind, record: dict[str, Any]) -> None:
        pub = self._event_pubs.get(kind)
        if pub is None:
            pub = self._event_pubs[kind] = self.session.declare_publisher(self.keys.event(kind))
        pub.put(json.dumps(record))

    def health(self, health: Health) -> None:
        """Publish `health` with this node's query counts."""
        with self._query_lock:
            health = dataclasses.replace(health, queries_answered=self.queries_answered,
                                         queries_rejected=self.queries_rejected)
        self._health_pub.put(json.dumps(to_json(health)))

    def set_skills(self, skills: dict[str, Any]) -> None:
        """Replace what the queryable answers: skill name → its JSON-ready dict (a snapshot,
        not changed afterwards). Encoded at the first query, on Zenoh's thread: a release
        on the live loop does not pay for it (8-15 ms of JSON)."""
        self._skills = skills

    def _payloads(self) -> dict[str, bytes]:
        """The newest snapshot's payloads, encoded once (under the query lock)."""
        snapshot = self._skills  # replaced whole, never changed in place
        if self._encoded[0] is not snapshot:
            self._encoded = (snapshot, {name: json.dumps(d).encode()
                                        for name, d in snapshot.items()})
        return self._encoded[1]

    def _on_skills_query(self, query: zenoh.Query) -> None:
        reason = _query_fault(query)
        with self._query_lock:
            if reason is None:
                self.queries_answered += 1
                payloads = self._payloads()
            else:
                self.queries_rejected += 1
        if reason is not None:
            query.reply_err(json.dumps({"error": reason}))
            return
        for name, payload in payloads.items():
            key = self.keys.skill(name)
            if zenoh.KeyExpr(key).intersects(query.key_expr):
                query.reply(key, payload)

    def close(self) -> None:
        """Leave in reverse order: the token goes last but the session, so `health` ends."""
        if self.link is not None:
            self.link.close()
        self._queryable.undeclare()
        for pub in self._event_pubs.values():
            pub.undeclare()
        self._health_pub.undeclare()
        self._token.undeclare()
        self.session.close()


def _query_fault(query: zenoh.Query) -> str | None:
    """Why a skills query is refused (None: it is a bare key, answered)."""
    if query.payload is not None and len(query.payload.to_bytes()):
        return "a skills query takes no payload"
    if str(query.parameters):
        return "a skills query takes no parameters"
    if query.attachment is not None:
        return "a skills query takes no attachment"
    return None
