"""What kind of machine is this? The plant's structure, chosen from the log.

A :class:`Structure` says which parts the learned plant has:

* **command only**: dW/dt = A(c), the paper's ASAMI plant (``Structure()``);
* **drift**: dW/dt = A(c) + D(W), D in a basis (``Structure(drift=Polynomial(1))``): Newton
  cooling, drag, a tank's outflow;
* **lags** (the Kalman estimator's lag states, :class:`~asami_prob.estimators.options.Lag`): the
  rate lagging the command, dr/dt = (A(c) - r) / tau_a (``Structure(actuation_lag="learn")``,
  short form ``lag``), the sensed state lagging the state, dL/dt = (W - L) / tau_s
  (``Structure(sensing_lag="learn")``, ``sensor-lag``); each off by default, tau learned or given
  (``lag:0.25``). Short forms combine with ``+``: ``lag+sensor-lag``. Not with a drift yet (the
  estimator refuses it; such a candidate scores as failed).

:func:`choose_structure` fits every candidate on the first ``1 - holdout`` of a log, scores
each by how well it predicts the readings of the rest (a part it was not fitted on), keeps the
simplest candidate that is not worse than the best by more than the statistics say, refits that
one on the whole log and returns it, the choice and every score attached.

Criteria (all on the held-out readings, in reading units, so that candidates whose states are
in different gauges compare alike; :func:`asami_prob.predict` makes the predictions):

``"free"``
    The free run: the learned plant driven by the held-out commands alone, from an initial
    state taken from the first held-out readings; loss = squared error of each predicted
    reading. The prediction a plan or a simulation uses, and the one a wrong plant structure
    spoils most (a missing drift makes the free run walk away; a needless one bends it).
``"k"``
    k steps ahead (:func:`asami_prob.diagnostics.default_horizon` of the held-out part): the
    frozen filter's estimate ``k`` earlier, integrated over the commands.
``"likelihood"``
    The frozen filter's one-step predictive log-likelihood of each held-out reading (Gaussian,
    the predicted reading's band as its spread; the process noise chosen on the training
    part): loss = -log p(reading | the readings before it).

The rule: the held-out readings scored (those every candidate predicts) are cut into
:data:`BLOCKS` contiguous blocks, and a candidate's loss is averaged over each. Candidates are
ordered simplest first. With ``best`` the candidate of least mean loss, the chosen one is the
first (simplest) candidate ``c`` whose block losses are not above the best's by more than
``threshold`` standard errors of the paired block differences, or whose error is within
``margin`` of the best's (RMSE for ``"free"`` and ``"k"``; ``margin`` nats a reading for
``"likelihood"``). Blocks, not readings, because the errors of a prediction are correlated over
time: a block is long against the correlation, so the block differences are nearly independent.
For the squared errors (``"free"``, ``"k"``) the paired differences are of the blocks'
*logarithms* (the log of the ratio of two candidates' block losses): a free run's error grows
along the held-out part, so the raw differences grow with it and one late block dominates their
spread (a plant 13 x worse in RMSE scored z = 2.2 on raw differences), while the ratio is steady
from block to block. The log-likelihood is already on a log scale and is differenced as it is.
So a drift is taken only where it predicts the held-out readings better, by more than chance
and by more than a few percent.

Everything is deterministic: the same log and arguments give the same choice and the same
fitted models, bit for bit (there is nothing random in it; no seed is needed).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .diagnostics import _events, default_horizon
from .models.bases import Basis, Polynomial

__all__ = [
    "Structure",
    "CandidateScore",
    "StructureChoice",
    "choose_structure",
    "default_candidates",
    "parse_structure",
    "structure_of",
    "CRITERIA",
    "BLOCKS",
    "HOLDOUT",
    "THRESHOLD",
    "MARGIN",
]

#: The criteria :func:`choose_structure` knows (see the module docstring).
CRITERIA = ("free", "k", "likelihood")
#: Contiguous blocks the scored held-out readings are cut into for the statistics.
BLOCKS = 10
#: Default fraction of the log (its end, in time) held out for scoring.
HOLDOUT = 0.3
#: Default z: a richer candidate must beat a simpler one by more than this many standard errors.
THRESHOLD = 2.0
#: Default margin: and its RMSE must be below (1 - margin) of the simpler one's.
MARGIN = 0.05


@dataclass(frozen=True)
class Structure:
    """Which parts the learned plant has: command only, or a drift in a basis.

    Parameters
    ----------
    drift : Basis or None
        None: dW/dt = A(c) (command only). A basis psi: dW/dt = A(c) + D(W), D(W) = psi(W) . d
        (the estimators' ``drift=`` argument). A basis without a domain takes the states the
        log maps to, as the estimators do.

    actuation_lag, sensing_lag : None, float or "learn"
        A first-order lag of the rate behind the command (tau_a) and of the sensed state behind
        the state (tau_s): None (none, the default), a time constant in seconds, or ``"learn"``
        (the estimator's ``lag=Lag(actuation=..., sensing=...)``; Kalman estimator only).

    Examples
    --------
    >>> Structure().name, Structure(drift=Polynomial(1)).name, Structure(actuation_lag="learn").name
    ('command', 'drift:poly:1', 'lag')
    >>> Structure(drift=Polynomial(2)).options()
    {'drift': Polynomial(degree=2, domain=None)}
    >>> Structure(sensing_lag="learn").options()["lag"]
    Lag(actuation=None, sensing='learn', prior_tau=None, prior_log_std=1.5, log_tau_noise=0.01)
    >>> parse_structure("drift:poly:2") == Structure(drift=Polynomial(2))
    True
    >>> parse_structure("lag+sensor-lag:8").name
    'lag+sensor-lag:8'
    """

    drift: Basis | None = None
    actuation_lag: float | str | None = None
    sensing_lag: float | str | None = None

    def __post_init__(self):
        if self.drift is not None and not isinstance(self.drift, Basis):
            raise TypeError(f"drift must be a Basis (e.g. Polynomial(1)) or None, got {type(self.drift).__name__}")
        self.lag  # a ValueError / TypeError for a bad time constant

    @property
    def lag(self):
        """The estimator's ``lag=`` option for this structure (a Lag), or None without lags."""
        from .estimators.options import Lag

        if self.actuation_lag is None and self.sensing_lag is None:
            return None
        return Lag(actuation=self.actuation_lag, sensing=self.sensing_lag)

    @property
    def name(self) -> str:
        """Short form: ``"command"``, ``"drift:poly:D"`` (another basis: its repr), ``"lag"``, ``"sensor-lag"``
        (``:tau`` where tau is given), joined by ``+``."""
        parts = []
        if isinstance(self.drift, Polynomial):
            parts.append(f"drift:poly:{self.drift.degree}")
        elif self.drift is not None:
            parts.append(f"drift:{self.drift!r}")
        for token, tau in (("lag", self.actuation_lag), ("sensor-lag", self.sensing_lag)):
            if tau is not None:
                parts.append(token if tau == "learn" else f"{token}:{float(tau):g}")
        return "+".join(parts) or "command"

    @property
    def n_parameters(self) -> int:
        """Coefficients the structure adds to the command-only plant (its complexity; a learned tau is one)."""
        drift = 0 if self.drift is None else int(self.drift.n_features)
        return drift + sum(tau == "learn" for tau in (self.actuation_lag, self.sensing_lag))

    def options(self) -> dict:
        """The estimator constructor's keywords that build this structure (``{"drift": ...}``, and ``"lag"``
        where it has lags)."""
        lag = self.lag
        return {"drift": self.drift} if lag is None else {"drift": self.drift, "lag": lag}

    def __str__(self) -> str:
        return self.name


def parse_structure(text: str) -> Structure:
    """A structure from its short form: ``command``, ``drift`` (= ``drift:poly:1``) or ``drift:poly:D``,
    ``lag`` / ``lag:TAU`` (actuation lag, learned / TAU seconds), ``sensor-lag`` / ``sensor-lag:TAU``;
    parts joined by ``+`` (``drift:poly:1+lag``, ``lag+sensor-lag``).

    Raises
    ------
    ValueError
        For any other text (the message names the forms).

    Examples
    --------
    >>> parse_structure("command").name, parse_structure("drift").name
    ('command', 'drift:poly:1')
    """
    if not isinstance(text, str):
        raise TypeError(f"plant must be a string such as 'drift:poly:1', got {type(text).__name__}")
    tokens = text.strip().lower().split("+")
    fields = {}
    for token in tokens:
        parts = token.strip().split(":")
        key, value = None, None
        if parts == ["command"] and len(tokens) == 1:
            key, value = "command", None
        elif parts == ["drift"]:
            key, value = "drift", Polynomial(1)
        elif len(parts) == 3 and parts[0] == "drift" and parts[1] in ("poly", "polynomial"):
            try:
                degree = int(parts[2])
            except ValueError:
                degree = -1
            if 1 <= degree <= 5:
                key, value = "drift", Polynomial(degree)
        elif parts[0] in ("lag", "sensor-lag") and len(parts) <= 2:
            key = "actuation_lag" if parts[0] == "lag" else "sensing_lag"
            value = "learn"
            if len(parts) == 2:
                try:
                    value = float(parts[1])
                except ValueError:
                    key = None
                if key is not None and not (math.isfinite(value) and value > 0):
                    key = None
        if key is None or key in fields:
            raise ValueError(f"plant must be 'auto', 'command', or parts joined by '+': 'drift' or 'drift:poly:D' "
                             f"(D = 1..5), 'lag' or 'lag:TAU', 'sensor-lag' or 'sensor-lag:TAU' (TAU seconds > 0), "
                             f"each at most once; got {text!r}")
        fields[key] = value
    fields.pop("command", None)
    return Structure(**fields)


def structure_of(estimator) -> Structure:
    """The :class:`Structure` an estimator was built with (from its ``drift`` and ``lag`` parameters)."""
    params = estimator.get_params() if hasattr(estimator, "get_params") else {}
    lag = params.get("lag")
    if lag is None or not lag.active:
        return Structure(drift=params.get("drift"))
    return Structure(drift=params.get("drift"), actuation_lag=lag.actuation, sensing_lag=lag.sensing)


def default_candidates() -> tuple[Structure, ...]:
    """The candidates :func:`choose_structure` tries by default, simplest first.

    Command only, and a linear drift (Newton cooling, rolling resistance, a tank's outflow
    linearised: one time constant). A quadratic drift (``"drift:poly:2"``) can be passed, but
    it is not a default: on tuning seed 5001 the Kalman estimator's fit with it overflowed or
    its free run ran away on 4 of the 6 domains (``benchmarks/structure_selection.py``). Lags
    join when the estimators have them.
    """
    return (Structure(), Structure(drift=Polynomial(1)))


@dataclass(frozen=True)
class CandidateScore:
    """One candidate's held-out score.

    Attributes
    ----------
    structure : Structure
    loss : float
        Mean loss a held-out reading (squared error for ``"free"``/``"k"``, reading units squared;
        -log density for ``"likelihood"``); inf where the fit failed or a prediction was not finite.
    rmse : float
        RMSE of the predicted readings scored, reading units (for ``"likelihood"``: of its
        one-step predictions); NaN where the loss is inf.
    z : float
        The mean paired difference of this candidate's block losses and the best's over its
        standard error (of the blocks' logarithms for ``"free"`` and ``"k"``); 0 for the best;
        NaN where not finite.
    n_scored : int
        Held-out readings scored.
    seconds : float
        Wall time of its fit and prediction.
    error : str
        Why the loss is inf ('' otherwise).
    blocks : tuple of float
        The mean loss of each of the :data:`BLOCKS` blocks of scored readings (empty where the
        loss is inf): what ``z`` is computed from.
    """

    structure: Structure
    loss: float
    rmse: float
    z: float
    n_scored: int
    seconds: float = field(compare=False)
    error: str = ""
    blocks: tuple = field(default=(), compare=False)

    def to_dict(self) -> dict:
        def clean(x):
            return float(x) if math.isfinite(x) else None

        return {"structure": self.structure.name, "loss": clean(self.loss), "rmse": clean(self.rmse),
                "z": clean(self.z), "n_scored": self.n_scored, "seconds": self.seconds, "error": self.error,
                "blocks": [clean(b) for b in self.blocks]}


@dataclass(frozen=True)
class StructureChoice:
    """What :func:`choose_structure` found: every candidate's score and the one chosen.

    Attributes
    ----------
    chosen : Structure
    best : Structure
        The candidate of least loss (the chosen one may be simpler).
    scores : tuple of CandidateScore
        Simplest first, as the candidates were given.
    criterion : str
    holdout : float
    threshold, margin : float
    n_train, n_test : int
        Readings of the training and the held-out part.
    seconds : float
        Wall time of the whole choice, the refit on the whole log included.

    Examples
    --------
    >>> from asami_prob.sims import Temperature
    >>> log = Temperature(lag=0.0).simulate(1800.0, seed=6101)     # no drift, no lag
    >>> fitted = choose_structure(log, candidates=[Structure(), Structure(drift=Polynomial(1))])
    >>> fitted.plant_.name
    'command'
    >>> str(fitted.structure_choice_).splitlines()[0]   # doctest: +ELLIPSIS
    'plant structure chosen from the log: command (fitted on the first 0.7 of the log, ...'
    """

    chosen: Structure
    best: Structure
    scores: tuple
    criterion: str
    holdout: float
    threshold: float
    margin: float
    n_train: int
    n_test: int
    seconds: float = field(default=0.0, compare=False)

    def score_of(self, structure) -> CandidateScore:
        """The score of a structure (or its name)."""
        name = structure if isinstance(structure, str) else structure.name
        for s in self.scores:
            if s.structure.name == name:
                return s
        raise KeyError(name)

    def to_dict(self) -> dict:
        return {"chosen": self.chosen.name, "best": self.best.name, "criterion": self.criterion,
                "holdout": self.holdout, "threshold": self.threshold, "margin": self.margin,
                "n_train": self.n_train, "n_test": self.n_test, "seconds": self.seconds,
                "scores": [s.to_dict() for s in self.scores]}

    def __str__(self) -> str:
        what = {"free": "free-run squared error", "k": "k-ahead squared error",
                "likelihood": "one-step -log likelihood"}[self.criterion]
        lines = [
            f"plant structure chosen from the log: {self.chosen.name} "
            f"(fitted on the first {1 - self.holdout:g} of the log, {self.n_train} readings; scored on the last "
            f"{self.holdout:g}, {self.n_test} readings, by the {what}; refitted on the whole log)",
            f"  {'candidate':<16}{'loss':>12}{'RMSE':>12}{'z vs best':>11}{'scored':>8}{'seconds':>9}",
        ]
        for s in self.scores:
            mark = " <- chosen" if s.structure == self.chosen else (" (best)" if s.structure == self.best else "")
            loss = "n/a" if not math.isfinite(s.loss) else f"{s.loss:.4g}"
            rmse = "n/a" if not math.isfinite(s.rmse) else f"{s.rmse:.4g}"
            z = "n/a" if not math.isfinite(s.z) else f"{s.z:.2f}"
            lines.append(f"  {s.structure.name:<16}{loss:>12}{rmse:>12}{z:>11}{s.n_scored:>8}{s.seconds:>9.2f}{mark}")
            if s.error:
                lines.append(f"    ({s.error})")
        margin = (f"its RMSE below {1 - self.margin:g} of the simpler one's" if self.criterion != "likelihood"
                  else f"by more than {self.margin:g} nats a reading")
        lines.append(
            f"  rule: the simplest candidate not worse than the best by more than {self.threshold:g} standard errors "
            f"(over {BLOCKS} blocks of the held-out readings) and {margin}"
        )
        return "\n".join(lines)


# ---- the work -------------------------------------------------------------------------------------


def _build(estimator, structure: Structure, sensor, action, options: dict):
    from .estimators import ClassicASAMI, KalmanASAMI, clone

    if isinstance(estimator, str):
        cls = {"kalman": KalmanASAMI, "classic": ClassicASAMI}[estimator]
        return cls(sensor, action, **structure.options(), **options)
    new = clone(estimator)
    settings = structure.options()
    if "lag" in new.get_params(deep=False):
        settings.setdefault("lag", None)  # a candidate without lags has none, whatever the estimator had
    new.set_params(**settings)
    return new


def _losses(fitted, train, test, criterion: str):
    """Per held-out reading: loss and prediction error (NaN where that reading is not predicted)."""
    from .prediction import predict

    if criterion == "free":
        p = predict(fitted, test)
        start = int(np.searchsorted(p.t, p.start, side="left"))
        err = p.reading - p.readings
        err[: start + 1] = np.nan  # the initial state came from the first readings
        return err**2, err, p.n_nonfinite
    if criterion == "k":
        p = predict(fitted, test, k=default_horizon(_events(test)))
        err = p.k_reading - p.readings
        return err**2, err, p.n_nonfinite
    # likelihood: one reading interval ahead, the process noise from the training part
    t_obs = np.asarray(_events(test).t)[np.isfinite(np.asarray(_events(test).observation, dtype=float))]
    step = float(np.median(np.diff(t_obs)))
    q = predict(fitted, train, k=step).process_noise
    p = predict(fitted, test, k=step, process_noise=q)
    err = p.k_reading - p.readings
    sd = 0.25 * (p.k_reading_high - p.k_reading_low)
    with np.errstate(all="ignore"):
        nll = 0.5 * np.log(2.0 * np.pi * sd**2) + 0.5 * (err / sd) ** 2
    nll[~(np.isfinite(sd) & (sd > 0))] = np.nan
    return nll, err, p.n_nonfinite


def _check(log, candidates, estimator, holdout, criterion, threshold, margin):
    from .estimators import ClassicASAMI, KalmanASAMI

    if isinstance(estimator, str):
        if estimator not in ("kalman", "classic"):
            raise ValueError(f"estimator must be 'kalman', 'classic' or an unfitted estimator, got {estimator!r}")
    elif not isinstance(estimator, (KalmanASAMI, ClassicASAMI)):
        raise TypeError(
            f"estimator must be 'kalman', 'classic' or a KalmanASAMI / ClassicASAMI (one with a drift option), "
            f"got {type(estimator).__name__}"
        )
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    for name, value, low in (("holdout", holdout, 0.0), ("threshold", threshold, 0.0), ("margin", margin, 0.0)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
        if value < low or (name == "holdout" and not 0.0 < value < 1.0):
            raise ValueError(f"{name} must be {'between 0 and 1' if name == 'holdout' else 'nonnegative'}, got {value!r}")
    if candidates is None:
        candidates = default_candidates()
    candidates = tuple(parse_structure(c) if isinstance(c, str) else c for c in candidates)
    if not candidates:
        raise ValueError("candidates must hold at least one Structure")
    for c in candidates:
        if not isinstance(c, Structure):
            raise TypeError(f"candidates must be Structures (or their short forms), got {type(c).__name__}")
        if c.lag is not None and (estimator == "classic" or isinstance(estimator, ClassicASAMI)):
            raise ValueError(f"candidates: {c.name!r} has a lag, which only the Kalman estimator has (estimator="
                             f"'kalman')")
    if len({c.name for c in candidates}) != len(candidates):
        raise ValueError(f"candidates must differ, got {[c.name for c in candidates]}")
    if not hasattr(log, "t") and not hasattr(log, "events"):
        raise TypeError(f"log must be a Log or Events, got {type(log).__name__}")
    return candidates


def _block_means(loss: np.ndarray, blocks: int) -> np.ndarray:
    return np.array([part.mean() for part in np.array_split(loss, blocks)])


def paired_z(blocks: np.ndarray, best: np.ndarray, log_ratio: bool) -> float:
    """z of a candidate's block losses against the best's: mean paired difference / its standard error.

    ``log_ratio``: the differences of the blocks' logarithms (squared-error losses, >= 0; a zero
    block counts as the smallest positive float). inf where every difference is one positive value.

    >>> paired_z(np.array([4.0, 8.0, 16.0]), np.array([1.0, 2.0, 4.0]), log_ratio=True)
    inf
    >>> round(paired_z(np.array([2.0, 4.0, 3.0]), np.array([1.0, 1.0, 1.0]), log_ratio=False), 3)
    3.464
    """
    a, b = np.asarray(blocks, dtype=float), np.asarray(best, dtype=float)
    if log_ratio:
        tiny = np.finfo(float).tiny
        a, b = np.log(np.maximum(a, tiny)), np.log(np.maximum(b, tiny))
    diff = a - b
    se = float(np.std(diff, ddof=1)) / math.sqrt(diff.size)
    gap = float(diff.mean())
    if se <= 1e-12 * max(abs(gap), 1e-300):  # one difference repeated: no spread to scale by
        return math.inf if gap > 0 else 0.0
    return gap / se


def choose_structure(log, candidates=None, *, estimator="kalman", sensor=None, action=None,
                     holdout: float = HOLDOUT, criterion: str = "free", threshold: float = THRESHOLD,
                     margin: float = MARGIN, fit_options=None, **options):
    """Choose the plant's structure from a log, and return the chosen structure fitted on the whole log.

    Parameters
    ----------
    log : Log or Events
        The whole log (no state column is read).
    candidates : sequence of Structure or str, optional
        Simplest first (the rule prefers earlier ones); short forms as :func:`parse_structure`
        reads them. Default :func:`default_candidates`: command only, drift:poly:1.
    estimator : {"kalman", "classic"} or estimator
        ``"kalman"``: ``KalmanASAMI(sensor, action, drift=..., **options)``; ``"classic"``:
        ``ClassicASAMI(...)`` alike; an unfitted estimator: cloned with each candidate's
        ``drift`` (its own bases and settings kept; ``sensor``, ``action`` and ``options`` unused).
    sensor, action : Basis, optional
        Default ``Polynomial(3)`` and ``Polynomial(4)`` (the CLI's defaults).
    holdout : float
        Fraction of the log, at its end in time, held out for scoring (0 < holdout < 1).
    criterion : {"free", "k", "likelihood"}
        What is scored on the held-out part (see the module docstring).
    threshold : float
        z: a candidate is worse than the best beyond the statistics when its block losses are
        above the best's by more than ``threshold`` standard errors of the paired block differences
        (of their logarithms for ``"free"`` and ``"k"``).
    margin : float
        ... and by more than this fraction of the best's RMSE (``"free"``, ``"k"``), or this many
        nats a reading (``"likelihood"``).
    fit_options : dict, optional
        Passed to every ``fit`` (``screening=``, ``progress=``; progress is given to the refit only).
    **options
        Further constructor arguments of the estimator (``units=``, noise settings).

    Returns
    -------
    estimator
        The chosen structure's estimator fitted on the whole log, with ``plant_`` (the
        :class:`Structure`), ``structure_scores_`` (a dict: name -> :class:`CandidateScore`) and
        ``structure_choice_`` (the :class:`StructureChoice`; print it for the report).

    Raises
    ------
    ValueError
        For a bad argument (named), a log too short to hold out ``holdout`` of it, or when no
        candidate gives finite predictions of the held-out readings.
    TypeError
        For an estimator, candidates or log of the wrong kind.
    """
    from .validation import split_log

    started = time.perf_counter()
    candidates = _check(log, candidates, estimator, holdout, criterion, threshold, margin)
    sensor = Polynomial(3) if sensor is None else sensor
    action = Polynomial(4) if action is None else action
    fit_options = dict(fit_options or {})
    progress = fit_options.pop("progress", None)
    train, test = split_log(log, holdout)
    n_train = int(np.count_nonzero(np.isfinite(np.asarray(train.observation, dtype=float))))
    n_test = int(np.count_nonzero(np.isfinite(np.asarray(test.observation, dtype=float))))
    rows = []
    for structure in candidates:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fitted = _build(estimator, structure, sensor, action, options).fit(train, **fit_options)
                with np.errstate(all="ignore"):
                    loss, err, n_bad = _losses(fitted, train, test, criterion)
            message = "" if n_bad == 0 else f"{n_bad} held-out predictions not finite: the learned plant runs away"
        except (ValueError, RuntimeError, FloatingPointError, np.linalg.LinAlgError, OverflowError) as exc:
            loss, err, message = None, None, f"{type(exc).__name__}: {exc}"
        rows.append((structure, loss, err, message, time.perf_counter() - t0))
    # the readings every finite candidate predicts
    finite = [r for r in rows if r[1] is not None and not r[3]]
    mask = None
    for _, loss, err, _, _ in finite:
        ok = np.isfinite(loss) & np.isfinite(err)
        mask = ok if mask is None else mask & ok
    n_scored = 0 if mask is None else int(mask.sum())
    if not finite or n_scored < 2 * BLOCKS:
        reasons = "; ".join(f"{s.name}: {m or 'no readings predicted'}" for s, _, _, m, _ in rows)
        raise ValueError(f"log: no candidate structure predicts the held-out readings ({reasons})")
    blocks = {s.name: _block_means(loss[mask], BLOCKS) for s, loss, _, m, _ in finite}
    means = {name: float(b.mean()) for name, b in blocks.items()}
    rmses = {s.name: float(np.sqrt(np.mean(err[mask] ** 2))) for s, _, err, _, _ in finite}
    best = min((s for s, *_ in finite), key=lambda s: means[s.name])

    def z_of(name: str) -> float:
        if name == best.name:
            return 0.0
        return paired_z(blocks[name], blocks[best.name], log_ratio=criterion != "likelihood")

    def close_enough(name: str) -> bool:
        if z_of(name) <= threshold:
            return True
        if criterion == "likelihood":
            return means[name] - means[best.name] <= margin
        return rmses[best.name] >= (1.0 - margin) * rmses[name]

    chosen = next(s for s, *_ in finite if close_enough(s.name))
    scores = []
    for structure, loss, err, message, seconds in rows:
        if loss is None or message:
            scores.append(CandidateScore(structure, math.inf, math.nan, math.nan, 0, seconds, message or "failed"))
        else:
            scores.append(CandidateScore(structure, means[structure.name], rmses[structure.name],
                                         z_of(structure.name), n_scored, seconds,
                                         blocks=tuple(float(b) for b in blocks[structure.name])))
    fitted = _build(estimator, chosen, sensor, action, options)
    fitted.fit(log, progress=progress, **fit_options)
    choice = StructureChoice(
        chosen=chosen, best=best, scores=tuple(scores), criterion=criterion, holdout=float(holdout),
        threshold=float(threshold), margin=float(margin), n_train=n_train, n_test=n_test,
        seconds=time.perf_counter() - started,
    )
    fitted.plant_ = chosen
    fitted.structure_scores_ = {s.structure.name: s for s in scores}
    fitted.structure_choice_ = choice
    return fitted
