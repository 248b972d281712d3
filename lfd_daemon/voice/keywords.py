"""Keywords: events (grasp, release) and the spoken forms that trigger them, in one language."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass


def normalize(text: str) -> str:
    """Lower case, single spaces: how spoken forms and recognised text are compared."""
    return " ".join(text.lower().split())


@dataclass(frozen=True)
class KeywordSet:
    """Spoken form → event name, e.g. {"grab": "grasp", "let go": "release"}."""

    forms: Mapping[str, str]
    language: str

    @classmethod
    def from_map(
        cls, keywords: Mapping[str, Mapping[str, Sequence[str]]], language: str
    ) -> KeywordSet:
        """`keywords[language][event]` lists the event's spoken forms."""
        if language not in keywords:
            valid = ", ".join(sorted(keywords)) or "none"
            raise ValueError(f"no keywords for language {language!r} (configured: {valid})")
        forms: dict[str, str] = {}
        for event, spoken in keywords[language].items():
            for s in spoken:
                f = normalize(s)
                if not f:
                    raise ValueError(f"empty spoken form for event {event!r}")
                if forms.get(f, event) != event:
                    raise ValueError(f"spoken form {f!r} is in both {forms[f]!r} and {event!r}")
                forms[f] = event
        if not forms:
            raise ValueError(f"no spoken forms for language {language!r}")
        return cls(forms, language)

    @property
    def events(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self.forms.values()))

    def restricted(self, forms: Sequence[str]) -> KeywordSet:
        """The same set keeping only `forms` (those an engine can actually hear)."""
        return KeywordSet({f: self.forms[f] for f in forms}, self.language)

    def event_for(self, word: str) -> str | None:
        """An event named directly or by one of its spoken forms (transcripts use either)."""
        w = normalize(word)
        if w in self.events:
            return w
        return self.forms.get(w)

    def find(self, words: Sequence[str]) -> list[tuple[int, int, str]]:
        """(first, last + 1, form) of every spoken form in a word sequence, longest first."""
        toks = [normalize(w) for w in words]
        by_len = sorted(self.forms, key=lambda f: -len(f.split()))
        found, i = [], 0
        while i < len(toks):
            for f in by_len:
                n = len(f.split())
                if " ".join(toks[i : i + n]) == f:
                    found.append((i, i + n, f))
                    i += n
                    break
            else:
                i += 1
        return found
