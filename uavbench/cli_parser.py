"""The argument parser of :mod:`uavbench.cli`: the top-level parser and one small
builder per command. A builder takes the subparsers and the command's function (its
``func`` default), so this module imports nothing of :mod:`uavbench.cli`."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from .version import __version__

Command = Callable[[argparse.Namespace], int]
"""A command: parsed arguments in, exit status out."""


def _user_seed_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--user-seed", type=int, help="draw the users with this seed instead")


def _json_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print JSON")


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line, like every other error of the CLI."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def top_level() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """The ``python -m uavbench`` parser and its subparsers, with no command yet."""
    parser = _Parser(
        prog="python -m uavbench",
        description="uavbench: threat-aware, energy-efficient UAV deployment benchmark.",
    )
    parser.add_argument("--version", action="version", version=f"uavbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    return parser, sub


def add_list(sub: argparse._SubParsersAction, func: Command) -> None:
    """``list``: registered methods, shipped scenarios, profiles and labels."""
    p = sub.add_parser("list", help="registered methods, shipped scenarios and profiles")
    _json_arg(p)
    p.set_defaults(func=func)


def add_scenario(sub: argparse._SubParsersAction, func: Command) -> None:
    """``scenario show``: one scenario's summary."""
    p = sub.add_parser("scenario", help="inspect scenarios")
    ssub = p.add_subparsers(dest="scenario_command", required=True, metavar="SUBCOMMAND")
    show = ssub.add_parser("show", help="summary of one scenario")
    show.add_argument("name", help="shipped scenario name or path to a YAML file")
    _user_seed_arg(show)
    show.add_argument("--csv", type=Path, help="also write the user positions to this CSV")
    _json_arg(show)
    show.set_defaults(func=func)


def add_deploy(sub: argparse._SubParsersAction, func: Command) -> None:
    """``deploy``: TAKM and CKM deployments of a scenario."""
    p = sub.add_parser("deploy", help="TAKM and CKM deployment: M, centroids, threat distances")
    p.add_argument("name", help="shipped scenario name or path to a YAML file")
    p.add_argument("--seed", type=int, default=0, help="clustering seed (default 0)")
    p.add_argument("--n-uavs", type=int, help="fix M instead of the scenario's rule")
    p.add_argument(
        "--fleet-search",
        choices=("linear", "bisect"),
        help="Algorithm 2's search of M instead of the scenario's deploy.fleet_search: "
        "linear (the paper's, M = 1, 2, ...) or bisect (docs/model.md, City scale)",
    )
    _user_seed_arg(p)
    p.add_argument("--plot", type=Path, help="draw the deployment map to this PNG")
    _json_arg(p)
    p.set_defaults(func=func)


def add_bound(sub: argparse._SubParsersAction, func: Command) -> None:
    """``bound``: certified EE upper bounds of a scenario."""
    p = sub.add_parser(
        "bound", help="certified EE upper bounds of a scenario (and the loiter power sweep)"
    )
    p.add_argument("name", help="shipped scenario name or path to a YAML file")
    p.add_argument("--n-uavs", type=int, help="fix M instead of the scenario's rule")
    _user_seed_arg(p)
    p.add_argument("--jobs", type=int, default=2, help="processes (default %(default)s)")
    p.add_argument(
        "--world-seed",
        type=int,
        help="a disturbed scenario: bound the realised world of this seed (SPEC 11); needed "
        "when wind, walking users or random activity make the world depend on it",
    )
    p.add_argument(
        "--coarse",
        action="store_true",
        help="the generated pool's coarser, still certified settings (fewer power points "
        "and boxes, one slot group per 30 slots): minutes instead of hours on a large world",
    )
    _json_arg(p)
    p.set_defaults(func=func)


def add_evaluate(sub: argparse._SubParsersAction, func: Command) -> None:
    """``evaluate``: score a plan file."""
    p = sub.add_parser("evaluate", help="score a plan (.npz with positions, tx_power_w)")
    p.add_argument("plan", type=Path, help="plan file written by Plan.save or a method run")
    p.add_argument("--scenario", required=True, help="scenario the plan is for")
    _user_seed_arg(p)
    p.add_argument(
        "--force",
        action="store_true",
        help="score a plan saved for another scenario, user seed, M or T",
    )
    p.add_argument(
        "--world-seed",
        type=int,
        help="a scenario with disturbances: score in the world of this seed (a closed-loop "
        "job's seed, an env episode's world_seed); a plan that carries its world seed "
        "needs none, and a different one is an error",
    )
    _json_arg(p)
    p.set_defaults(func=func)


