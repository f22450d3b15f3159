"""An OpenSeesPy script of a model's building, to cross-check reatool in OpenSees.

:func:`write_opensees` writes one standalone Python file (it needs ``openseespy``, not
reatool: ``pip install openseespy`` or ``reatool[opensees]``) that builds the shear
building in OpenSees — one degree of freedom per mass in the ground frame, nodes for the
ground (fixed), the base and stories bottom to top and each mass damper; ``zeroLength``
elements between each level and the one below with an ``Elastic`` material (a linear
story) or a ``BoucWen`` material (a hysteretic one: OpenSees' ``z`` is the seed's
``Dy ν``, so ``γ_OS = γ / Dyⁿ``, ``β_OS = β / Dyⁿ``, ``A``, ``α``, ``n`` unchanged, no
degradation) and a ``Viscous`` one (the story's dashpot); each damper on its host with
its spring and dashpot, plus, with an actuator, the rotor's reflected damping ``B n²``
(added to the dashpot) and reflected inertia ``J n²`` (an ``inerter`` element between
damper and host) — the passive building with the actuator idle (zero torque).  Masses
and everything else in SI.

Run as::

    python model.py --record FILE [--unit g] [--peak VALUE] [--dt DT] --out OUT.csv

it runs the uniform-excitation transient analysis (Newmark, average acceleration; the
record linearly interpolated, zero after its end; ``--peak`` scales it to that peak in
the record's unit, g for AT2 files) and writes a CSV: a header row, the time [s] in the
first column, then every level's displacement relative to the ground [m], bottom to
top (``<level>.disp [m]``, the base first in a base-isolated building).
"""

from __future__ import annotations

import pprint
from pathlib import Path

from reatool import __version__
from reatool.errors import InputError

__all__ = ["opensees_model", "write_opensees", "RECORD_UNITS"]

RECORD_UNITS = {"g": 9.80665, "m/s^2": 1.0, "cm/s^2": 0.01, "mm/s^2": 1e-3,
                "in/s^2": 0.0254, "ft/s^2": 0.3048}
"""Units of the record values the script accepts (SI value of one unit)."""

_RUNNER = Path(__file__).with_name("opensees_script.py")


def opensees_model(model) -> dict:
    """The building as the script's ``MODEL`` table (SI): ``levels`` (base and stories,
    bottom to top: ``name``, ``mass``, ``damping``, ``stiffness``, ``hysteresis``) and
    ``dampers`` (``name``, ``host``, ``mass``, ``damping``, ``stiffness``, ``inertance``
    = J n², ``rotor_damping`` = B n²)."""
    levels = []
    for lv in model.levels:
        hy = lv.hysteresis
        levels.append({"name": lv.name, "mass": lv.mass, "damping": lv.damping,
                       "stiffness": lv.stiffness,
                       "hysteresis": None if hy is None else {
                           k: float(getattr(hy, k)) for k in
                           ("alpha", "A", "beta", "gamma", "n", "yield_displacement")}})
    dampers = []
    for d in model.dampers:
        a = d.actuator
        dampers.append({"name": d.name, "host": d.host, "mass": d.mass,
                        "damping": d.damping, "stiffness": d.stiffness,
                        "inertance": 0.0 if a is None else a.inertia * a.ratio ** 2,
                        "rotor_damping": 0.0 if a is None else a.damping * a.ratio ** 2})
    return {"name": model.name, "levels": levels, "dampers": dampers}


def write_opensees(model, path: str | Path) -> Path:
    """Write the OpenSeesPy script of a model (see the module docstring).

    Parameters
    ----------
    model : Model
        A loaded model (:func:`reatool.load_model`); a study's model with its
        ``hysteresis`` choice applied (:meth:`Model.without_hysteresis`).
    path : str or Path
        The script to write (its directory must exist).

    Raises
    ------
    InputError
        The directory does not exist.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError("the output directory does not exist", str(path), "--out")
    table = pprint.pformat(opensees_model(model), width=96, sort_dicts=False)
    head = (f'"""OpenSeesPy model of {model.name!r}, written by reatool {__version__}.\n\n'
            "Run: python model.py --record FILE [--unit g] [--peak VALUE] [--dt DT] "
            "--out OUT.csv\n(uniform-excitation transient analysis; the CSV holds t [s] and "
            "every level's\ndisplacement relative to the ground [m], bottom to top).  SI "
            'throughout.\n"""\n\nimport argparse\nimport csv\nimport re\nimport sys\n\n'
            f"MODEL = {table}\n\nUNITS = {RECORD_UNITS!r}\n\n")
    runner = _RUNNER.read_text(encoding="utf-8").split("# --- runner ---\n", 1)[1]
    path.write_text(head + runner, encoding="utf-8")
    return path
