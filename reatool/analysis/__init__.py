"""Analysis of runs: metrics, actuator energy, energy balance."""

from reatool.analysis.energy import (
    ActuatorEnergy,
    EnergyBalance,
    EnergyTotals,
    actuator_energy,
    cumulative_trapezoid,
    energy_balance,
    power_samples,
    result_energy,
    result_energy_totals,
    running_max,
)
from reatool.analysis.metrics import (
    ENERGY_METRICS,
    RunMetrics,
    displacement_force_ratio,
    metric_kind,
    metric_names,
    output_statistics,
    peak,
    rms,
    run_metrics,
)

__all__ = ["ActuatorEnergy", "EnergyBalance", "EnergyTotals", "actuator_energy",
           "cumulative_trapezoid", "energy_balance", "power_samples", "result_energy",
           "result_energy_totals", "running_max", "ENERGY_METRICS",
           "RunMetrics", "displacement_force_ratio", "metric_kind", "metric_names",
           "output_statistics", "peak", "rms", "run_metrics"]
