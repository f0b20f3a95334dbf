"""The data files equal the Model page's tables (docs/model.md), value for value.

The page is the reference a reader checks the simulator against: the vehicle TOMLs
(``rov_gym/vehicles/*.toml``), the actuators' thrust limits and dynamics, and the allocation matrix are
parsed from its tables and compared with what ``rov_gym`` loads. A changed number on either side (e.g. the
T200's limits reversed to -50/+40 N) fails here.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from rov_gym import available_vehicles, load_vehicle
from rov_gym.actuators import ACTUATORS, HEAVY_ALLOCATION, make_actuator, transfer_function_to_state_space
from rov_gym.params import VEHICLE_DIR

MODEL_PAGE = Path(__file__).resolve().parents[1] / "docs" / "model.md"
VECTOR_KEYS = ("inertia", "r_g", "r_b", "added_mass", "linear_damping", "quadratic_damping")
SCALAR_KEYS = ("mass", "weight", "buoyancy")


def _table(marker: str) -> list[list[str]]:
    """The rows (cells stripped, header and rule excluded) of the Markdown table after ``<!-- marker: ... -->``."""
    lines = MODEL_PAGE.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"<!-- {marker}:"))
    rows = []
    for line in lines[start + 1:]:
        if not line.strip():
            if rows:
                break
            continue
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    assert len(rows) > 2, f"no table after the {marker} marker in {MODEL_PAGE}"
    return [rows[0]] + rows[2:]  # header, then the body without the |---| rule


def _numbers(cell: str) -> np.ndarray:
    """``"0, 0, −0.01"`` -> array; the page writes the minus sign as U+2212."""
    return np.array([float(v.replace("\u2212", "-")) for v in cell.split(",")])


def _name(cell: str) -> str:
    return cell.strip("`")


def _vehicle_table() -> dict[str, dict[str, np.ndarray]]:
    header, *body = _table("vehicle-table")
    names = [_name(h) for h in header[3:]]
    table: dict[str, dict[str, np.ndarray]] = {n: {} for n in names}
    for row in body:
        for name, cell in zip(names, row[3:], strict=True):
            table[name][_name(row[0])] = _numbers(cell)
    return table


def test_the_page_lists_every_shipped_vehicle_and_every_parameter() -> None:
    table = _vehicle_table()
    assert sorted(table) == available_vehicles()
    for name, values in table.items():
        assert sorted(values) == sorted(SCALAR_KEYS + VECTOR_KEYS), name


@pytest.mark.parametrize("name", available_vehicles())
def test_vehicle_toml_equals_the_model_page(name: str) -> None:
    documented = _vehicle_table()[name]
    data = tomllib.loads((VEHICLE_DIR / f"{name}.toml").read_text(encoding="utf-8"))
    loaded = load_vehicle(name)
    for key in SCALAR_KEYS + VECTOR_KEYS:
        expected = documented[key] if key in VECTOR_KEYS else documented[key][0]
        np.testing.assert_array_equal(np.asarray(data[key], dtype=float), expected, err_msg=f"{name}.toml {key}")
        np.testing.assert_array_equal(getattr(loaded, key), expected, err_msg=f"load_vehicle({name!r}).{key}")


def _actuator_table() -> dict[str, dict[str, str]]:
    header, *body = _table("actuator-table")
    return {_name(row[0]): dict(zip(header, row, strict=True)) for row in body}


def test_the_page_lists_every_actuator() -> None:
    assert sorted(_actuator_table()) == sorted(ACTUATORS)


@pytest.mark.parametrize("name", ACTUATORS)
def test_actuator_limits_and_dynamics_equal_the_model_page(name: str) -> None:
    row = _actuator_table()[name]
    act = make_actuator(name)
    n = act.n_actuators
    assert int(row["thrusters"].split()[0].rstrip(",")) == n
    np.testing.assert_array_equal(act.u_min, np.broadcast_to(_numbers(row["u_min"]), n), err_msg=f"{name} u_min")
    np.testing.assert_array_equal(act.u_max, np.broadcast_to(_numbers(row["u_max"]), n), err_msg=f"{name} u_max")
    num, den = _numbers(row["dynamics numerator"]), _numbers(row["dynamics denominator"])
    if len(den) == 1:  # a static gain: no actuator state
        assert act.order == 0 and act.D == num[0] / den[0], f"{name} dynamics"
        return
    A, B, C, D = transfer_function_to_state_space(list(num), list(den))
    for got, want, what in ((act.A, A, "A"), (act.B, B, "B"), (act.C, C, "C")):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0, err_msg=f"{name} dynamics {what}")
    assert act.D == pytest.approx(D, rel=1e-12), f"{name} dynamics D"


def test_allocation_matrix_equals_the_model_page() -> None:
    header, *body = _table("allocation-table")
    assert [r[0] for r in body] == ["X", "Y", "Z", "K", "M", "N"] and header[1:] == [f"T{i}" for i in range(1, 9)]
    documented = np.array([_numbers(", ".join(r[1:])) for r in body])
    np.testing.assert_array_equal(HEAVY_ALLOCATION, documented)
    for name in ("benzon", "t200"):
        np.testing.assert_array_equal(make_actuator(name).allocation, documented, err_msg=name)


def test_the_check_fails_on_reversed_t200_limits(monkeypatch: pytest.MonkeyPatch) -> None:
    """The pin bites: the T200's limits reversed to -50/+40 N no longer match the page."""
    import rov_gym.actuators as actuators

    real = actuators.make_actuator

    def reversed_t200(name: str, **kw: object) -> actuators.Actuator:
        act = real(name, **kw)
        if name == "t200":
            return actuators.Actuator(act.name, act.allocation, -act.u_max, -act.u_min, act.A, act.B, act.C, act.D)
        return act

    monkeypatch.setitem(globals(), "make_actuator", reversed_t200)
    with pytest.raises(AssertionError, match="t200 u_min"):
        test_actuator_limits_and_dynamics_equal_the_model_page("t200")
