"""Screening a log's events before a fit: bad events raise, or are skipped and counted in a report.

Every estimator's ``fit`` runs :func:`screen_events` on the log's
:class:`~asami_prob.Events` before it replays them, attaches the
:class:`FitReport` as ``fit_report_``, and warns (:class:`FitWarning`) when
something was skipped or flagged. A clean log passes unchanged and silently.
The pass is vectorised (a few numpy operations over the whole log).

What each kind of bad event does, and why
-----------------------------------------
Raised (``ValueError`` naming the event's index and time): an event that cannot
be placed in time, which nothing after it could survive either.

* a **non-finite time** (NaN or infinite);
* a **time before the previous event's** (the log is out of order; skipping
  the event would hide the cause).

Skipped and counted (the value is treated as absent; the rest of the event,
and of the log, is used): a value that is wrong on its own.

* an **infinite reading or command** (NaN is an absent value by the log's
  definition, not a fault);
* a **reading far outside the log's range**: more than ``reading_margin``
  spans beyond the robust range of the readings (their ``reading_quantile``
  and 1 - ``reading_quantile`` quantiles). The range is the whole log's, not
  the range seen so far: early in a run, before the machine has explored, the
  range seen so far is narrow and its first excursions would be refused; a
  fit has the whole log. Quantiles, so that the glitches themselves (up to
  that fraction) do not widen the range;
* a **command far outside the log's range**: likewise, with
  ``command_margin`` and ``command_quantile`` (wider: a log holds few
  commands). The previous command stays held, the better guess for one
  corrupt field (what the machine executed is not known);
* a **reading at a repeated time**: a second reading stamped with the time of
  an earlier one (two readings of one instant cannot both be right: the
  clock stalled); the first is kept. Commands at a repeated time are kept
  (replay holds the last, as the machine would);
* a **stuck sensor**: a run of ``stuck_readings`` or more identical
  consecutive readings; all but the first are skipped (a sensor that stopped
  updating says nothing about the state; the simulated domains' longest clean
  runs are 12, 5 and 4 readings over 30 seeds, at ``stuck_readings`` = 100).
  The run must also be impossible for a working sensor of this log
  (:func:`stuck_runs`): when the readings are quantised more coarsely than
  their noise (a heater's 0.32 °C ADC step), a long run of one value is a
  normal steady state, and it is taken as stuck only if the reading jumps by
  more than ``stuck_steps`` quantisation steps where the run ends, or the run
  goes on for longer than ``stuck_holds`` median command holds after the
  command changed, or for longer than ``stuck_ratio`` times the readings took
  to come its last ``stuck_steps`` steps (the plant's time scale: a working
  sensor sees a change of command; a moving plant does not stop dead, a
  settling one slows down first). ``stuck_holds`` is 4: a coarse sensor
  that is flat over part of its range (the Aibo's camera read in steps of 4
  px) holds one level while the machine moves through it, for up to 2.1
  median holds after a command change on the fault suite's tuning seeds
  5000-5019 (4 x coarser readings; 1 took 15 of 20 such Aibo logs' runs,
  108-271 readings, for a stuck sensor), where a frozen sensor lasted 15.7
  holds or more (on the Aibo, temperature block and throttle, raw or 4 x coarser).
* a **replayed reading**: a stretch of readings logged twice, a logger's
  buffer flushed again (:func:`replayed_stretches`): ``replayed_readings``
  (25) or more consecutive readings, taking at least ``replayed_distinct`` (4)
  distinct values, that occur again value for value later in the log; the
  later copy is skipped (its readings were taken earlier than their times say;
  the first copy is where the machine was). The times still increase, so the
  time check cannot see it. On by default, for every estimator: like a stuck
  sensor it is the log, not the model, that is wrong, and a working sensor
  with any noise does not repeat 25 readings of 4 values or more value for
  value (none found on the clean logs of the simulated domains, seeds 1-30:
  ``tests/test_screening_replay.py``). Readings quantised more coarsely than
  their noise (:func:`quantisation`: noise below :data:`REPLAY_MIN_NOISE`
  steps) are not searched: a nearly noiseless machine moving the same way
  twice repeats its readings value for value, and no replay can be told from
  that (on random machines 5000-5059, 9 of 60 clean logs, up to 30089 readings
  each, were taken for replays before this rule). The thresholds are the
  ``replay`` warning's (:mod:`asami_prob.warnings_rules`), which reads the
  same function.

Merged (counted, not warned):

* a **repeated command**: a command event equal to the command already held
  (a heater board that logs its setting in every row). It is one command
  held, not a new one each row: the value is made absent before the replay,
  so that the noise estimate (which restarts at each command) and every
  other per-command step see one command (``merge_repeated_commands``).

Flagged (counted and warned, kept):

* a **gap**: an interval between events longer than ``gap`` times the median
  interval. Nothing in it is wrong, and every estimator handles an interval of
  any length in a bounded number of steps; but dead reckoning across it is
  unreliable, and the user should know. With ``gap_restarts`` a gap also
  ends a run: the fit restarts the state at the event after it, as at a
  change of a log's ``segment`` (:mod:`asami_prob.log.runs`). Off by default:
  a gap in the logging does not say that the machine was restarted, and a
  fit that restarts loses what the held command says about the state
  (docs/validation.md, "Logs made of several runs", measures both).

Setting a threshold to None turns its check off.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .log import Events

__all__ = ["Screening", "FitReport", "FitWarning", "screen_events", "screen_for_fit", "stuck_runs", "quantisation",
           "replayed_stretches", "SKIPPED", "FLAGGED", "MERGED"]

#: The kinds of skipped values, in the order they are tested (a value counts under the first that hits it).
SKIPPED = (
    "infinite reading",
    "infinite command",
    "reading out of range",
    "command out of range",
    "reading at a repeated time",
    "stuck sensor",
    "replayed reading",
)
#: The kind of merged command events (made absent, not warned about).
MERGED = "repeated command"
#: The kinds of flagged (kept) events.
FLAGGED = ("gap",)
#: The kinds of skipped values that are commands (the others are readings).
COMMAND_KINDS = frozenset(kind for kind in SKIPPED if "command" in kind)


class FitWarning(UserWarning):
    """A fit skipped or flagged events of its log; the details are in the estimator's ``fit_report_``."""


