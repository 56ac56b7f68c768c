"""One small generic registry, used for tasks, reward terms and randomisation terms."""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from legged_thermal.errors import InputError

T = TypeVar("T")


class RegistryError(InputError, KeyError):
    """An unknown or duplicate name in a :class:`Registry`."""

    def __str__(self) -> str:  # KeyError would print the message with quotes around it
        return str(self.args[0])


def closest(name: str, options: list[str]) -> str:
    """A ' (did you mean ...?)' hint for a misspelled ``name``, or an empty string."""
    match = difflib.get_close_matches(name, options, n=1, cutoff=0.5)
    return f" (did you mean '{match[0]}'?)" if match else ""


class Registry(Generic[T]):
    """Names mapped to objects of one kind, e.g. ``REWARD_TERMS = Registry("reward term")``.

    Registering a name twice is an error; looking up an unknown name is an error that lists what is
    registered and suggests the closest match.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, T] = {}

    def add(self, name: str, item: T) -> T:
        """Register ``item`` under ``name`` and return it."""
        if name in self._items:
            raise RegistryError(f"{self.kind} '{name}' is already registered (by {self._items[name]!r})")
        self._items[name] = item
        return item

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator form of :meth:`add`."""
        return lambda item: self.add(name, item)

    def get(self, name: str) -> T:
        """The object registered under ``name``."""
        try:
            return self._items[name]
        except KeyError:
            raise RegistryError(self.unknown_message(name)) from None

    def unknown_message(self, name: str) -> str:
        """The error message for an unknown ``name``: the closest match and every registered name."""
        return (
            f"unknown {self.kind} '{name}'{closest(name, self.names())}; "
            f"registered: {', '.join(self.names()) or '(none)'}"
        )

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)
