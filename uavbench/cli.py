"""Command line: ``python -m uavbench COMMAND`` (see ``--help`` of each command).

User mistakes (a bad scenario, plan, method name or argument) print one line
on stderr and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .deploy import DeploymentError, deploy
from .evaluator import evaluate
from .plan import Plan, PlanError
from .registry import MethodError, methods
from .scenario import ScenarioError, available_scenarios, load_scenario

USER_ERRORS = (ScenarioError, PlanError, DeploymentError, MethodError, FileNotFoundError)


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=2, default=_json_default))


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# --------------------------------------------------------------------------- commands


def cmd_list(args) -> int:
    from .runner import available_profiles

    info = {"methods": methods(), "scenarios": available_scenarios(),
            "profiles": available_profiles()}
    if args.json:
        _print_json(info)
    else:
        for key, names in info.items():
            print(f"{key}: {', '.join(names)}")
    return 0


def cmd_scenario_show(args) -> int:
    sc = load_scenario(args.name, user_seed=args.user_seed)
    info = {
        "name": sc.name, "version": sc.version, "description": sc.description,
        "hash": sc.hash, "users": sc.n_users, "user_seed": sc.user_seed,
        "area_m": sc.params.area_m, "altitude_m": sc.params.altitude_m,
        "threats": [{"center": t.center, "radius_m": t.radius_m} for t in sc.threats],
        "uavs": sc.n_uavs if sc.n_uavs is not None else f"auto (Algorithm 2, cap {sc.max_uavs})",
        "slots": sc.params.n_slots, "slot_s": sc.params.slot_s,
    }
    if args.csv:
        np.savetxt(args.csv, sc.users, delimiter=",", header="x_m,y_m", comments="", fmt="%.3f")
        info["csv"] = str(args.csv)
    if args.json:
        _print_json(info)
    else:
        for key, value in info.items():
            print(f"{key:12s} {value}")
    return 0


def cmd_deploy(args) -> int:
    sc = load_scenario(args.name, user_seed=args.user_seed)
    takm = deploy(sc, seed=args.seed, clustering="takm", n_uavs=args.n_uavs)
    ckm = deploy(sc, seed=args.seed, clustering="ckm", n_uavs=takm.n_uavs)
    out = {"scenario": sc.name, "n_uavs": takm.n_uavs, "fleet_rule": takm.fleet_rule,
           "takm": takm.to_dict(sc), "ckm": ckm.to_dict(sc)}
    if args.plot:
        from .report.figures import deployment_map

        out["plot"] = [str(p) for p in deployment_map(sc, takm, ckm, args.plot)]
    if args.json:
        _print_json(out)
        return 0
    print(f"{sc.name}: K = {sc.n_users}, M = {takm.n_uavs} ({takm.fleet_rule})")
    radii = sc.threat_radii_m + sc.params.d_safe_m
    for label, dep in (("TAKM", takm), ("CKM", ckm)):
        print(f"\n{label}  (SDNU {np.std(dep.cluster_sizes):.2f})")
        print("  uav  centroid (m)            users  distance to threat centres (m)")
        for m in range(dep.n_uavs):
            c = dep.centroids[m]
            dists = "  ".join(
                f"{d:8.1f}{'*' if d < r else ' '}" for d, r in zip(dep.threat_distance_m[m], radii,
                                                                   strict=True)
            )
            print(f"  {m:3d}  ({c[0]:8.2f}, {c[1]:8.2f})  {dep.cluster_sizes[m]:5d}  {dists}")
    print("\n* inside r + d_safe")
    if args.plot:
        print(f"plot: {', '.join(out['plot'])}")
    return 0


def cmd_evaluate(args) -> int:
    sc = load_scenario(args.scenario, user_seed=args.user_seed)
    plan = Plan.load(args.plan)
    metrics = evaluate(sc, plan).summary()
    if args.json:
        _print_json({"scenario": sc.name, "plan": str(args.plan), **metrics})
    else:
        for key, value in metrics.items():
            print(f"{key:24s} {value:.6g}" if isinstance(value, float) else f"{key:24s} {value}")
    return 0


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m uavbench",
        description="uavbench: threat-aware, energy-efficient UAV deployment benchmark.",
    )
    parser.add_argument("--version", action="version", version=f"uavbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("list", help="registered methods, shipped scenarios and profiles")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("scenario", help="inspect scenarios")
    ssub = p.add_subparsers(dest="scenario_command", required=True, metavar="SUBCOMMAND")
    show = ssub.add_parser("show", help="summary of one scenario")
    show.add_argument("name", help="shipped scenario name or path to a YAML file")
    show.add_argument("--user-seed", type=int, help="draw the users with this seed instead")
    show.add_argument("--csv", type=Path, help="also write the user positions to this CSV")
    show.add_argument("--json", action="store_true", help="print JSON")
    show.set_defaults(func=cmd_scenario_show)

    p = sub.add_parser("deploy", help="TAKM and CKM deployment: M, centroids, threat distances")
    p.add_argument("name", help="shipped scenario name or path to a YAML file")
    p.add_argument("--seed", type=int, default=0, help="clustering seed (default 0)")
    p.add_argument("--n-uavs", type=int, help="fix M instead of the scenario's rule")
    p.add_argument("--user-seed", type=int, help="draw the users with this seed instead")
    p.add_argument("--plot", type=Path, help="draw the deployment map to this PNG")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_deploy)

    p = sub.add_parser("evaluate", help="score a plan (.npz with positions, tx_power_w)")
    p.add_argument("plan", type=Path, help="plan file written by Plan.save or a method run")
    p.add_argument("--scenario", required=True, help="scenario the plan is for")
    p.add_argument("--user-seed", type=int, help="draw the users with this seed instead")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_evaluate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except USER_ERRORS as exc:
        print(f"uavbench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("uavbench: interrupted", file=sys.stderr)
        return 130
