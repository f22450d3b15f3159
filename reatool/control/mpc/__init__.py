"""Model predictive control: the controller (:mod:`.controller`), its linear
formulation (:mod:`.problem`, :mod:`.model`) and the back ends sharing it
(:mod:`.backend`; :mod:`.osqp_backend`, :mod:`.cvxpy_backend`, :mod:`.nlp`)."""

from reatool.control.mpc.backend import MPCBackend, MPCSolution
from reatool.control.mpc.controller import BACKENDS, MPCController, make_backend, nmpc_ipopt
from reatool.control.mpc.model import DiscreteModel, discretize, output_weights
from reatool.control.mpc.problem import MPCProblem

__all__ = ["MPCController", "MPCProblem", "MPCSolution", "MPCBackend", "DiscreteModel",
           "discretize", "output_weights", "make_backend", "nmpc_ipopt", "BACKENDS"]