@dataclass(frozen=True)
class Screening:
    """Thresholds of the screening (see the module docstring for what each check does).

    Parameters
    ----------
    reading_margin : float or None
        Spans of the robust reading range beyond it that a reading may lie.
    reading_quantile : float
        The robust reading range: this quantile and its complement.
    command_margin : float or None
        The same for commands.
    command_quantile : float
    stuck_readings : int or None
        Identical consecutive readings that make a stuck sensor.
    gap : float or None
        An interval longer than this many median intervals is a gap.
    repeated_times : bool
        Skip readings at a repeated time.
    stuck_steps : float
        Quantised readings: a run is stuck if the reading jumps by more than
        this many quantisation steps where it ends.
    stuck_holds : float or None
        Quantised readings: a run is stuck if it lasts longer than this many
        median command holds after a change of command (None: never by this rule).
    stuck_ratio : float or None
        Quantised readings: a run is stuck if it lasts longer than this many
        times the readings took to come its last ``stuck_steps`` steps (a
        plant that was moving does not stop dead; one settling slows down first).
    merge_repeated_commands : bool
        Make absent a command event equal to the command held (counted as
        ``repeated command``).
    gap_restarts : bool
        A gap also starts a new run (the state restarts there; see
        :mod:`asami_prob.log.runs`). Default False.
    replayed_readings : int or None
        Consecutive readings that, repeated value for value later in the log,
        make a replayed stretch (its later copy skipped).
    replayed_distinct : int
        The fewest distinct values in such a stretch (a sensor at rest repeats its reading).

    Examples
    --------
    >>> Screening(stuck_readings=None).gap
    100.0
    """

    reading_margin: float | None = 0.5
    reading_quantile: float = 0.01
    command_margin: float | None = 2.0
    command_quantile: float = 0.1
    stuck_readings: int | None = 100
    gap: float | None = 100.0
    repeated_times: bool = True
    stuck_steps: float = 2.0
    stuck_holds: float | None = 4.0
    stuck_ratio: float | None = 10.0
    merge_repeated_commands: bool = True
    gap_restarts: bool = False
    replayed_readings: int | None = 25
    replayed_distinct: int = 4

    @classmethod
    def from_text(cls, text: str) -> "Screening":
        """A Screening from ``key=value,key=value`` (the CLI's ``--screening``); ``none`` turns a check off.

        Examples
        --------
        >>> Screening.from_text("stuck_readings=200,gap=none,merge_repeated_commands=false")
        ... # doctest: +NORMALIZE_WHITESPACE
        Screening(reading_margin=0.5, reading_quantile=0.01, command_margin=2.0, command_quantile=0.1,
                  stuck_readings=200, gap=None, repeated_times=True, stuck_steps=2.0, stuck_holds=4.0,
                  stuck_ratio=10.0, merge_repeated_commands=False, gap_restarts=False, replayed_readings=25,
                  replayed_distinct=4)
        """
        import dataclasses

        fields = {f.name: f for f in dataclasses.fields(cls)}
        values = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            key, sep, value = item.partition("=")
            key, value = key.strip(), value.strip()
            if not sep or key not in fields:
                raise ValueError(f"screening: bad setting {item!r}; known: {', '.join(fields)}")
            default = fields[key].default
            if value.lower() in ("none", "off"):
                values[key] = None
            elif isinstance(default, bool):
                if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(f"screening: {key} must be true or false, got {value!r}")
                values[key] = value.lower() in ("true", "1", "yes")
            elif isinstance(default, int):
                try:
                    values[key] = int(value)
                except ValueError:
                    raise ValueError(f"screening: {key} must be an integer, got {value!r}") from None
            else:
                try:
                    values[key] = float(value)
                except ValueError:
                    raise ValueError(f"screening: {key} must be a number, got {value!r}") from None
        return cls(**values)


