"""Registries of what users bring: follower controllers, attack kinds and plants.

Each is a name -> factory table, filled three ways:

- the project's own entries, registered when their modules are imported (on first look-up);
- decorators, ``@fptfc_mj.register_controller("name")`` and its siblings, for code a
  script or a test defines;
- the entry-point groups ``fptfc_mj.controllers``, ``fptfc_mj.attacks`` and
  ``fptfc_mj.plants`` of installed packages (``[project.entry-points."fptfc_mj.controllers"]
  mykind = "mypackage.module:factory"``), loaded on first look-up.

Factories are called as:

- controller: ``factory(scenario, n_followers) -> FollowerController`` (the protocol in
  :mod:`fptfc_mj.sim.protocols`);
- attack: ``factory(spec, rows, dt, rng)`` with ``spec`` the scenario's ``attacks[i]``
  entry, ``rows`` the attacked rows of the signal, ``dt`` the control step and ``rng`` the
  entry's own seeded generator; it returns an object whose ``delta(k, t, clean)`` gives the
  (len(rows), len(spec.axes)) values added at step k inside the window (``clean`` is the
  signal before the attack, (rows of the signal, 2));
- plant: ``factory(variants, scene=None, *, threads=1) -> Plant``.

This module imports nothing of the project but :mod:`fptfc_mj.errors`: any layer may use it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib import metadata

from fptfc_mj.errors import InstallationError, OutputError, ScenarioError


class Registry:
    """Named factories of one kind.

    Installed plug-ins are listed on first look-up but imported only when their own name is
    asked for, and in isolation: a plug-in whose import fails in any way (an exception,
    ``sys.exit``, ``KeyboardInterrupt``) is a one-line ScenarioError naming it when that name
    is used, and no other name is affected.

    Args:
        kind: what is registered ("controller", ...), for messages.
        group: the entry-point group read on first look-up.
        builtins: modules whose import registers the project's own entries.
        key: the scenario key that names an entry, for errors (e.g. "controller.kind").
        methods: the methods and attributes what a factory makes must have (its
            protocol's, :mod:`fptfc_mj.sim.protocols`), checked by :meth:`make`.
    """

    def __init__(self, kind: str, group: str, builtins: tuple[str, ...], key: str,
                 methods: tuple[str, ...] = ()):
        self.kind, self.group, self.builtins, self.key = kind, group, builtins, key
        self.methods = methods
        self._table: dict[str, Callable] = {}
        self._plugins: dict[str, metadata.EntryPoint] = {}   # listed, not yet imported
        self._failed: dict[str, str] = {}                    # name -> why its import failed
        self._own: set[str] = set()                          # the project's own names
        self._loaded = False
        self._loading = False

    def register(self, name: str, factory: Callable | None = None):
        """Register ``factory`` under ``name`` (a decorator when ``factory`` is omitted).
        Registering a name again replaces the entry (a reloaded script); the project's own
        names are refused (ValueError: a run folder would record the built-in's name, and
        REPORT.md judge the paper's claims, for the user's code). An installed entry point
        under one of them is never loaded."""
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"a {self.kind} name is an identifier, got {name!r}")

        def add(f: Callable) -> Callable:
            if not self._loading:
                self._load()        # the project's own and installed plug-ins list first
            if not callable(f):
                raise TypeError(f"a {self.kind} factory must be callable, got {f!r}")
            own = self._loading or (getattr(f, "__module__", None) or "").startswith("fptfc_mj.")
            if name in self._own and not own:
                raise ValueError(f"{name!r} is the project's own {self.kind}; register yours "
                                 f"under another name (a run would record {name!r} for it)")
            self._table[name] = f
            self._plugins.pop(name, None)
            self._failed.pop(name, None)
            if own:    # the project's (also one whose module was imported before a look-up)
                self._own.add(name)
            return f

        return add if factory is None else add(factory)

    def reserve(self, names) -> None:
        """``names`` are the project's own, handled by its code without a factory here (the
        built-in attack kinds): a decorator under one is refused, an entry point under one
        never loaded, as for the project's registered entries."""
        self._own.update(names)

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = self._loading = True
        try:
            for module in self.builtins:
                importlib.import_module(module)
        finally:
            self._loading = False
        try:
            found = metadata.entry_points(group=self.group)
        except Exception:  # unreadable distribution metadata lists no plug-ins
            found = ()
        for ep in found:
            if ep.name not in self._table and ep.name not in self._plugins and \
                    ep.name not in self._own:
                self._plugins[ep.name] = ep

    def _import(self, name: str) -> None:
        """Import the plug-in ``name`` if it is listed and not yet imported."""
        ep = self._plugins.pop(name, None)
        if ep is None:
            return
        try:
            factory = ep.load()
        except BaseException as exc:  # noqa: BLE001 - a plug-in's import must not end the run
            self._failed[name] = (f"the plug-in {ep.value!r} failed to load: "
                                  f"{type(exc).__name__}: {exc}")
            return
        if not callable(factory):
            self._failed[name] = (f"the plug-in {ep.value!r} is not a factory (not callable: "
                                  f"{type(factory).__name__})")
            return
        self._table[name] = factory

    def names(self) -> tuple[str, ...]:
        """Every registered name, the project's own first (plug-ins are not imported)."""
        self._load()
        return tuple(dict.fromkeys([*self._table, *self._plugins, *self._failed]))

    def get(self, name: str, *, key: str | None = None) -> Callable:
        """The factory of ``name``; ScenarioError at ``key`` listing the names if none, or
        saying why if its plug-in failed to load."""
        self._load()
        self._import(name)
        if name in self._failed:
            raise ScenarioError(key or self.key, f"{self.kind} {name!r}: {self._failed[name]}")
        try:
            return self._table[name]
        except (KeyError, TypeError):
            raise ScenarioError(key or self.key, f"unknown {self.kind} {name!r}; registered "
                                f"{self.kind}s are: {', '.join(self.names())}") from None

    def make(self, name: str, *args, key: str | None = None, **kwargs):
        """``get(name)(*args, **kwargs)``, checked: what a plug-in's factory returns must
        have the protocol's methods, and an exception a plug-in's factory raises becomes a
        ScenarioError at ``key`` naming the plug-in."""
        factory = self.get(name, key=key)
        where = key or self.key
        own = name in self._own
        try:
            made = factory(*args, **kwargs)
        except (ScenarioError, InstallationError, OutputError):
            raise                       # the project's own errors say where already
        except Exception as exc:
            if own:
                raise
            raise ScenarioError(where, f"the {self.kind} plug-in {name!r} failed: "
                                f"{type(exc).__name__}: {exc}") from exc
        missing = [m for m in self.methods if getattr(made, m, None) is None]
        if missing:
            raise ScenarioError(where, f"the {self.kind} factory {name!r} returned "
                                f"{type(made).__name__}, which lacks {', '.join(missing)}")
        return made

    def plugin(self, name: str) -> bool:
        """Whether ``name`` is a user's entry (a plug-in or a decorator's), not the project's
        own."""
        self._load()
        return name not in self._own

    def __contains__(self, name: str) -> bool:
        self._load()
        return name in self._table or name in self._plugins or name in self._failed


controllers = Registry("controller", "fptfc_mj.controllers",
                       ("fptfc_mj.controllers.builtin",), "controller.kind",
                       ("needs_true_state", "reset", "observe", "broadcast", "command",
                        "telemetry", "advance"))
attacks = Registry("attack kind", "fptfc_mj.attacks", ("fptfc_mj.attacks",), "attacks.kind",
                   ("delta",))
plants = Registry("plant", "fptfc_mj.plants", ("fptfc_mj.sim.plants",), "robots.model",
                  ("scene", "reset", "set_velocity_state", "sense", "state", "velocity",
                   "actuate", "step"))


def register_controller(name: str, factory: Callable | None = None):
    """Register a follower controller: ``factory(scenario, n_followers)``."""
    return controllers.register(name, factory)


def register_attack(name: str, factory: Callable | None = None):
    """Register an attack kind: ``factory(spec, rows, dt, rng)``."""
    return attacks.register(name, factory)


def register_plant(name: str, factory: Callable | None = None):
    """Register a plant: ``factory(variants, scene=None, *, threads=1)``."""
    return plants.register(name, factory)
