"""Vehicle parameter sets, loaded from the TOML data files in ``rov_gym/vehicles``.

Every number that describes a vehicle lives in one data file with its source;
this module only reads, validates and derives from them. Added mass and damping
are stored as **positive magnitudes** (docs/model.md#d2).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rov_gym.kinematics import skew

VEHICLE_DIR = Path(__file__).parent / "vehicles"


def available_vehicles() -> list[str]:
    """Names of the bundled vehicle parameter sets."""
    return sorted(p.stem for p in VEHICLE_DIR.glob("*.toml"))


def _vec(value: object, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"vehicle parameter {name!r} must have {n} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"vehicle parameter {name!r} must be finite, got {arr}")
    return arr


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one vehicle (SI units, body frame at the origin CO).

    Attributes:
        name: Identifier of the parameter set.
        mass: Rigid-body mass ``m`` (kg), > 0.
        weight: Weight ``W`` (N), >= 0.
        buoyancy: Buoyancy ``B`` (N), >= 0.
        inertia: ``(Ix, Iy, Iz)`` about the centre of gravity (kg m^2), > 0.
        r_g: Centre of gravity in the body frame (m).
        r_b: Centre of buoyancy in the body frame (m).
        added_mass: Positive magnitudes ``(X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot)``.
        linear_damping: Positive linear damping coefficients (6).
        quadratic_damping: Positive quadratic damping coefficients (6).
        description, source: Where the numbers come from.
    """

    name: str
    mass: float
    weight: float
    buoyancy: float
    inertia: np.ndarray
    r_g: np.ndarray
    r_b: np.ndarray
    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    description: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for key, n in (("inertia", 3), ("r_g", 3), ("r_b", 3), ("added_mass", 6),
                       ("linear_damping", 6), ("quadratic_damping", 6)):
            object.__setattr__(self, key, _vec(getattr(self, key), n, key))
        for key in ("mass", "weight", "buoyancy"):
            v = float(getattr(self, key))
            if not np.isfinite(v):
                raise ValueError(f"vehicle parameter {key!r} must be finite, got {v}")
            object.__setattr__(self, key, v)
        if self.mass <= 0:
            raise ValueError(f"vehicle parameter 'mass' must be > 0 kg, got {self.mass}")
        if self.weight < 0 or self.buoyancy < 0:
            raise ValueError("vehicle parameters 'weight' and 'buoyancy' must be >= 0 N")
        if np.any(self.inertia <= 0):
            raise ValueError(f"vehicle parameter 'inertia' must be > 0 in every axis, got {self.inertia}")
        for key in ("added_mass", "linear_damping", "quadratic_damping"):
            if np.any(getattr(self, key) < 0):
                raise ValueError(
                    f"vehicle parameter {key!r} holds positive magnitudes (>= 0), got {getattr(self, key)}; "
                    "do not enter the negative hydrodynamic derivatives"
                )
        if np.any(np.linalg.eigvalsh(self.mass_matrix) <= 0):
            raise ValueError("vehicle parameters give a mass matrix that is not positive definite")

    # --- derived quantities (Fossen 2021, eqs. 3.44, 6.x) -------------------------------
    @property
    def inertia_about_origin(self) -> np.ndarray:
        """``I_o = diag(Ix, Iy, Iz) - m S(r_g)^2`` (parallel-axis theorem)."""
        S = skew(self.r_g)
        return np.diag(self.inertia) - self.mass * S @ S

    @property
    def rigid_body_mass_matrix(self) -> np.ndarray:
        """``M_RB = [[m I3, -m S(r_g)], [m S(r_g), I_o]]``."""
        m, S = self.mass, skew(self.r_g)
        M = np.zeros((6, 6))
        M[:3, :3] = m * np.eye(3)
        M[:3, 3:] = -m * S
        M[3:, :3] = m * S
        M[3:, 3:] = self.inertia_about_origin
        return M

    @property
    def added_mass_matrix(self) -> np.ndarray:
        """``M_A = diag(added_mass)``."""
        return np.diag(self.added_mass)

    @property
    def mass_matrix(self) -> np.ndarray:
        """``M = M_RB + M_A``."""
        return self.rigid_body_mass_matrix + self.added_mass_matrix

    def replace(self, **changes: object) -> VehicleParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """JSON-friendly dictionary of the parameters."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load a bundled parameter set by name (see :func:`available_vehicles`) or a TOML file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = VEHICLE_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise ValueError(f"unknown vehicle {name_or_path!r}; valid names: {available_vehicles()}")
    elif not path.exists():
        raise ValueError(f"vehicle file {str(path)!r} does not exist")
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    try:
        return VehicleParams(**data)
    except TypeError as exc:
        raise ValueError(f"vehicle file {str(path)!r}: {exc}") from exc


def as_vehicle(params: VehicleParams | str | None) -> VehicleParams:
    """Accept a :class:`VehicleParams`, a vehicle name, or ``None`` (the default ``bluerov2``)."""
    if params is None:
        return load_vehicle("bluerov2")
    if isinstance(params, VehicleParams):
        return params
    return load_vehicle(params)