def _fit_report(n_events, skipped, flagged, t, merged, runs=None) -> "FitReport":
    """A :class:`FitReport` from plain dicts (unpickling)."""
    runs = np.zeros(1, dtype=int) if runs is None else runs
    return FitReport(n_events, MappingProxyType(skipped), MappingProxyType(flagged), t, merged, runs)


@dataclass(frozen=True)
class FitReport:
    """What the screening of a fit's log skipped and flagged.

    Attributes
    ----------
    n_events : int
        Events in the log.
    skipped : Mapping[str, ndarray of int]
        For each kind in :data:`SKIPPED`, the indices of the events whose value
        of that kind (reading or command) was skipped, increasing.
    flagged : Mapping[str, ndarray of int]
        For each kind in :data:`FLAGGED`, event indices (for a gap: the event
        that ends it).
    t : ndarray, shape (n_events,)
        The log's times (for messages).
    merged : ndarray of int
        Indices of the command events merged into the command held
        (``repeated command``; not counted in ``n_skipped``).
    runs : ndarray of int
        The first event of each run the fit replayed (``[0]``: one run): where the
        log's ``segment`` changes and, with ``gap_restarts``, after each gap.

    Examples
    --------
    >>> import numpy as np
    >>> from asami_prob import Events
    >>> events = Events(np.arange(4.0), np.array([1.0, np.nan, np.nan, np.nan]), np.array([3.0, np.inf, 4.0, 5.0]))
    >>> _, report = screen_events(events)
    >>> report.counts()
    {'infinite reading': 1}
    >>> report.summary()
    'skipped 1 value: 1 infinite reading (first: event 1 at t = 1 s)'
    """

    n_events: int
    skipped: Mapping[str, np.ndarray]
    flagged: Mapping[str, np.ndarray]
    t: np.ndarray = field(repr=False)
    merged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    runs: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=int))

    def __reduce__(self):
        # the read-only mappings do not pickle: rebuild them from plain dicts (a fitted
        # estimator holds its report, so this is what makes it picklable)
        return (_fit_report, (self.n_events, dict(self.skipped), dict(self.flagged), self.t, self.merged, self.runs))

    @property
    def n_runs(self) -> int:
        """How many runs the fit replayed (the state restarted at each one's first event)."""
        return int(np.asarray(self.runs).size)

    @property
    def n_merged(self) -> int:
        return int(np.asarray(self.merged).size)

    @property
    def n_skipped(self) -> int:
        return int(sum(v.size for v in self.skipped.values()))

    @property
    def n_flagged(self) -> int:
        return int(sum(v.size for v in self.flagged.values()))

    @property
    def clean(self) -> bool:
        """Nothing skipped or flagged."""
        return self.n_skipped == 0 and self.n_flagged == 0

    def apply(self, events: Events) -> Events:
        """The events the fit replayed: ``events`` with every value this report skipped made absent (NaN).

        Parameters
        ----------
        events : Events
            The events of the log this report was made on (the same times).

        Returns
        -------
        Events
            The events as given when nothing was skipped; else a copy with the
            skipped readings and commands replaced by NaN (rows kept, indices unchanged).

        Raises
        ------
        ValueError
            If the events are not those of the screened log (another number of
            events, or other times).
        """
        t = np.asarray(events.t, dtype=float)
        if t.shape != self.t.shape or not np.array_equal(t, self.t):
            raise ValueError(
                f"these {t.size} events are not the {self.n_events} events this report screened "
                "(their times differ): apply a report to the log it was made on"
            )
        if not self.n_skipped and not self.n_merged:
            return events
        command = np.array(events.command, dtype=float)
        observation = np.array(events.observation, dtype=float)
        for kind, index in self.skipped.items():
            (command if kind in COMMAND_KINDS else observation)[index] = np.nan
        command[np.asarray(self.merged, dtype=int)] = np.nan
        return Events(t, command, observation)

    def counts(self) -> dict[str, int]:
        """Kind -> number, for the kinds that occurred."""
        both = {**self.skipped, **self.flagged}
        return {kind: int(v.size) for kind, v in both.items() if v.size}

    def summary(self) -> str:
        """One line: what was skipped and flagged, with the first event of each kind."""

        def part(kinds):
            return ", ".join(
                f"{v.size} {kind} (first: event {int(v[0])} at t = {float(self.t[v[0]]):.6g} s)"
                for kind, v in kinds.items()
                if v.size
            )

        parts = []
        if self.n_runs > 1:
            starts = ", ".join(f"{float(self.t[i]):.6g}" for i in self.runs[1:6]) + (", ..." if self.n_runs > 6 else "")
            parts.append(f"{self.n_runs} runs (the state restarted at t = {starts} s)")
        if self.n_merged:
            parts.append(f"merged {self.n_merged} repeated command{'s' if self.n_merged != 1 else ''} into the command held")
        if self.n_skipped:
            parts.append(f"skipped {self.n_skipped} value{'s' if self.n_skipped != 1 else ''}: {part(self.skipped)}")
        if self.n_flagged:
            parts.append(f"flagged {self.n_flagged} event{'s' if self.n_flagged != 1 else ''}: {part(self.flagged)}")
            if not np.isin(self.flagged["gap"], self.runs).all():  # a gap the state was carried across
                parts[-1] += " (if the machine was restarted or ran on unlogged there, screening gap_restarts=true)"
        return "; ".join(parts) if parts else "nothing skipped or flagged"


