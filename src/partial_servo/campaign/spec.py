"""Campaign files: a base scenario, a number of trials, a master seed, distributions over the
scenario's ``--set`` paths and variants run on the same draws.

The file (YAML, loaded and checked with the same error contract as a scenario: one-line
:class:`partial_servo.scenario.ScenarioError` messages that name the key)::

    scenario: ../rod_3d_fewest_looks.yaml      # relative to this file
    trials: 1000
    seed: 2026
    distributions:                             # any --set path of the scenario
      camera.theta0: !Uniform {low: -1.0, high: 1.0}
      task.p0: !Uniform {low: [-0.08, -0.08, -0.08, -0.4, -0.4], high: [0.08, 0.08, 0.08, 0.4, 0.4]}
      calibration.r_error: !Normal {mean: 0.0, std: 0.05}
      policy.first_direction: !Choice {values: [1.0, -1.0]}
      camera.pixel_noise: !Fixed {value: 0.5}
      camera.seed: !Seed {}                    # an integer seed of its own per trial
    variants:                                  # name -> overrides, all run on each trial's draws
      seed_paper: {controller.name: jacobian, policy.name: paper}
      estimating_active: {controller.name: estimating, policy.name: active}

Draws are reproducible and independent of everything but (seed, trial, path): trial i's value
of a path comes from ``numpy.random.default_rng([seed, i, crc32(path)])``. So the draws do not
depend on the worker count, on the order trials finish in, on the number of trials (a campaign
of 50 trials draws the first 50 of a campaign of 1,000) nor on the other distributions.
"""

import copy
import hashlib
import json
import os
import zlib
from dataclasses import dataclass, field

import numpy as np

from partial_servo.scenario import ScenarioError, load_scenario, variant
from partial_servo.scenario.loading import one_line, read_text, read_yaml

KEYS = ("scenario", "trials", "seed", "distributions", "variants")
DISTRIBUTIONS = {
    "!Uniform": ("low", "high"),
    "!Normal": ("mean", "std"),
    "!Choice": ("values",),
    "!Fixed": ("value",),
    "!Seed": (),
}
MAX_TRIALS = 10_000_000


@dataclass(frozen=True)
class Distribution:
    """One path's distribution: ``kind`` (the tag without '!') and its parameters.

    Uniform: low, high (scalars or equal-length lists; low < high componentwise). Normal: mean,
    std (std > 0). Choice: values (a non-empty list, drawn with equal probability). Fixed:
    value. Seed: an integer in [0, 2^31) of its own per trial (for camera.seed and other seeds).
    """

    kind: str
    params: dict

    def draw(self, rng):
        p = self.params
        if self.kind == "Uniform":
            low, high = np.asarray(p["low"], float), np.asarray(p["high"], float)
            return _python(rng.uniform(low, high))
        if self.kind == "Normal":
            return _python(rng.normal(np.asarray(p["mean"], float), np.asarray(p["std"], float)))
        if self.kind == "Choice":
            return copy.deepcopy(p["values"][int(rng.integers(len(p["values"])))])
        if self.kind == "Fixed":
            return copy.deepcopy(p["value"])
        return int(rng.integers(0, 2**31))

    def central(self):
        """A typical value (the midpoint, the mean, the first choice, the value, seed 0): what
        the file check tries on the base scenario."""
        p = self.params
        if self.kind == "Uniform":
            return _python(0.5 * (np.asarray(p["low"], float) + np.asarray(p["high"], float)))
        if self.kind == "Normal":
            return _python(np.asarray(p["mean"], float))
        if self.kind == "Choice":
            return copy.deepcopy(p["values"][0])
        return copy.deepcopy(p["value"]) if self.kind == "Fixed" else 0


