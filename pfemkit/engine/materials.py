"""Several materials in one model: `[material]` (index 0) and one per `[[regions]]` entry (i + 1).

Each material is a law instance with its elastic constants and densities. A model with regions
holds the element material index (m,) and derives from it, for its current mesh, the per-node
law (`MaterialField`), the per-element compliance (m, ns, ns) and the per-element densities (m,).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfemkit.engine.material_field import MaterialField
from pfemkit.fem.elasticity import compliance
from pfemkit.plugin.contracts import MaterialLaw


@dataclass(frozen=True)
class Materials:
    names: list[str]  # "material", then the region names
    laws: list[MaterialLaw]
    E: np.ndarray  # (k,) Pa
    nu: np.ndarray  # (k,)
    rho: np.ndarray  # (k,) kg/m³, above the phreatic line
    rho_sat: np.ndarray  # (k,) kg/m³, below it

    @property
    def uniform_elasticity(self) -> bool:
        return bool(np.all(self.E == self.E[0]) and np.all(self.nu == self.nu[0]))

    def law(self, element_material: np.ndarray) -> MaterialField:
        return MaterialField(self.laws, np.repeat(np.asarray(element_material, dtype=int), 3))

    def compliance(self, element_material: np.ndarray) -> np.ndarray:
        ns = self.laws[0].n_components
        per_material = np.stack([compliance(E, nu, ns) for E, nu in zip(self.E, self.nu)])
        return per_material[np.asarray(element_material, dtype=int)]

    def density(self, element_material: np.ndarray) -> np.ndarray:
        return self.rho[np.asarray(element_material, dtype=int)]

    def saturated_density(self, element_material: np.ndarray) -> np.ndarray:
        return self.rho_sat[np.asarray(element_material, dtype=int)]

    def elements(self, element_material: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(compliance (m, ns, ns), density (m,), saturated density (m,)) of the elements."""
        return (
            self.compliance(element_material),
            self.density(element_material),
            self.saturated_density(element_material),
        )