def _check_times(t: np.ndarray) -> None:
    """Raise for a non-finite time or one before the previous event's, naming the event."""
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"event {i}: time must be finite, got {float(t[i])!r}")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(f"event {i} at t = {float(t[i])!r} s: time goes backwards from {float(t[i - 1])!r} s (event {i - 1})")


def _out_of_range(values: np.ndarray, quantile: float, margin: float | None) -> np.ndarray:
    """Mask of finite values more than ``margin`` spans beyond the robust range (none if it is a point)."""
    finite = np.isfinite(values)
    if margin is None or not finite.any():
        return np.zeros(values.shape, dtype=bool)
    low, high = np.quantile(values[finite], [quantile, 1.0 - quantile])
    span = high - low
    if not span > 0:
        return np.zeros(values.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        return finite & ((values < low - margin * span) | (values > high + margin * span))


def _repeated_time_readings(t: np.ndarray, has_reading: np.ndarray) -> np.ndarray:
    """Readings at the time of an earlier reading (the first at each time kept)."""
    idx = np.flatnonzero(has_reading)
    repeat = np.zeros(t.shape, dtype=bool)
    repeat[idx[1:][t[idx[1:]] == t[idx[:-1]]]] = True
    return repeat


def second_difference_noise(d2: np.ndarray) -> float:
    """The reading noise sigma from second differences o_1 - 2 o_2 + o_3 (variance 6 sigma**2 for white
    noise on a smooth state): their robust scale, 1.4826 MAD, over sqrt 6; 0.0 for fewer than 3."""
    d2 = np.asarray(d2, dtype=float)
    if d2.size < 3:
        return 0.0
    return 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / float(np.sqrt(6.0))


def quantisation(values: np.ndarray) -> tuple[float, float]:
    """(step, noise) of a sequence of readings: the smallest step between distinct values, and a
    robust noise scale (1.4826 MAD of second differences / sqrt 6; 0 when most are 0)."""
    values = values[np.isfinite(values)]
    unique = np.unique(values)
    steps = np.diff(unique)
    width = float(unique[-1] - unique[0]) if unique.size else 0.0
    steps = steps[steps > 1e-9 * max(width, 1e-300)]
    step = float(steps.min()) if steps.size else 0.0
    return step, second_difference_noise(values[2:] - 2.0 * values[1:-1] + values[:-2])


def stuck_runs(t, observation, command, has_reading, screening: "Screening") -> np.ndarray:
    """The stuck-sensor mask: all but the first reading of every run of identical readings that is stuck.

    A run of ``stuck_readings`` or more identical consecutive readings is stuck
    when the readings are not quantised more coarsely than their noise (then
    such a run cannot happen by chance); when they are (a steady state sits on one
    level), only if the reading jumps by more than ``stuck_steps`` steps where
    the run ends, or the run lasts longer than ``stuck_holds`` median command
    holds after the command changed during it, or longer than ``stuck_ratio``
    times the readings took to come its last ``stuck_steps`` steps.
    """
    length = screening.stuck_readings
    stuck = np.zeros(observation.shape, dtype=bool)
    idx = np.flatnonzero(has_reading)
    if length is None or idx.size < length:
        return stuck
    values = observation[idx]
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])
    lengths = np.diff(np.r_[starts, values.size])
    long = lengths >= length
    if not long.any():
        return stuck
    step, noise = quantisation(values)
    quantised = step > 0 and noise < step
    change_times = hold = None
    if quantised:
        c = command[~np.isnan(command)]
        tc = t[~np.isnan(command)]
        differs = np.r_[True, c[1:] != c[:-1]]
        change_times = tc[differs]
        hold = float(np.median(np.diff(change_times))) if change_times.size > 1 else float(t[-1] - t[0])
    for start, n in zip(starts[long], lengths[long]):
        if quantised:
            end = start + n  # the first reading after the run (if any)
            jump = end < values.size and abs(values[end] - values[start]) > screening.stuck_steps * step
            t0, t1 = t[idx[start]], t[idx[start + n - 1]]
            inside = change_times[(change_times > t0) & (change_times < t1)]
            outlasts = (
                screening.stuck_holds is not None
                and inside.size > 0
                and t1 - inside[0] > screening.stuck_holds * hold
            )
            # the time the readings took to come the last stuck_steps steps to this level
            far = np.flatnonzero(np.abs(values[:start] - values[start]) > screening.stuck_steps * step)
            travel = t[idx[start]] - t[idx[far[-1]]] if far.size else np.inf
            sudden = screening.stuck_ratio is not None and (t1 - t0) > screening.stuck_ratio * travel
            if not (jump or outlasts or sudden):
                continue  # a steady state on one quantisation level
        stuck[idx[start + 1 : start + n]] = True
    return stuck


