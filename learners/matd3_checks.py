"""The checks of :class:`uavbench.learners.matd3.MATD3Config`'s fields, called by its
``__post_init__`` in this order (the first error raised is reported): one line naming
the field, a :class:`~uavbench.settings.SettingsError`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from uavbench.env import ACTIONS, INITS, OBSERVATIONS
from uavbench.generator import training_seed_error
from uavbench.settings import SettingsError, check_bools, check_choice, check_numbers

if TYPE_CHECKING:
    from uavbench.learners.matd3 import MATD3Config

CRITICS = ("joint", "mean_field")
TIME_LIMITS = ("bootstrap", "terminal")


def check_hidden_widths(cfg: MATD3Config) -> None:
    """Actor and critic widths (paper: 3 x 256): positive ints; lists from YAML / JSON -> tuples."""
    for name in ("actor_hidden", "critic_hidden"):
        widths = getattr(cfg, name)
        if (
            not isinstance(widths, (list, tuple))
            or not widths
            or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in widths)
        ):
            raise SettingsError(
                f"matd3: {name} must be a list of positive integer widths, got {widths!r}"
            )
        object.__setattr__(cfg, name, tuple(widths))


def check_env_options(cfg: MATD3Config) -> None:
    """Start, observation and action of :mod:`uavbench.env`; residual actions need a deployment."""
    check_choice(cfg, "init", INITS)
    check_choice(cfg, "observation", OBSERVATIONS)
    check_choice(cfg, "action", ACTIONS)
    check_numbers(cfg, "residual_scale", "power_residual", low=0.0, high=1.0)
    check_numbers(cfg, "residual_penalty", low=0.0)
    if cfg.action == "residual" and cfg.init not in ("takm", "ckm"):
        raise SettingsError(
            f"matd3: action residual loiters around the deployment; init must be takm "
            f"or ckm, got {cfg.init!r}"
        )


def check_train_layouts(cfg: MATD3Config) -> None:
    """User seeds >= 0 (list -> tuple), each layout starting from its own deployment."""
    layouts = cfg.train_layouts
    if not isinstance(layouts, (list, tuple)) or not all(
        isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in layouts
    ):
        raise SettingsError(
            f"matd3: train_layouts must be a list of user seeds (integers >= 0), got {layouts!r}"
        )
    object.__setattr__(cfg, "train_layouts", tuple(layouts))
    if layouts and cfg.train_disturbances is not None:
        raise SettingsError("matd3: train_layouts cannot be combined with train_disturbances")
    if layouts and cfg.init not in ("takm", "ckm"):
        raise SettingsError(
            "matd3: train_layouts start from each layout's deployment; init must be "
            f"takm or ckm, got {cfg.init!r}"
        )


def check_critic_options(cfg: MATD3Config) -> None:
    """Critic input, last-slot TD target and actor sharing; mean_field is one shared critic."""
    check_choice(cfg, "critic", CRITICS)
    check_choice(cfg, "time_limit", TIME_LIMITS)
    check_bools(cfg, "share_actor")
    if cfg.critic == "mean_field" and cfg.critic_per_agent:
        raise SettingsError(
            "matd3: critic mean_field is one shared critic; set critic_per_agent false"
        )


def check_train_sources(cfg: MATD3Config) -> None:
    """Train scenario and checkpoint folder (non-empty strings or None), disturbances mapping."""
    for name in ("train_scenario", "checkpoint_dir"):
        value = getattr(cfg, name)
        if value is not None and (not isinstance(value, str) or not value):
            raise SettingsError(
                f"matd3: {name} must be a non-empty string (a name or a path) or null, "
                f"got {value!r}"
            )
    both = cfg.train_generator_seed is not None and cfg.train_scenario is not None
    error = training_seed_error(cfg.train_generator_seed) or (
        both and "give train_scenario or train_generator_seed, not both"
    )
    if error:
        raise SettingsError(f"matd3: {error}")
    if cfg.train_disturbances is not None and not isinstance(cfg.train_disturbances, dict):
        raise SettingsError(
            "matd3: train_disturbances must be a disturbances mapping or null, got "
            f"{cfg.train_disturbances!r}"
        )
