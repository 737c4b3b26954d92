"""Names a spec uses for problems, learners and searches: built in, ``module:Class``, or installed.

One lookup serves all three kinds, so a researcher's own problem, learner or
search plugs in without editing coopt, the way Gymnasium (``gym.make("pkg.mod:Env")``)
and pytest (entry points) do it. A name resolves, in this order:

1. ``package.module:Class`` (a colon in the name): that class, imported;
2. a built-in name (``rem2d``, ``cmaes``, ``tournament_ga``): the shipped class;
3. an entry point of the kind's group (``coopt.problems``, ``coopt.learners``,
   ``coopt.searches``) registered by an installed package: what it points to.
   Built-in names win over entry points of the same name.

``coopt run`` and the Python API accept all three; ``coopt serve`` takes the
first from a client only when its operator allows it (``--allow-module-plugins``,
``services/experiment/spec.py`` :class:`PluginPolicy`), since importing a module runs its code.

The class must subclass the kind's base (``coopt.envs.base.Problem``,
``coopt.workers.learners.base.Learner``, ``coopt.strategies.search.base.Search``) and
implement every abstract method; anything else is refused here with a
:class:`PluginError` saying which, before anything runs. Every worker
resolves the same name the same way, so the plug-in must be importable
there too (the README's "Add your own problem" says how on a cluster).

Nothing here imports a simulator: a class is imported only when its name is
resolved.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Generic, TypeVar

from pydantic import ValidationError

from coopt.envs.params import describe

T = TypeVar("T")


class PluginError(ValueError):
    """A name that does not resolve to a usable class; the message says why (the caller adds the field)."""


def names_a_class(name: str) -> bool:
    """Whether ``name`` is ``package.module:Class``, which resolving imports, rather than a registered name.

    The service asks before anything is imported: it accepts such names only when its operator allows it."""
    return ":" in name


@dataclass(frozen=True)
class Registry(Generic[T]):
    """The names of one kind of plug-in: ``kind`` as the spec's field calls it, its entry-point
    ``group``, the ``base`` class every plug-in subclasses and the ``builtins`` (name -> ``module:Class``)."""

    kind: str
    group: str
    base: type[T]
    builtins: Mapping[str, str]

    def names(self) -> list[str]:
        """Built-in names and those installed packages register, sorted."""
        return sorted({*self.builtins, *(ep.name for ep in entry_points(group=self.group))})

    def load(self, name: str) -> type[T]:
        """The class ``name`` stands for, checked against the kind's base; PluginError otherwise."""
        if not isinstance(name, str) or not name.strip():
            raise PluginError(f"must be a {self.kind} name or package.module:Class, got {name!r}")
        if names_a_class(name):
            cls = _import(name)
        elif name in self.builtins:
            cls = _import(self.builtins[name])
        else:
            cls = self._entry_point(name)
        base = f"{self.base.__module__}.{self.base.__qualname__}"
        if not (inspect.isclass(cls) and issubclass(cls, self.base)):
            raise PluginError(f"{name} is {cls!r}, not a {self.kind} class (a subclass of {base})")
        missing = sorted(getattr(cls, "__abstractmethods__", ()))
        if missing:
            raise PluginError(f"{name} does not implement {', '.join(missing)} (the {self.kind} contract, {base})")
        return cls

    def build(self, name: str, *args: Any, **params: Any) -> T:
        """An instance of ``name`` built with ``params`` (after ``args``, such as a search's problem);
        ValueError for bad params, each naming its field under the spec's ``<kind>_params``."""
        cls = self.load(name)
        field = f"{self.kind}_params"
        try:
            return cls(*args, **params)
        except ValidationError as err:  # the class's Params model refused them
            raise ValueError(describe(err, field)) from None
        except TypeError as err:  # a plain keyword constructor: unknown or missing names
            raise ValueError(f"{field}: {err}") from None

    def unknown(self, name: str, known: list[str], classes: bool = True) -> PluginError:
        """The error for a name that is neither built in nor registered: the names there are, and the
        other ways to name one (``classes``: whether a ``package.module:Class`` name would be accepted)."""
        ways = "or name a class as package.module:Class, or " if classes else "or "
        return PluginError(
            f"unknown {self.kind} {name!r}; known: {', '.join(known)} "
            f"({ways}install a package with a {self.group!r} entry point)"
        )

    def _entry_point(self, name: str) -> object:
        found = entry_points(group=self.group, name=name)
        targets = sorted({ep.value for ep in found})
        if not targets:
            raise self.unknown(name, self.names())
        if len(targets) > 1:
            raise PluginError(f"{self.kind} {name!r} is registered in {self.group!r} by several packages: {targets}")
        return _import(targets[0], via=f"entry point {name!r} of {self.group!r}")


def _import(target: str, via: str | None = None) -> object:
    """The object ``module:attribute`` (the attribute may be dotted) names."""
    module_name, _, attribute = target.partition(":")
    where = f"{target} ({via})" if via else target
    if not module_name or not attribute:
        raise PluginError(f"{where}: a class is named package.module:Class")
    try:
        obj: object = importlib.import_module(module_name)
    except ImportError as err:
        raise PluginError(
            f"{where}: cannot import module {module_name!r} ({err}); is it on PYTHONPATH or installed?"
        ) from None
    except Exception as err:  # noqa: BLE001 - the plug-in's own import-time failure
        raise PluginError(f"{where}: importing module {module_name!r} failed ({type(err).__name__}: {err})") from None
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise PluginError(f"{where}: module {module_name!r} has no attribute {attribute!r}")
        obj = getattr(obj, part)
    return obj
