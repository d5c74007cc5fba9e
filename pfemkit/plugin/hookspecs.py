"""The whole plugin contract of pfemkit.

A plugin is a module registered under one of the entry-point groups
``pfemkit.material``, ``pfemkit.solver``, ``pfemkit.remesher``, ``pfemkit.mapper`` and
``pfemkit.weakening``; the entry-point name is the name a scene uses. pfemkit imports
a plugin module only when a scene names it, registers it with pluggy and calls the
hook of its kind with that name. The hook returns the plugin class (a subclass of the
matching base in `pfemkit.plugin.contracts`, which documents what each kind must do), or
None for a name the module does not provide.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from pfemkit.plugin.contracts import Mapper, MaterialLaw, Remesher, SolverBackend, WeakeningLaw

hookspec = pluggy.HookspecMarker("pfemkit")
hookimpl = pluggy.HookimplMarker("pfemkit")


@hookspec(firstresult=True)
def pfemkit_material(name: str) -> type[MaterialLaw] | None:
    """Return the `contracts.MaterialLaw` subclass called `name`, or None."""


@hookspec(firstresult=True)
def pfemkit_solver(name: str) -> type[SolverBackend] | None:
    """Return the `contracts.SolverBackend` subclass called `name`, or None."""


@hookspec(firstresult=True)
def pfemkit_remesher(name: str) -> type[Remesher] | None:
    """Return the `contracts.Remesher` subclass called `name`, or None."""


@hookspec(firstresult=True)
def pfemkit_mapper(name: str) -> type[Mapper] | None:
    """Return the `contracts.Mapper` subclass called `name`, or None."""


@hookspec(firstresult=True)
def pfemkit_weakening(name: str) -> type[WeakeningLaw] | None:
    """Return the `contracts.WeakeningLaw` subclass called `name`, or None."""
