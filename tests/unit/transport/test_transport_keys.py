"""Key expressions: the stable layout of DESIGN.md, and names that cannot escape their chunk."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd_daemon.errors import ConfigError
from lfd_daemon.transport.keys import Keys, check_chunk


def test_default_keys_are_design_md() -> None:
    k = Keys()
    assert k.target == "lfd/panda/target"
    assert k.state == "lfd/panda/state"
    assert k.cmd("reset") == "lfd/panda/cmd/reset"
    assert k.event("voice") == "lfd/events/voice"
    assert k.skill("reach") == "lfd/skills/reach"
    assert k.health("sim") == "lfd/health/sim"


def test_prefix_and_robot_are_configurable() -> None:
    k = Keys("lab/cell2", "fr3")
    assert k.target == "lab/cell2/fr3/target"
    assert k.health("sim") == "lab/cell2/health/sim"


@pytest.mark.parametrize("name", ["", "a/b", "*", "**", "pa$nda", "a#b", "a?b", "pan da", "/"])
def test_robot_must_be_one_chunk(name: str) -> None:
    with pytest.raises(ConfigError, match="robot name"):
        Keys("lfd", name)


@pytest.mark.parametrize("prefix", ["", "/lfd", "lfd/", "a//b", "lfd/*", "l$"])
def test_bad_prefixes_are_refused(prefix: str) -> None:
    with pytest.raises(ConfigError, match="zenoh.prefix"):
        Keys(prefix, "panda")


def test_verbs_and_names_are_checked_too() -> None:
    with pytest.raises(ConfigError, match="command verb"):
        Keys().cmd("reset/**")
    with pytest.raises(ConfigError, match="skill name"):
        Keys().skill("*")
    assert check_chunk("panda_2-left") == "panda_2-left"


_chunk_chars = st.characters(blacklist_characters="/*$#?", blacklist_categories=("Zs", "Cc"))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.text(_chunk_chars, min_size=1, max_size=8), min_size=1, max_size=3),
       st.text(_chunk_chars, min_size=1, max_size=12))
def test_valid_names_stay_in_their_chunks(prefix: list[str], robot: str) -> None:
    if any(c.isspace() for c in robot + "".join(prefix)):
        return
    k = Keys("/".join(prefix), robot)
    assert k.target.split("/") == [*prefix, robot, "target"]
    assert k.state.split("/") == [*prefix, robot, "state"]
    assert k.health("sim").split("/") == [*prefix, "health", "sim"]


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=6), st.sampled_from(sorted("/*$#?") + [" ", "\t", "\n"]),
       st.text(max_size=6))
def test_any_name_with_a_separator_wildcard_or_space_is_refused(a: str, bad: str, b: str) -> None:
    with pytest.raises(ConfigError):
        Keys("lfd", a + bad + b)
