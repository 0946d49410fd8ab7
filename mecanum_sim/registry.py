"""Name -> factory registries of the extension points (controllers, paths, backends, model variants).

The CLI's choices, the env's validation and the error messages read the same registry, so registering is the only
edit an extension needs: ``BACKENDS.register("my_backend", MyBackend, "what it simulates")``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

from mecanum_sim.errors import ConfigError

T = TypeVar("T")


@dataclass(frozen=True)
class RegistryEntry(Generic[T]):
    """One registered extension: its name, the factory that builds it and a one-line description."""

    name: str
    factory: T
    description: str = ""


class Registry(Generic[T]):
    """An ordered mapping ``name -> factory`` of one ``kind`` ("backend", ...) with errors that list the names."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._entries: dict[str, RegistryEntry[T]] = {}

    def register(self, name: str, factory: T | None = None, description: str = "", *, replace: bool = False):
        """Register ``factory`` under a new (or with ``replace``, any) ``name``; without ``factory``, a decorator."""
        if factory is None:
            return lambda f: self.register(name, f, description, replace=replace)
        if not isinstance(name, str) or not name:
            raise ConfigError(f"A {self.kind} name must be a non-empty string, got {name!r}.")
        if name in self._entries and not replace:
            raise ConfigError(f"A {self.kind} named {name!r} is already registered; pass replace=True to override it.")
        self._entries[name] = RegistryEntry(name, factory, description)
        return factory

    def unregister(self, name: str) -> None:
        """Remove ``name`` (tests and plugins that register temporary entries)."""
        self.entry(name)
        del self._entries[name]

    def entry(self, name: str) -> RegistryEntry[T]:
        """The entry of ``name`` (ConfigError listing the available names if there is none)."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise ConfigError(f"Unknown {self.kind} {name!r}. Available: {', '.join(self._entries)}.") from None

    def get(self, name: str) -> T:
        """The factory registered under ``name`` (see :meth:`entry` for errors)."""
        return self.entry(name).factory

    def names(self) -> tuple[str, ...]:
        """Registered names, in registration order."""
        return tuple(self._entries)

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)


#: Physics backends: name -> class taking (model, robot, control_period_s).
BACKENDS: Registry[Callable] = Registry("backend")
#: Reference paths: name -> zero-argument factory returning a ``mecanum_sim.task.paths.Path``.
PATHS: Registry[Callable] = Registry("path")
#: Model variants: name -> scene file name inside the models folder.
VARIANTS: Registry[str] = Registry("model variant")
#: Controllers: name -> factory ``(options, env) -> controller`` (see ``mecanum_sim.runs.factories``).
CONTROLLERS: Registry[Callable] = Registry("controller")