def add_run(sub: argparse._SubParsersAction, func: Command) -> None:
    """``run``: one method on one scenario, stored."""
    p = sub.add_parser("run", help="run one method on one scenario and store its record")
    p.add_argument(
        "method",
        help="registered method name, or a label of the shipped profiles such as sca-mpc "
        "or matd3-takm (its method, settings and controller; `list` shows them all)",
    )
    p.add_argument("--scenario", default="paper", help="scenario name or YAML path")
    p.add_argument("--seed", type=int, default=0, help="method seed (default 0)")
    p.add_argument(
        "--budget",
        help="quick | paper | tuned (the settings `tune` wrote to --out) | handtuned "
        "(matd3, maddpg) (default: a label's own budget, else quick)",
    )
    p.add_argument(
        "--config", nargs="*", action="extend", metavar="KEY=VALUE", help="method settings"
    )
    _user_seed_arg(p)
    p.add_argument("--n-uavs", type=int, help="fix M instead of the scenario's rule")
    p.add_argument(
        "--controller",
        choices=("replay", "track", "replan", "clairvoyant", "auto"),
        help="closed-loop track: fly the method in the scenario's disturbed world "
        "(auto = replan where the method has a feedback form, else replay; clairvoyant = "
        "a reference that is given the realised world and solves the whole horizon in it)",
    )
    p.add_argument("--out", default="runs/single", help="results store (default %(default)s)")
    _json_arg(p)
    p.set_defaults(func=func)


def add_tune(sub: argparse._SubParsersAction, func: Command) -> None:
    """``tune``: tune one method's settings."""
    p = sub.add_parser(
        "tune",
        help="tune one method's settings on training layouts and seeds (Ray Tune + Optuna)",
        description="Tune METHOD on the training user layouts and seeds with Ray Tune's "
        "Optuna searcher (a generated instance on its training instance, never on itself); "
        "trial 0 is the base budget. The best settings go to "
        "<out>/tuned/METHOD.json, which `run --budget tuned --out <out>` and a profile's "
        "`budget: tuned` read. Score the tuned budget on other layouts and seeds. A killed "
        "or interrupted tuning resumes when the same command runs again (the Ray Tune "
        "experiment <out>/tune/METHOD-KEY; delete it to tune afresh).",
    )
    p.add_argument("method", help="registered method name (see `list`)")
    p.add_argument("--scenario", default="paper", help="scenario name or YAML path")
    p.add_argument("--trials", type=int, default=8, help="trials (default %(default)s)")
    p.add_argument(
        "--time-budget-s", type=float, help="stop starting trials after this many seconds"
    )
    p.add_argument("--layouts", default="2,3", help="training user seeds (default %(default)s)")
    p.add_argument("--seeds", default="100", help="training method seeds (default %(default)s)")
    p.add_argument("--budget", default="quick", help="base budget (default %(default)s)")
    p.add_argument(
        "--config", nargs="*", action="extend", metavar="KEY=VALUE", help="fixed method settings"
    )
    p.add_argument("--n-uavs", type=int, help="fix M instead of the scenario's rule")
    p.add_argument(
        "--jobs", type=int, default=1, help="concurrent trials (default 1: reproducible)"
    )
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument("--search-seed", type=int, default=0, help="Optuna sampler seed (default 0)")
    p.add_argument(
        "--train-generator-seed",
        type=int,
        help="a generated (test) instance is tuned on its training instance at this "
        "generator seed, in [2**62, 2**63) (default 2**62); not for other scenarios",
    )
    p.add_argument("--out", default="runs/tune", help="results store (default %(default)s)")
    p.set_defaults(func=func)


def add_run_all(sub: argparse._SubParsersAction, func: Command) -> None:
    """``run-all``: run a profile and report."""
    p = sub.add_parser("run-all", help="run a profile (methods x scenarios x seeds) and report")
    p.add_argument(
        "--profile",
        default="quick",
        help="quick | standard | paper | city | tune | hard | a YAML path (default quick)",
    )
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="process pool on this machine, or Ray tasks (default local)",
    )
    p.add_argument(
        "--address",
        help="Ray cluster address for --executor ray and the profile's tuning "
        "(default: start a local Ray)",
    )
    p.add_argument("--jobs", type=int, help="parallel jobs (default: the number of cores)")
    p.add_argument("--out", help="results store (default runs/<profile>)")
    p.add_argument("--experiments", help="comma-separated experiment names to keep")
    p.add_argument("--methods", help="comma-separated method names or labels to keep")
    p.add_argument("--scenarios", help="comma-separated scenario names or labels to keep")
    p.add_argument("--seeds", help="comma-separated seeds to keep")
    p.add_argument(
        "--shard",
        metavar="K/N",
        help="run part K of N of the (filtered) profile: jobs that share a policy, an "
        "offline solve or a tuning stay together, each bound is computed by one part; "
        "`merge` joins the N stores into what one run-all gives (docs/usage.md)",
    )
    p.add_argument("--no-report", action="store_true", help="skip the report at the end")
    p.add_argument(
        "--wait",
        action="store_true",
        help="when another run-all holds --out, wait for it instead of refusing",
    )
    p.add_argument(
        "--no-bounds",
        action="store_true",
        help="skip the certified EE bounds of experiments with `bounds: true` "
        "(the report then shows no gap)",
    )
    p.add_argument("--pdf", action="store_true", help="also write the report's figures as PDF")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print, per experiment and method, the jobs the store has finished and left "
        "and the core-hours left (from the store's measured job times, else from documented "
        "estimates), and exit without running or writing anything",
    )
    p.set_defaults(func=func)