#: Replays are looked for only where the readings' noise is at least this many quantisation steps.
REPLAY_MIN_NOISE = 0.5
#: A repeat is a replay only where the copy's neighbours differ from the original's by more than
#: this many times the larger of the quantisation step and the noise, summed over its two ends.
REPLAY_JUMP = 3.0


def _jumps(values: np.ndarray, j0: int, k0: int, length: int, step: float, noise: float) -> bool:
    """Whether a repeat (original at ``j0``, copy at ``k0``) jumps at its ends.

    A replayed copy starts and ends where the machine was not: the readings around it differ from
    those around the original by what the machine moved in between. A machine that merely moves
    the same way twice parts from its earlier readings by its noise. Measured on tuning seeds
    (random machines 5000-5099, clean: 62 repeats on 2 machines; the fault suite's 30 s replays,
    seeds 5000-5059 on 4 domains: 240), the sum of the two ends' differences over
    max(step, noise): natural repeats 2.0-3.0, replays 1.65-50 (median 50; 236 of 240 above 3);
    ``python benchmarks/replay_natural_repeats.py --first 5000``.
    """
    ends = 0.0
    if j0 > 0:
        ends += abs(values[k0 - 1] - values[j0 - 1])
    if k0 + length < values.size:
        ends += abs(values[k0 + length] - values[j0 + length])
    return ends > REPLAY_JUMP * max(step, noise)