@dataclass
class Campaign:
    """A loaded campaign (see the module's docstring). ``path``: the file; ``scenario_path``:
    the base scenario, resolved; ``base``: the base scenario loaded; ``fingerprint``: the
    sha256 of everything that defines the draws and the runs except ``trials`` (so that
    ``--trials`` and a changed trial count can resume a folder)."""

    path: str
    scenario_path: str
    trials: int
    seed: int
    distributions: dict = field(default_factory=dict)
    variants: dict = field(default_factory=dict)
    base: object = None
    scenario_text: str = ""
    fingerprint: str = ""

    @property
    def scenario_source(self):
        """What each trial loads: the base scenario's text and the folder its relative paths start
        from (:class:`partial_servo.campaign.trial.ScenarioSource`)."""
        from partial_servo.campaign.trial import ScenarioSource

        return ScenarioSource(self.scenario_text, os.path.dirname(self.scenario_path))

    def draws(self, trial):
        """{path: value} of trial ``trial`` (plain Python values, in the file's order)."""
        return {
            path: dist.draw(np.random.default_rng([self.seed, trial, zlib.crc32(path.encode())]))
            for path, dist in self.distributions.items()
        }

    def overrides(self, trial, variant_name):
        """The overrides of one run: trial ``trial``'s draws, then the variant's own."""
        return {**self.draws(trial), **self.variants[variant_name]}


def _python(value):
    return value.tolist() if isinstance(value, np.ndarray) else float(value)


def _require(condition, message):
    if not condition:
        raise ScenarioError(message)


def _number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)


def _numbers(value):
    """A finite number or a non-empty list of them."""
    if isinstance(value, list):
        return bool(value) and all(_number(v) for v in value)
    return _number(value)


def _distribution(path, raw, where):
    at = f"{where}: distributions: {path}"
    _require(
        isinstance(raw, dict) and raw.get("_tag") in DISTRIBUTIONS,
        f"{at}: expected one of {', '.join(DISTRIBUTIONS)} (e.g. !Uniform {{low: 0, high: 1}}); got {raw!r}",
    )
    tag = raw["_tag"]
    params = {k: v for k, v in raw.items() if k != "_tag"}
    expected = DISTRIBUTIONS[tag]
    unknown = sorted(set(params) - set(expected))
    missing = [k for k in expected if k not in params]
    if unknown:
        raise ScenarioError(f"{at}: {tag} has no key {unknown[0]!r} (it takes {', '.join(expected) or 'none'})")
    _require(not missing, f"{at}: {tag} needs {', '.join(missing)}")
    kind = tag[1:]
    if kind in ("Uniform", "Normal"):
        a, b = (params[k] for k in expected)
        _require(_numbers(a) and _numbers(b), f"{at}: {', '.join(expected)} must be finite numbers or lists of them")
        _require(np.shape(a) == np.shape(b), f"{at}: {expected[0]} and {expected[1]} must have the same length")
        if kind == "Uniform":
            _require(
                np.all(np.asarray(a, float) < np.asarray(b, float)),
                f"{at}: the range is empty: low must be below high (got low {a}, high {b})",
            )
        else:
            _require(np.all(np.asarray(b, float) > 0.0), f"{at}: std must be positive (got {b})")
    if kind == "Choice":
        _require(isinstance(params["values"], list) and params["values"], f"{at}: values must be a non-empty list")
    return Distribution(kind, params)


# What a distribution's check tries of it on the base scenario (Distribution.central), by kind.
_TRIED = {"Uniform": "its midpoint", "Normal": "its mean", "Choice": "the value", "Fixed": "its value", "Seed": "seed"}


def _refused(scenario, changes):
    """The one-line reason ``scenario`` with ``changes`` is refused, or None."""
    try:
        variant(scenario, changes, warn=False)
    except ScenarioError as error:
        return one_line(error).removeprefix("variant: ")
    return None


