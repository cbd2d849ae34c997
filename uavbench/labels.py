"""The method labels the shipped profiles (and so the reports) use, e.g. ``sca-mpc`` or
``matd3-takm``: each is a registered method with settings and, in a closed-loop
experiment, a controller. ``python -m uavbench run LABEL`` runs the label as the
profiles define it, and ``list`` shows what each label is."""

from __future__ import annotations

from dataclasses import dataclass, field

from .jobs import available_profiles, load_profile
from .registry import METHODS, get_method

EXPERIMENT_SETTINGS = ("train_scenario",)
"""Settings that belong to an experiment, not to the label (a learner trained on another
scenario, for unseen layouts): left out of what ``run LABEL`` runs."""


@dataclass(frozen=True)
class Label:
    """What a profile label stands for."""

    label: str
    method: str
    config: dict = field(default_factory=dict)
    """The label's settings, less :data:`EXPERIMENT_SETTINGS`."""
    budget: str | None = None
    """The label's own budget (``tuned`` for a ``-tuned`` label), None: the run's."""
    controller: str | None = None
    """The closed-loop controller (``replan``, ``track``, ``replay``, or ``auto``: replan
    where the method has a feedback form, as the job resolves it) when every experiment
    that uses the label flies it in the closed loop with that controller; None
    when it is (also) part of the static benchmark."""
    profiles: tuple[str, ...] = ()
    """The shipped profiles that use it."""

    def describe(self) -> str:
        """E.g. "sca, closed loop with controller replan (profiles paper, quick)"."""
        parts = [self.method]
        parts += [f"{k}={v}" for k, v in sorted(self.config.items())]
        if self.budget is not None:
            parts.append(f"budget {self.budget}")
        if self.controller is not None:
            parts.append(f"closed loop with controller {self.controller}")
        where = f"profile{'s' if len(self.profiles) > 1 else ''} {', '.join(self.profiles)}"
        return f"{', '.join(parts)} ({where})"


def _entries():
    """(profile, label, method, config, budget, controller) of every labelled method entry
    of the shipped profiles; the controller as the profile gives it (``auto`` when it
    names none), None in a static experiment."""
    for name in available_profiles():
        for exp in load_profile(name)["experiments"]:
            if exp["methods"] == "all":
                continue
            for entry in exp["methods"]:
                if isinstance(entry, str) or entry.get("label", entry["method"]) in METHODS:
                    continue
                config = {
                    k: v for k, v in entry.get("config", {}).items() if k not in EXPERIMENT_SETTINGS
                }
                controller = entry.get("controller", "auto") if exp.get("closed_loop") else None
                yield name, entry["label"], entry["method"], config, entry.get("budget"), controller


def _one_controller(method: str, controllers: set) -> str | None:
    """The label's controller when every use flies it with one: ``auto`` where every use
    leaves it to the method (the job resolves it), else the one named, ``auto`` counting
    as that one only where the method resolves it so (the spec is imported only then);
    None when a use is static (None in the set) or two differ."""
    named = controllers - {"auto"}
    if not named:
        return "auto" if controllers else None
    if len(named) > 1 or None in named:
        return None
    (only,) = named
    if "auto" in controllers:
        resolved = "replan" if get_method(method).controller is not None else "replay"
        if resolved != only:
            return None
    return only


def profile_labels() -> dict[str, Label]:
    """Every label of the shipped profiles that is not itself a method name, by label. A
    label the profiles define in two different ways (other method, settings or budget) is
    left out: ``run`` could not tell which is meant."""
    seen: dict[str, dict] = {}
    for profile, label, method, config, budget, controller in _entries():
        what = (method, config, budget)
        slot = seen.setdefault(label, {"what": what, "controllers": set(), "profiles": []})
        if slot["what"] != what:
            slot["clash"] = True
        slot["controllers"].add(controller)
        if profile not in slot["profiles"]:
            slot["profiles"].append(profile)
    out = {}
    for label, slot in sorted(seen.items()):
        if slot.get("clash"):
            continue
        method, config, budget = slot["what"]
        controller = _one_controller(method, slot["controllers"])
        out[label] = Label(label, method, config, budget, controller, tuple(slot["profiles"]))
    return out


def resolve(
    name: str, config: dict, budget: str | None, controller: str | None
) -> tuple[str, dict, str, str | None]:
    """What ``run NAME`` runs: (method, settings, budget, controller). A registered method
    as given; a profile label as its method, with the given settings on top of the
    label's, the given budget else the label's else ``quick``, and its controller (a
    different one given is refused). An unknown name is passed on, to be refused with
    the list of methods by the job's validation."""
    label = None if name in METHODS else profile_labels().get(name)
    if label is None:
        return name, config, budget or "quick", controller
    if controller and label.controller not in (None, "auto") and controller != label.controller:
        raise ValueError(
            f"{name} is {label.method} with controller {label.controller}; "
            f"--controller {controller} contradicts it (run {label.method} instead)"
        )
    chosen = budget or label.budget or "quick"
    return label.method, {**label.config, **config}, chosen, controller or label.controller