def replayed_stretches(values, min_readings: int = 25, min_distinct: int = 4) -> list[tuple[int, int, int]]:
    """The stretches of a sequence of readings logged twice: (original's start, repeat's start, length) each.

    A window of ``min_readings`` consecutive values that occurs again, value for
    value, later in ``values`` (a logger's buffer flushed twice), taking at
    least ``min_distinct`` distinct values (a sensor at rest repeats its
    reading: that is no replay); the match is extended, forwards and
    backwards, as far as the values keep agreeing (over a sensor at rest at
    either end of the repeat). None where the readings are quantised more
    coarsely than their noise (noise below :data:`REPLAY_MIN_NOISE` steps:
    such a sensor repeats its readings whenever the motion repeats), and none
    that does not jump at one end at least (:func:`_jumps`). Vectorised and linear in the log's length: each
    window's rolling hash (:func:`_window_hashes`), the earliest window with the
    same hash checked value for value, then each match extended.

    Parameters
    ----------
    values : ndarray, shape (n,)
        The readings in time order, absent ones left out.
    min_readings, min_distinct : int

    Returns
    -------
    list of (int, int, int)
        Positions in ``values``: where the original stretch starts, where its
        repeat starts, and how many values are repeated; in the repeats' order,
        not overlapping.

    Examples
    --------
    >>> w = np.arange(200.0) + np.tile([0.0, 2.0, -1.0, 3.0, -2.0, 1.0, -3.0], 29)[:200]  # integer readings, noisy
    >>> o = np.r_[w[:100], w[40:70], w[130:]]          # readings 40-69 logged again at 100-129
    >>> replayed_stretches(o), replayed_stretches(w)
    ([(40, 100, 30)], [])
    >>> replayed_stretches(np.r_[np.zeros(50), np.zeros(50)])  # one value: a sensor at rest
    []
    >>> replayed_stretches(np.tile(np.repeat(np.arange(10.0), 5), 3))  # a noiseless, coarse motion done thrice
    []
    """
    values = np.asarray(values, dtype=float)
    n, m = values.size, int(min_readings)
    if m < 1 or n < 2 * m:
        return []
    step, noise = quantisation(values)
    if step > 0 and noise < REPLAY_MIN_NOISE * step:
        return []
    windows = np.lib.stride_tricks.sliding_window_view(values, m)
    key = _window_hashes(values, m)
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    origin = first[inverse.ravel()]  # the earliest window with the same hash as each
    k = np.flatnonzero(origin < np.arange(key.size))
    j = origin[k]
    same = np.all(windows[k] == windows[j], axis=1)  # a hash is not a proof: equal value for value
    k, j = k[same], j[same]
    ordered = np.sort(windows[k], axis=1)
    varied = 1 + np.count_nonzero(ordered[:, 1:] != ordered[:, :-1], axis=1) >= min_distinct
    k, j = k[varied], j[varied]
    if not k.size:
        return []
    starts = np.flatnonzero(np.r_[True, (np.diff(k) != 1) | (np.diff(j) != 1)])
    found, end = [], 0
    for a, b in zip(starts, np.r_[starts[1:], k.size]):
        k0, j0 = int(k[a]), int(j[a])
        if k0 < end:
            continue  # inside the previous repeat's extension
        length = int(k[b - 1]) - k0 + m
        while k0 + length < n and values[j0 + length] == values[k0 + length]:
            length += 1
        while j0 > 0 and k0 - 1 >= max(end, j0 + length) and values[j0 - 1] == values[k0 - 1]:
            j0, k0, length = j0 - 1, k0 - 1, length + 1  # back over readings at rest (too few values for a window)
        end = k0 + length
        if _jumps(values, j0, k0, length, step, noise):
            found.append((j0, k0, length))
    return found


