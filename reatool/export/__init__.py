"""Hand results to the tools around reatool.

- :mod:`.linear`: the linearised model (and a controller's gain) as SI matrices with
  names and units, written as npz, mat or json;
- :mod:`.systems`: python-control and scipy systems (:func:`to_control`,
  :func:`to_scipy`, :func:`controller_system`);
- :mod:`.names`: the python-control renaming of signal names (``.`` → ``__``) and its
  inverse; SI units per signal;
- :mod:`.ccode`: a controller's sample law as standalone C (CasADi code generation);
- :mod:`.mpc_c`: an MPC controller as standalone C (OSQP code generation);
- :mod:`.opensees`: an OpenSeesPy script of the building;
- :mod:`.histories`: time histories as NetCDF / CSV / NPZ with units, tables as Parquet
  with a units sidecar.
"""

from reatool.export.ccode import CExport, c_identifier, compile_shared, write_c
from reatool.export.linear import LinearModel, controller_design, linear_model
from reatool.export.names import from_control_name, signal_units, to_control_name
from reatool.export.opensees import write_opensees
from reatool.export.systems import controller_gains, controller_system, to_control, to_scipy

__all__ = ["LinearModel", "linear_model", "controller_design", "to_control", "to_scipy",
           "controller_system", "controller_gains", "to_control_name", "from_control_name",
           "signal_units", "CExport", "c_identifier", "write_c", "compile_shared",
           "write_opensees"]
