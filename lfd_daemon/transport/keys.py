"""The stable Zenoh key expressions (DESIGN.md, Zenoh), built from a validated prefix and robot.

A name that is spliced into a key must be exactly one chunk: a '/' would move it to another
key, and '*', '$', '#', '?' would turn a put into a wildcard or a selector.
"""

from __future__ import annotations

from dataclasses import dataclass

from lfd_daemon.errors import ConfigError

_FORBIDDEN = frozenset("/*$#?")


def check_chunk(name: str, what: str = "name") -> str:
    """Return `name` if it is one key chunk, else raise ConfigError saying why."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{what} {name!r}: must be a non-empty string")
    bad = sorted(_FORBIDDEN.intersection(name))
    if bad:
        raise ConfigError(f"{what} {name!r}: must be one key chunk, without {' '.join(bad)}")
    if any(c.isspace() for c in name):
        raise ConfigError(f"{what} {name!r}: must not contain whitespace")
    return name


def check_prefix(prefix: str) -> str:
    """A prefix is one or more chunks joined by '/' (no leading, trailing or double '/')."""
    if not isinstance(prefix, str) or not prefix:
        raise ConfigError(f"zenoh.prefix {prefix!r}: must be a non-empty string")
    for chunk in prefix.split("/"):
        check_chunk(chunk, f"zenoh.prefix {prefix!r} chunk")
    return prefix


@dataclass(frozen=True)
class Keys:
    """All keys for one robot under one prefix; construction validates both."""

    prefix: str = "lfd"
    robot: str = "panda"

    def __post_init__(self) -> None:
        check_prefix(self.prefix)
        check_chunk(self.robot, "robot name")

    @property
    def target(self) -> str:
        return f"{self.prefix}/{self.robot}/target"

    @property
    def state(self) -> str:
        return f"{self.prefix}/{self.robot}/state"

    def cmd(self, verb: str) -> str:
        return f"{self.prefix}/{self.robot}/cmd/{check_chunk(verb, 'command verb')}"

    def event(self, kind: str) -> str:
        return f"{self.prefix}/events/{check_chunk(kind, 'event kind')}"

    def skill(self, name: str) -> str:
        return f"{self.prefix}/skills/{check_chunk(name, 'skill name')}"

    def health(self, node: str) -> str:
        return f"{self.prefix}/health/{check_chunk(node, 'node name')}"
