"""Plugin discovery and lazy loading: only the plugins a scene names are imported."""

import json
import subprocess
import sys
import types

import numpy as np
import pytest
from conftest import REPO, last_json, run_pfemkit

from pfemkit.app.scene import LoadedScene, resolve, validate_data
from pfemkit.errors import SceneError
from pfemkit.plugin import registry
from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings, SolverBackend, Strength
from pfemkit.plugin.hookspecs import hookimpl

BUILT_IN = {
    "material": {"mohr-coulomb", "drucker-prager"},
    "solver": {"clarabel"},
    "remesher": {"alpha-shape"},
    "mapper": {"element"},
    "weakening": {"sudden"},
}


@pytest.mark.slow
def test_plugins_json_lists_five_kinds_with_the_built_ins():
    proc = run_pfemkit("plugins", "--json")
    assert proc.returncode == 0, proc.stderr
    out = last_json(proc.stdout)
    assert set(registry.KINDS) <= set(out)
    for kind, names in BUILT_IN.items():
        assert names <= set(out[kind]), kind
        for name in names:
            assert out["distributions"][kind][name] == "pfemkit"


def python_modules_after(code: str) -> set[str]:
    """Run `code` in a fresh interpreter and return the pfemkit_plugins modules it imported."""
    probe = (
        code
        + "\nimport sys, json\nprint(json.dumps(sorted(m for m in sys.modules if m.startswith('pfemkit_plugins'))))"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


@pytest.mark.slow
def test_loading_one_material_imports_only_its_module():
    mods = python_modules_after("from pfemkit.plugin import registry\nregistry.load('material', 'mohr-coulomb')")
    assert "pfemkit_plugins.material.mohr_coulomb" in mods
    assert "pfemkit_plugins.material.drucker_prager" not in mods
    assert not any(m.startswith(("pfemkit_plugins.conic", "pfemkit_plugins.newton")) for m in mods)


@pytest.mark.slow
def test_static_fos_imports_no_remesher_mapper_or_other_backend():
    code = (
        "from pfemkit.app import cli\n"
        "assert cli.main(['fos', 'examples/case2.toml', '--no-files', '--json',"
        " '--set', 'mesh.max_area=4.0', '--set', 'strength_reduction.tolerance=0.05']) == 0\n"
    )
    mods = python_modules_after(code)
    assert "pfemkit_plugins.material.mohr_coulomb" in mods
    assert "pfemkit_plugins.conic.clarabel_backend" in mods
    for kind in ("remesher", "mapper", "weakening"):
        assert not any(m.startswith(f"pfemkit_plugins.{kind}.") for m in mods), (kind, mods)
    assert "pfemkit_plugins.material.drucker_prager" not in mods
    assert (
        not {
            "pfemkit_plugins.conic.cvxpy_backend",
            "pfemkit_plugins.conic.osqp_backend",
            "pfemkit_plugins.newton.backend",
        }
        & mods
    )


def test_unknown_name_lists_what_is_installed():
    with pytest.raises(SceneError) as info:
        registry.load("material", "no-such-law", key="material.law")
    assert info.value.key == "material.law"
    assert "'mohr-coulomb'" in str(info.value) and "'no-such-law'" in str(info.value)


# ------------------------------------------------- a plugin registered by hand (no packaging)


class _Settings(PluginSettings):
    c: float


_G_TRESCA = np.array([[0.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, -2.0]])


class _ConeOnly(MaterialLaw):
    name = "test-cone-only"
    Settings = _Settings

    def yield_cones(self, rfc, rff):
        h = np.zeros((np.shape(rfc)[0], 3))
        h[:, 0] = 2 * self.settings.c / rfc
        return [Cone(G=_G_TRESCA, h=h)]

    def reference_strength(self):
        return Strength(cohesion=self.settings.c, friction=0.0)


class _NoStrength(MaterialLaw):
    """Declares its cones but not its strength: cannot be built."""

    name = "test-no-strength"
    Settings = _Settings

    def yield_cones(self, rfc, rff):
        return _ConeOnly.yield_cones(self, rfc, rff)


class _BadShape(_ConeOnly):
    """h with one row for any number of nodes: breaks the contract's shapes."""

    name = "test-bad-shape"

    def yield_cones(self, rfc, rff):
        return [Cone(G=_G_TRESCA, h=np.array([[2 * self.settings.c, 0.0, 0.0, 0.0]]))]


class _Settings2(PluginSettings):
    pass


class _NeedsReturnMapping(SolverBackend):
    name = "test-needs-return-mapping"
    Settings = _Settings2
    requires = "return_mapping"

    def solve(self, problem):
        raise AssertionError

    def stability(self, problem):
        raise AssertionError


_MODULE = None


def _by_hand():
    """Register the test module once per session (pluggy refuses a second registration)."""
    global _MODULE
    if _MODULE is None:
        _MODULE = _module()
        registry.register(_MODULE, name="test:by-hand")


def _module():
    mod = types.ModuleType("test_plugins_by_hand")

    @hookimpl
    def pfemkit_material(name):
        return {c.name: c for c in (_ConeOnly, _NoStrength, _BadShape)}.get(name)

    @hookimpl
    def pfemkit_solver(name):
        return _NeedsReturnMapping if name == _NeedsReturnMapping.name else None

    mod.pfemkit_material = pfemkit_material
    mod.pfemkit_solver = pfemkit_solver
    return mod


def _scene(law="test-cone-only", backend="test-needs-return-mapping", **material):
    return {
        "geometry": {"polygon": [[0, 0], [1, 0], [1, 1], [0, 1]]},
        "mesh": {"max_area": 0.5},
        "material": {"law": law, "E": 1e7, "nu": 0.3, "rho": 2000.0, **material},
        "solver": {"backend": backend},
    }


@pytest.mark.parametrize(
    "law, words",
    [
        ("test-no-strength", ["cannot be built", "reference_strength"]),
        ("test-bad-shape", ["yield cone 0", "expected h"]),
    ],
)
def test_a_law_breaking_the_contract_is_refused_at_validation(law, words):
    _by_hand()
    data = _scene(law=law, backend="clarabel", c=1e4)
    with pytest.raises(SceneError) as info:
        resolve(LoadedScene(validate_data(data, "t.toml"), "t.toml", REPO, data), ["material", "solver"])
    assert info.value.key == "material.law" and "t.toml" in str(info.value)
    for w in words:
        assert w in str(info.value)


def test_registered_module_settings_and_form_check():
    _by_hand()
    data = _scene(c=1e4)
    loaded = LoadedScene(validate_data(data, "t.toml"), "t.toml", REPO, data)
    resolve(loaded, ["material"])
    assert loaded.plugins["material"].cls is _ConeOnly
    assert loaded.plugins["material"].settings.c == 1e4
    # the backend needs a form the material does not offer: refused at validation, naming the key
    with pytest.raises(SceneError) as info:
        resolve(loaded, ["solver"])
    assert info.value.key == "solver.backend" and "'return_mapping'" in str(info.value)

    bad = _scene(c="soft")
    with pytest.raises(SceneError) as info:
        resolve(LoadedScene(validate_data(bad, "t.toml"), "t.toml", REPO, bad), ["material"])
    assert "material.c must be a number" in str(info.value) and "t.toml" in str(info.value)


# ------------------------------------------------- docs/scenes.md documents every key


def _chunk(doc: str, heading: str, level: str) -> str:
    start = doc.index(heading)
    ends = [i for i in (doc.find("\n## ", start + 1), doc.find("\n### ", start + 1) if level == "###" else -1) if i > 0]
    return doc[start : min(ends) if ends else len(doc)]


def _table_model(annotation):
    """The pydantic model of a field that is a table or a list of tables, else None."""
    from pydantic import BaseModel

    return next(
        (
            a
            for a in (annotation, *getattr(annotation, "__args__", ()))
            if isinstance(a, type) and issubclass(a, BaseModel)
        ),
        None,
    )


def _check_rows(chunk: str, model, where: str):
    from pfemkit.app.scene import _constraint_text

    for key in model.model_fields:
        name = model.model_fields[key].alias or key  # the TOML key (`from` of [[loads]] is `from_` in Python)
        row = next((line for line in chunk.splitlines() if line.startswith(f"| `{name}` |")), None)
        assert row is not None, f"docs/scenes.md: {where}.{name} is not documented"
        rng = _constraint_text(model, (key,))
        if rng:
            assert f"| {rng} |" in row, f"docs/scenes.md: {where}.{key} should give the range {rng}"
        nested = _table_model(model.model_fields[key].annotation)
        if nested is not None:  # a sub-table ([mesh.adapt], [regions.material]) is documented in its section
            _check_rows(chunk, nested, f"{where}.{name}")


def test_scene_guide_documents_every_key_with_its_range():

    from pfemkit.app.scene import PLUGIN_SECTIONS, Scene

    doc = (REPO / "docs" / "scenes.md").read_text()
    for section, info in Scene.model_fields.items():
        model = _table_model(info.annotation)
        if model is not None:
            _check_rows(_chunk(doc, f"## [{section}]", "##"), model, section)
    for kind, (section, key) in PLUGIN_SECTIONS.items():
        for plugin in registry.available(kind):
            heading = f'### {key} = "{plugin["name"]}"'
            assert heading in doc, f"docs/scenes.md has no '{heading}'"
            chunk = _chunk(doc, heading, "###")
            settings = registry.load(kind, plugin["name"]).Settings
            if settings.model_fields:
                _check_rows(chunk, settings, section)
            else:
                assert "No keys." in chunk