def _window_hashes(values: np.ndarray, m: int) -> np.ndarray:
    """A 64-bit hash of each window of ``m`` consecutive values, equal for windows equal value for value.

    A polynomial rolling hash (base B, wrapping modulo 2**64) of the values' bit patterns, mixed:
    sum_i h(v_i) B**(k - i) over the window starting at k, from one cumulative sum of h(v_i) B**(-i)
    (B odd, hence invertible modulo 2**64), so that the cost is linear in the log's length.
    """
    with np.errstate(over="ignore"):
        bits = (values + 0.0).view(np.uint64)  # + 0.0: -0.0 and 0.0 alike
        h = bits * np.uint64(0x9E3779B97F4A7C15)
        h ^= h >> np.uint64(29)
        base = 0x100000001B3
        inverse = base
        for _ in range(6):  # Newton's iteration for the inverse modulo 2**64 (doubles the bits each time)
            inverse = (inverse * (2 - base * inverse)) % (1 << 64)
        down = np.cumprod(np.r_[np.uint64(1), np.full(values.size - 1, inverse, dtype=np.uint64)])
        up = np.cumprod(np.r_[np.uint64(1), np.full(values.size - m, base, dtype=np.uint64)])
        total = np.r_[np.uint64(0), np.cumsum(h * down, dtype=np.uint64)]
        return (total[m:] - total[:-m]) * up


def _replayed(observation: np.ndarray, has_reading: np.ndarray, screening: "Screening") -> np.ndarray:
    """The replayed-reading mask: the later copy of every stretch of readings logged twice."""
    replayed = np.zeros(observation.shape, dtype=bool)
    if screening.replayed_readings is None:
        return replayed
    idx = np.flatnonzero(has_reading)
    for _, k, length in replayed_stretches(observation[idx], screening.replayed_readings, screening.replayed_distinct):
        replayed[idx[k : k + length]] = True
    return replayed


def _repeated_commands(command: np.ndarray, skipped: np.ndarray) -> np.ndarray:
    """Command events equal to the command held before them (the skipped ones left out)."""
    c = np.where(skipped, np.nan, command)
    known = np.flatnonzero(~np.isnan(c))
    repeat = np.zeros(command.shape, dtype=bool)
    if known.size > 1:
        values = c[known]
        repeat[known[1:][values[1:] == values[:-1]]] = True
    return repeat


def _gaps(t: np.ndarray, factor: float | None) -> np.ndarray:
    """Event indices ending an interval longer than ``factor`` median intervals."""
    if factor is None or t.size < 3:
        return np.zeros(0, dtype=int)
    dt = np.diff(t)
    typical = float(np.median(dt))
    if not typical > 0:
        return np.zeros(0, dtype=int)
    return np.flatnonzero(dt > factor * typical) + 1