def add_report(sub: argparse._SubParsersAction, func: Command) -> None:
    """``report``: the report of a results store."""
    p = sub.add_parser(
        "report", help="REPORT.md, tables.tex, index.html and figures from a results store"
    )
    p.add_argument("results", type=Path, help="results store directory (run-all --out)")
    p.add_argument("--pdf", action="store_true", help="also write figures as PDF")
    p.add_argument(
        "--publish",
        type=Path,
        metavar="DIR",
        help="then copy the report (REPORT.md, tables.tex, index.html, figures/, not the "
        "store) into DIR, e.g. reports/quick to republish the committed quick report",
    )
    p.set_defaults(func=func)


def add_merge(sub: argparse._SubParsersAction, func: Command) -> None:
    """``merge``: copy other stores' jobs into one."""
    p = sub.add_parser(
        "merge",
        help="copy into DEST the finished, verified jobs (and bounds, scenario facts, "
        "cached policies and plans) of other stores that DEST lacks",
    )
    p.add_argument("dest", type=Path, help="the store to merge into (created if absent)")
    p.add_argument("sources", type=Path, nargs="+", help="stores to copy from")
    p.add_argument(
        "--wait",
        action="store_true",
        help="when a run-all holds DEST, wait for it instead of refusing",
    )
    p.set_defaults(func=func)


def add_generate(sub: argparse._SubParsersAction, func: Command, epilog: str) -> None:
    """``generate``: write a generated instance (:mod:`uavbench.generator`)."""
    p = sub.add_parser(
        "generate",
        help="write a generated scenario instance (families and knobs: generate --help)",
        description="Write the scenario instance of FAMILY at --seed, with --set knob=value "
        "over the family's defaults. Same family, knobs and seed: same bytes.",
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("family", metavar="FAMILY", help="a family (below)")
    p.add_argument("--seed", type=int, required=True, help="the instance's generator seed")
    p.add_argument(
        "--set",
        action="append",
        metavar="KNOB=VALUE",
        dest="knobs",
        help="a knob over the family's default (repeatable; the knobs are below)",
    )
    p.add_argument("--out", type=Path, help="the YAML file to write (default: print it)")
    p.add_argument("--force", action="store_true", help="replace a different existing --out")
    p.set_defaults(func=func)


def add_pool(sub: argparse._SubParsersAction, func: Command) -> None:
    """``pool``: write a pool of generated instances and its profile (:mod:`uavbench.pool`)."""
    p = sub.add_parser(
        "pool",
        help="write a pool of generated instances and the profile that runs it",
        description="Write --size generated instances under OUT/instances/ and OUT/profile.yaml; "
        "run it with `python -m uavbench run-all --profile OUT/profile.yaml` from this folder.",
    )
    p.add_argument("--size", type=int, default=200, help="instances to draw (default 200)")
    p.add_argument("--seed", type=int, default=0, help="the pool's design seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("runs/pool-instances"), help="folder")
    p.add_argument(
        "--families",
        help="comma-separated families drawn in turn (default: four static, then walking, "
        "popup, windy, storm)",
    )
    p.set_defaults(func=func)


def add_hard_set(sub: argparse._SubParsersAction, func: Command) -> None:
    """``hard-set``: the hard set from tiered pool stores (:mod:`uavbench.report.hardset`)."""
    p = sub.add_parser(
        "hard-set",
        help="choose a hard set from pool stores: instances, cards and best-known plans",
        description="Tier the instances of the pool stores (each a run-all of a `pool` profile) "
        "and write the chosen ones with their best-known plans and one-line cards under --out.",
    )
    p.add_argument("stores", nargs="+", type=Path, help="pool stores (run-all --out folders)")
    p.add_argument("--out", type=Path, required=True, help="folder to write the set into")
    p.add_argument("--size", type=int, default=24, help="instances (default 24)")
    p.add_argument("--min-hard", type=int, default=8, help="hard instances first (default 8)")
    p.set_defaults(func=func)