def _check_distributions(campaign, path):
    """Try each distribution alone on the base scenario: its typical value (every value of a
    !Choice). A value refused there and with every variant is the distribution's fault (a
    misspelt path, a value out of range), named by its entry rather than blamed on a variant."""
    for key, dist in campaign.distributions.items():
        tried = [dist.central()] + (list(dist.params["values"][1:]) if dist.kind == "Choice" else [])
        for value in tried:
            reason = _refused(campaign.base, {key: value})
            if reason is None or any(
                _refused(campaign.base, {key: value, **overrides}) is None for overrides in campaign.variants.values()
            ):
                continue
            raise ScenarioError(f"{path}: distributions: {key}: !{dist.kind} ({_TRIED[dist.kind]} {value!r}): {reason}")


def _sha256(*texts):
    digest = hashlib.sha256()
    for text in texts:
        digest.update(text.encode("utf-8"))
        digest.update(b"\0")
    return digest.hexdigest()


def load_campaign(path, trials=None):
    """Load and check a campaign file; ``trials`` (the command line's ``--trials``) overrides
    the file's count. Every distribution's path and every variant is tried on the base
    scenario (trial 0's draws), so a wrong path or value is refused here, naming it.

    Raises:
        ScenarioError: one line naming the file and the key.
    """
    _, raw = read_yaml(
        path, "campaign", "a campaign needs scenario, trials, seed, distributions (see diagrams/campaigns/*.yaml)"
    )
    _require(isinstance(raw, dict), f"{path}: expected a mapping of campaign keys ({', '.join(KEYS)})")
    unknown = sorted(set(raw) - set(KEYS))
    if unknown:
        raise ScenarioError(f"{path}: unknown key {unknown[0]!r}; a campaign has {', '.join(KEYS)}")
    for key in ("scenario", "trials", "seed"):
        _require(key in raw, f"{path}: missing key {key!r}")
    _require(isinstance(raw["scenario"], str), f"{path}: scenario must be a file name")
    count = raw["trials"] if trials is None else trials
    where = "--trials" if trials is not None else f"{path}: trials"
    _require(
        isinstance(count, int) and not isinstance(count, bool) and 1 <= count <= MAX_TRIALS,
        f"{where} must be a whole number in [1, {MAX_TRIALS}]; got {count!r}",
    )
    _require(
        isinstance(raw["seed"], int) and not isinstance(raw["seed"], bool) and 0 <= raw["seed"] < 2**63,
        f"{path}: seed must be a whole number >= 0; got {raw['seed']!r}",
    )
    distributions = raw.get("distributions") or {}
    variants = raw.get("variants") or {"default": {}}
    _require(isinstance(distributions, dict), f"{path}: distributions must map --set paths to distributions")
    _require(
        isinstance(variants, dict) and all(isinstance(v, dict) or v is None for v in variants.values()),
        f"{path}: variants must map names to {{path: value}} overrides",
    )
    for name in variants:
        _require(
            isinstance(name, str) and name.replace("_", "").replace("-", "").isalnum(),
            f"{path}: variant name {name!r} must be letters, digits, '_' or '-'",
        )
    scenario_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), raw["scenario"]))
    base = load_scenario(scenario_path)
    scenario_text = read_text(scenario_path, "scenario")
    campaign = Campaign(
        path=path,
        scenario_path=scenario_path,
        trials=count,
        seed=raw["seed"],
        distributions={p: _distribution(p, d, path) for p, d in distributions.items()},
        variants={name: dict(v or {}) for name, v in variants.items()},
        base=base,
        scenario_text=scenario_text,
    )
    identity = {k: v for k, v in raw.items() if k != "trials"}
    campaign.fingerprint = _sha256(json.dumps(identity, sort_keys=True, default=str), scenario_text)
    _check_distributions(campaign, path)
    central = {p: d.central() for p, d in campaign.distributions.items()}
    for name, overrides in campaign.variants.items():
        try:
            variant(base, {**central, **overrides}, warn=False)
        except ScenarioError as error:
            raise ScenarioError(
                f"{path}: variant {name!r} on the distributions' typical values: {one_line(error)}"
            ) from None
    return campaign