def screen_events(events: Events, screening: Screening | None = None, runs=None) -> tuple[Events, FitReport]:
    """Screen a log's events: raise for the unplaceable, skip and count the bad values, flag gaps.

    Parameters
    ----------
    events : Events
        Times, commands, observations, each of shape (n,).
    screening : Screening, optional
        Thresholds; default ``Screening()``.
    runs : array_like of int, optional
        The first event of each run the log says it has (its ``segment``); default one run.
        With ``gap_restarts`` each gap starts one more.

    Returns
    -------
    events : Events
        The same events with every skipped value replaced by NaN (absent);
        the rows are kept, so that indices match the input's. The input itself
        when nothing was skipped.
    report : FitReport

    Raises
    ------
    ValueError
        For a non-finite time or a time before the previous event's, naming the
        event's index and time.
    """
    s = screening if screening is not None else Screening()
    t = np.asarray(events.t, dtype=float)
    command = np.asarray(events.command, dtype=float)
    observation = np.asarray(events.observation, dtype=float)
    _check_times(t)
    masks = {}
    masks["infinite reading"] = np.isinf(observation)
    masks["infinite command"] = np.isinf(command)
    masks["reading out of range"] = _out_of_range(observation, s.reading_quantile, s.reading_margin)
    masks["command out of range"] = _out_of_range(command, s.command_quantile, s.command_margin)
    has_reading = ~np.isnan(observation) & ~masks["infinite reading"] & ~masks["reading out of range"]
    repeated = _repeated_time_readings(t, has_reading) if s.repeated_times else np.zeros(t.size, dtype=bool)
    masks["reading at a repeated time"] = repeated
    bad_command = masks["infinite command"] | masks["command out of range"]
    masks["stuck sensor"] = stuck_runs(t, observation, np.where(bad_command, np.nan, command),
                                       has_reading & ~repeated, s)
    masks["replayed reading"] = _replayed(observation, has_reading & ~repeated & ~masks["stuck sensor"], s)
    skipped = {kind: np.flatnonzero(masks[kind]) for kind in SKIPPED}
    flagged = {"gap": _gaps(t, s.gap)}
    merged = np.flatnonzero(_repeated_commands(command, bad_command)) if s.merge_repeated_commands else np.zeros(0, int)
    starts = np.zeros(1, dtype=int) if runs is None else np.asarray(runs, dtype=int)
    if s.gap_restarts:
        starts = np.union1d(starts, flagged["gap"])
    flagged["gap"] = np.setdiff1d(flagged["gap"], starts)  # nothing is carried across a gap where a run starts
    report = FitReport(t.size, MappingProxyType(skipped), MappingProxyType(flagged), t, merged, starts)
    screened = report.apply(events)
    for kind, values, what in (("command", command, "command"), ("observation", observation, "reading")):
        kept = np.asarray(getattr(screened, kind), dtype=float)
        if screened is not events and np.isnan(kept).all() and not np.isnan(values).all():
            raise ValueError(f"the screening skipped every {what} of the log: {report.summary()}")
    return screened, report


def screen_for_fit(events: Events, screening=None, stacklevel: int = 3, runs=None) -> tuple[Events, FitReport | None]:
    """:func:`screen_events` as ``fit`` calls it, with a :class:`FitWarning` when anything was skipped or flagged.

    ``screening``: None (the default thresholds), a :class:`Screening`, or False (no screening:
    the events as given and no report). ``runs``: the first event of each run (:func:`screen_events`).
    """
    if screening is False:
        return events, None
    if screening is not None and not isinstance(screening, Screening):
        raise TypeError(f"screening must be None, False or a Screening, got {screening!r}")
    events, report = screen_events(events, screening, runs)
    if not report.clean:
        warnings.warn(f"fit: {report.summary()} (see fit_report_)", FitWarning, stacklevel=stacklevel)
    return events, report
