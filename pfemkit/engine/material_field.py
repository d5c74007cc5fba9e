"""Several materials in one model: a law per group of stress nodes, as one `MaterialLaw`.

Each stress node carries the index of its material (`node_material`, (n,) into `laws`); the
field evaluates every law on its own nodes, with its own slice of the reduction factors, and
scatters the cones into per-node arrays, so backends see one law with per-node parameters.
Laws whose cones differ in number or dimension are padded to a common structure: a missing cone
is G = 0, h = (1, 0, …), always satisfied; a smaller cone gets zero rows, which leave its norm
as it is. All laws must have the same number of stress components.
"""

from __future__ import annotations

import numpy as np

from pfemkit.plugin.contracts import Cone, MaterialLaw, PluginSettings, Strength


def merge_cones(parts: list[tuple[np.ndarray, list[Cone]]], n: int, ns: int) -> list[Cone]:
    """Cones over all n nodes from (node indices, that group's cones) pairs, slot by slot."""
    slots = max(len(cones) for _, cones in parts)
    out = []
    for i in range(slots):
        dim = max(cones[i].dim for _, cones in parts if i < len(cones))
        G = np.zeros((n, dim, ns))
        h = np.zeros((n, dim))
        loaded = any(i < len(cones) and cones[i].h_load is not None for _, cones in parts)
        h_load = np.zeros((n, dim)) if loaded else None
        for idx, cones in parts:
            if i < len(cones):
                k = cones[i].dim
                G[idx, :k] = cones[i].G_per_node(idx.size)
                h[idx, :k] = cones[i].h
                if h_load is not None and cones[i].h_load is not None:
                    h_load[idx, :k] = cones[i].h_load
            else:
                h[idx, 0] = 1.0
        out.append(Cone(G=G, h=h, h_load=h_load))
    return out


class MaterialField(MaterialLaw):
    """`laws[node_material[j]]` at stress node j."""

    Settings = PluginSettings

    def __init__(self, laws: list[MaterialLaw], node_material: np.ndarray):
        if len({law.n_components for law in laws}) != 1:
            raise ValueError(
                "all materials of a model need the same number of stress components "
                f"({', '.join(f'{law.name}: {law.n_components}' for law in laws)})"
            )
        self.laws = list(laws)
        self.node_material = np.asarray(node_material, dtype=int)
        self.groups = [(i, np.flatnonzero(self.node_material == i)) for i in range(len(laws))]
        self.groups = [(i, idx) for i, idx in self.groups if idx.size]
        # a field's name, components and forms are its laws': per instance, not per class
        self.n_components = laws[0].n_components  # type: ignore[misc]
        self.name = "+".join(dict.fromkeys(law.name for law in laws))  # type: ignore[misc]
        self.forms = frozenset.intersection(*(frozenset(law.forms) for law in laws))  # type: ignore[misc]
        super().__init__(laws[0].settings)

    @property
    def bound_nodes(self) -> int:
        return self.node_material.size

    def at_points(self, points: np.ndarray) -> MaterialField:
        """Each material's law bound to its own nodes' points (a law whose parameters vary in space)."""
        laws = list(self.laws)
        for i, idx in self.groups:
            laws[i] = self.laws[i].at_points(np.asarray(points)[idx])
        return self if all(a is b for a, b in zip(laws, self.laws)) else MaterialField(laws, self.node_material)

    @property
    def associated(self) -> bool:
        return all(self.laws[i].associated for i, _ in self.groups)

    def _check(self, rfc) -> None:
        if np.shape(rfc)[0] != self.node_material.size:
            raise ValueError(
                f"material field of {self.node_material.size} stress nodes evaluated at {np.shape(rfc)[0]}"
            )

    def yield_cones(self, rfc, rff):
        self._check(rfc)
        rfc, rff = np.asarray(rfc, float), np.asarray(rff, float)
        parts = [(idx, self.laws[i].yield_cones(rfc[idx], rff[idx])) for i, idx in self.groups]
        return merge_cones(parts, self.node_material.size, self.n_components)

    def flow_cones(self, rfc, rff):
        self._check(rfc)
        if self.associated:
            return None
        rfc, rff = np.asarray(rfc, float), np.asarray(rff, float)
        parts = []
        for i, idx in self.groups:
            law = self.laws[i]
            flow = law.flow_cones(rfc[idx], rff[idx])
            parts.append((idx, law.yield_cones(rfc[idx], rff[idx]) if flow is None else flow))
        return merge_cones(parts, self.node_material.size, self.n_components)

    def reference_strength(self) -> Strength:
        n = self.node_material.size
        c, phi = np.zeros(n), np.zeros(n)
        for i, idx in self.groups:
            s = self.laws[i].reference_strength()
            c[idx] = s.cohesion
            phi[idx] = s.friction
        return Strength(cohesion=c, friction=phi)
