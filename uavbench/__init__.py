"""uavbench: threat-aware, energy-efficient UAV deployment benchmark.

Core API (see docs/architecture.md). Importing this package pulls in numpy,
scipy and PyYAML only; methods, their solvers and torch load lazily.
"""

from .deploy import Deployment, DeploymentError, deploy
from .evaluator import Metrics, SlotMetrics, evaluate, evaluate_batch, reward_eq22, slot_metrics
from .methods import MethodSpec, Problem, Result, Solution, make_problem, run_method
from .params import SystemParams
from .plan import Plan, PlanError, identity_mismatch, plan_identity, read_plan_identity
from .registry import MethodError, methods
from .scenario import Scenario, ScenarioError, Threat, available_scenarios, load_scenario
from .version import __version__


def parallel_env(scenario, seed: int | None = None, **kwargs):
    """PettingZoo ParallelEnv on the shared evaluator (imports pettingzoo lazily)."""
    # lazy: pettingzoo and gymnasium are an optional extra; import uavbench stays light
    from .pettingzoo_env import parallel_env as _parallel_env

    return _parallel_env(scenario, seed=seed, **kwargs)


__all__ = [
    "Deployment",
    "DeploymentError",
    "MethodError",
    "MethodSpec",
    "Metrics",
    "Plan",
    "PlanError",
    "identity_mismatch",
    "plan_identity",
    "read_plan_identity",
    "Problem",
    "Result",
    "Scenario",
    "Solution",
    "make_problem",
    "methods",
    "parallel_env",
    "run_method",
    "ScenarioError",
    "SlotMetrics",
    "SystemParams",
    "Threat",
    "available_scenarios",
    "deploy",
    "evaluate",
    "evaluate_batch",
    "load_scenario",
    "reward_eq22",
    "slot_metrics",
    "__version__",
]
