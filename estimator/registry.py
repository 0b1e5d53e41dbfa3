"""Estimators by name, so scenario runners and scripts select them as settings.

    @register("my_estimator", tags=("imu", "camera"))
    class MyEstimator(Estimator): ...

    est = make("my_estimator", window=30)      # keyword arguments go to the class or factory
    names()                                     # every registered name, in registration order

`register(name, factory)` is the call form (for a factory function or a class defined elsewhere).
A name is registered once: registering it again raises ConfigError, as does an unknown name in
`make` (with the closest known names suggested).
"""

from __future__ import annotations

import difflib
import inspect
import re
from dataclasses import dataclass
from typing import Callable

from sim.errors import ConfigError

from estimator.interface import Estimator

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class Entry:
    name: str
    factory: Callable[..., Estimator]
    tags: tuple[str, ...]


_REGISTRY: dict[str, Entry] = {}


def register(name: str, factory: Callable[..., Estimator] | None = None, tags: tuple[str, ...] = ()):
    """Register `factory` (an Estimator subclass or a function returning an Estimator) as `name`;
    without `factory`, a decorator. Names are lower-case identifiers."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(f"estimator name {name!r}: use a lower-case identifier (letters, digits, _)")
    if isinstance(tags, str) or not all(isinstance(t, str) for t in tags):
        raise ConfigError(f"estimator '{name}': tags={tags!r} must be a tuple of strings")

    def add(f: Callable[..., Estimator]) -> Callable[..., Estimator]:
        if not callable(f):
            raise ConfigError(f"estimator '{name}': {f!r} is not a class or factory")
        if name in _REGISTRY:
            raise ConfigError(f"estimator '{name}' is already registered (by {_REGISTRY[name].factory!r}); "
                              "pick another name")
        _REGISTRY[name] = Entry(name, f, tuple(tags))
        return f

    return add if factory is None else add(factory)


def unregister(name: str) -> None:
    """Remove a registration (for tests and notebooks that register throw-away estimators)."""
    _entry(name)
    del _REGISTRY[name]


def _entry(name: str) -> Entry:
    if name in _REGISTRY:
        return _REGISTRY[name]
    close = difflib.get_close_matches(str(name), list(_REGISTRY), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise ConfigError(f"unknown estimator {name!r}{hint} (known: {', '.join(_REGISTRY) or 'none'})")


def make(name: str, **kwargs) -> Estimator:
    """A new estimator of the registered `name`, built with `kwargs`."""
    entry = _entry(name)
    try:
        signature = inspect.signature(entry.factory)
    except (TypeError, ValueError):  # a builtin or C callable: no signature to check against
        signature = None
    if signature is not None:
        try:
            signature.bind(**kwargs)
        except TypeError as exc:
            raise ConfigError(f"estimator '{name}': {exc} (its settings: {', '.join(signature.parameters) or 'none'})") from None
    est = entry.factory(**kwargs)
    if not isinstance(est, Estimator):
        raise ConfigError(f"estimator '{name}': its factory returned a {type(est).__name__}, "
                          "not an estimator.interface.Estimator")
    if not getattr(est, "name", ""):
        est.name = name
    return est


def names(tag: str | None = None) -> tuple[str, ...]:
    """Registered names (those with `tag`, if given), in registration order."""
    return tuple(n for n, e in _REGISTRY.items() if tag is None or tag in e.tags)


def tags(name: str) -> tuple[str, ...]:
    return _entry(name).tags
