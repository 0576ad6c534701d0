"""Why the default Kalman models miss the oracle on random machines: small probes, machine by machine (issue 23).

For each tuning machine (``RandomMachine(seed)``, seeds 5000-5999 only; the report set 6000 and
up is never read here; log ``simulate(trial_duration, seed=[seed, 1])`` as in
``benchmarks/tune_on_random_machines.py``) the default ``KalmanASAMI(Polynomial(3),
Polynomial(4))`` is fitted and its sensor and action oracle ratios split into their possible
causes:

* **the yardstick's range** (``S in-range``): the sensor ratio of :func:`evaluate` is taken on
  the 17 states of ``ground_truth()`` over the machine's whole state range; the log may not
  visit all of it, so both the learned and the oracle model extrapolate there. The probe
  recomputes both errors only at the grid states inside the log's 1-99 % state range (the
  affine map a + b S refitted there, as ``evaluate`` does);
* **the filter's state** (``W err %``): the RMSE of the filter's posterior state over the last
  half of the log against the true state, after the best affine map (the gauge), in % of the
  log's state range; a sensor model is only as good as the states it is regressed on;
* **structure the default plant cannot represent**: the same fit with the true lags given as
  known time constants (``Lag(actuation=, sensing=)``, lag machines without drift) and with a
  linear drift basis (``drift=Polynomial(1)``, drift machines without lags);
* **the reading measurement**: the same fit with ``measurement="state"`` (no switch);
* **the gauge's references**: the same fit with the references at 10/90 % of the robust reading
  range and ``switch_ratio=0.25`` (``refs``), beside the response's curvature between the default
  references, ``curv``: the true dW/do secant over the default 25-75 % references over the one
  over the whole robust range (1 for a linear sensor);
* **the noise**: the filter's reading-noise estimate over the true constant noise (in raw
  units; a proportional part, quantisation and a slow sensor's holds add to the truth's), and
  the same fit given the machine's true reading noise (:func:`true_reading_noise`; machines
  without a sensing lag or a slow sensor: ``noise``).

Run::

    python benchmarks/random_machines_probe.py --n 40                 # tuning seeds 5000-5039
    python benchmarks/random_machines_probe.py --n 40 --json probe.json
    python benchmarks/random_machines_probe.py --summarise probe.json

The tables print the medians of the ratios by machine structure (drift, lags) and every
machine's line, worst sensor ratio first.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.estimators.options import Lag
from asami_prob.evaluation import evaluate, oracle_fit, sensor_error
from asami_prob.models import Polynomial
from asami_prob.sims import RandomMachine
from asami_prob.sims.base import GroundTruth

TUNING = range(5000, 6000)
S, A = Polynomial(3), Polynomial(4)


def _ratios(estimator, log, truth) -> dict:
    """The default figures: sensor and action oracle ratios and the success."""
    oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis)
    e = evaluate(estimator.sensor_model, estimator.action_model, truth, oracle=oracle)
    return {"S": float(e.sensor_oracle_ratio), "A": float(e.action_oracle_ratio), "ok": bool(e.success),
            "oracle": oracle, "e": e}


def in_range_ratio(estimator, oracle, log, truth) -> tuple[float, float]:
    """(sensor ratio at the grid states inside the log's 1-99 % state range, the fraction of the grid there)."""
    low, high = np.percentile(log.state, [1, 99])
    inside = (truth.states >= low) & (truth.states <= high)
    if inside.sum() < 3:
        return math.nan, float(inside.mean())
    sub = GroundTruth(commands=truth.commands, velocities=truth.velocities, states=truth.states[inside],
                      observations=truth.observations[inside], state_unit=truth.state_unit,
                      velocity_unit=truth.velocity_unit)
    learned, _, _ = sensor_error(estimator.sensor_model, sub)
    best, _, _ = sensor_error(oracle.sensor_model, sub)
    return (learned / best if best > 0 else math.inf), float(inside.mean())


def state_error(estimator, log) -> float:
    """RMSE of the posterior state against the truth over the last half of the log, after the best affine map, % of range."""
    h = estimator.history
    t, w = np.asarray(h.t, dtype=float), np.asarray(h.state, dtype=float)
    true = np.interp(t, log.t, log.state)
    late = (t >= t[0] + 0.5 * (t[-1] - t[0])) & np.isfinite(w)
    if late.sum() < 3:
        return math.nan
    design = np.column_stack([np.ones(int(late.sum())), w[late]])
    coef, *_ = np.linalg.lstsq(design, true[late], rcond=None)
    rmse = float(np.sqrt(np.mean((true[late] - design @ coef) ** 2)))
    return 100.0 * rmse / float(np.ptp(log.state))


def _references(log, f1: float, f2: float) -> tuple[float, float]:
    from asami_prob.estimators.gauge import robust_reading_range

    low, high = robust_reading_range(log.observation)
    return low + f1 * (high - low), low + f2 * (high - low)


def reading_curve(machine, n: int = 401) -> tuple[np.ndarray, np.ndarray]:
    """(states, mean readings) on ``n`` states across the machine's drawn state range."""
    states = np.linspace(machine.spec.w_low, machine.spec.w_high, n)
    return states, machine.mean_reading(states)


def true_reading_noise(machine, log) -> float:
    """The RMS of the machine's own reading noise over the log's readings, the ADC's rounding included.

    sigma(W) = noise_const + noise_prop |raw(W) - raw0| (:func:`asami_prob.sims.plant.machine_read`), with
    lsb**2 / 12 added for the rounding; readings where the raw response is not finite are left out.
    """
    from asami_prob.sims import plant

    p = machine._plain_parameters()
    seen = np.isfinite(log.observation)
    with np.errstate(all="ignore"):
        raw = np.asarray(machine.raw_response(log.state[seen]), dtype=float)
    raw = raw[np.isfinite(raw)]
    sigma = p[plant.M_NOISE_CONST] + p[plant.M_NOISE_PROP] * np.abs(raw - p[plant.M_RAW0])
    return float(np.sqrt(np.mean(sigma**2) + p[plant.M_LSB] ** 2 / 12.0))


def curvature(machine, log, curve) -> float:
    """The true W-per-reading secant between the 25 % and 75 % references over the one across the robust range."""
    low, high = _references(log, 0.0, 1.0)
    o1, o2 = _references(log, 0.25, 0.75)
    states, readings = curve
    order = np.argsort(readings)
    w = lambda o: float(np.interp(o, readings[order], states[order]))  # noqa: E731
    return ((w(o2) - w(o1)) / (o2 - o1)) / ((w(high) - w(low)) / (high - low))


def _variant(seed, make, log, truth) -> dict:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = _ratios(make().fit(log), log, truth)
        return {"S": r["S"], "A": r["A"], "ok": r["ok"]}
    except Exception as error:  # counted, never hidden
        return {"S": math.nan, "A": math.nan, "ok": False, "error": f"{type(error).__name__}: {error}"}


def probe(seed: int, variants: bool = True) -> dict:
    """Every probe on one tuning machine."""
    if seed not in TUNING:
        raise ValueError(f"seed {seed} is not a tuning seed (5000-5999)")
    machine = RandomMachine(seed)
    s = machine.spec
    log = machine.simulate(machine.trial_duration, seed=[seed, 1])
    truth = machine.ground_truth()
    lags = machine.true_lags
    row = {"seed": seed, "family": machine.family, "action": s.action, "drift": s.drift, "policy": s.policy,
           "lag_a": s.actuation_lag / s.traverse, "lag_s": s.sensing_lag / s.traverse, "hz": s.frame_rate,
           "minutes": s.duration / 60, "unit": s.time_unit, "slow": s.sensor_period > 0,
           "n_obs": int(log.n_observations), "traverses": s.duration / s.traverse}
    began = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kf = KalmanASAMI(S, A).fit(log)
    row["seconds"] = time.perf_counter() - began
    r = _ratios(kf, log, truth)
    row.update(S=r["S"], A=r["A"], ok=r["ok"], reason=r["e"].reason,
               S_pct=100 * float(r["e"].sensor_error) / truth.state_range,
               oracle_pct=100 * float(r["e"].sensor_oracle_error) / truth.state_range)
    row["S_in"], row["grid_in"] = in_range_ratio(kf, r["oracle"], log, truth)
    row["W_err"] = state_error(kf, log)
    row["switch"] = None if kf.switch_time_ is None else float(kf.switch_time_) / log.duration
    row["sigma_hat"] = float(kf.noise_.reading_std())
    row["noise_ratio"] = row["sigma_hat"] / s.noise_const if s.noise_const > 0 else math.nan
    curve = reading_curve(machine)
    row["curv"] = curvature(machine, log, curve)
    if not variants:
        return row
    refs = _references(log, 0.1, 0.9)
    row["refs"] = _variant(seed, lambda: KalmanASAMI(S, A, references=refs, switch_ratio=0.25), log, truth)
    row["state"] = _variant(seed, lambda: KalmanASAMI(S, A, measurement="state"), log, truth)
    if (lags["actuation"] > 0 or lags["sensing"] > 0) and s.drift == "none":
        lag = Lag(actuation=lags["actuation"] or None, sensing=lags["sensing"] or None)
        row["lag"] = _variant(seed, lambda: KalmanASAMI(S, A, lag=lag), log, truth)
    if lags["sensing"] == 0 and s.sensor_period == 0:
        sigma = true_reading_noise(machine, log)
        row["true_sigma"] = sigma
        row["noise"] = _variant(seed, lambda: KalmanASAMI(S, A, reading_noise=sigma), log, truth)
    if s.drift != "none" and lags["actuation"] == 0 and lags["sensing"] == 0:
        row["drift1"] = _variant(seed, lambda: KalmanASAMI(S, A, drift=Polynomial(1)), log, truth)
    return row


def _med(values) -> float:
    v = np.array([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    return float(np.median(v)) if v.size else math.nan


def _p90(values) -> float:
    v = np.array([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    return float(np.percentile(v, 90)) if v.size else math.nan


def _structure(r) -> str:
    lag = r["lag_a"] > 0 or r["lag_s"] > 0
    if r["drift"] != "none":
        return f"drift {r['drift']}" + (" + lag" if lag else "")
    return "lag, no drift" if lag else "no lag, no drift"


def report(rows) -> list[str]:
    out = [f"{'structure':<20}{'n':>4}{'succ':>6}{'S med':>8}{'S p90':>8}{'S in med':>10}{'A med':>8}{'A p90':>8}"
           f"{'W err%':>8}{'state S':>9}{'lag S':>8}{'lag A':>8}{'drift S':>9}{'drift A':>9}{'noise S':>9}{'noise A':>9}{'refs S':>8}{'refs A':>8}"]
    groups = {}
    for r in rows:
        groups.setdefault(_structure(r), []).append(r)
    groups["all"] = rows
    for name, members in groups.items():
        def sub(key, field):
            return [m[key][field] for m in members if key in m]
        out.append(f"{name:<20}{len(members):>4}{sum(m['ok'] for m in members):>6}"
                   f"{_med(m['S'] for m in members):>8.3g}{_p90(m['S'] for m in members):>8.3g}"
                   f"{_med(m['S_in'] for m in members):>10.3g}"
                   f"{_med(m['A'] for m in members):>8.3g}{_p90(m['A'] for m in members):>8.3g}"
                   f"{_med(m['W_err'] for m in members):>8.3g}{_med(sub('state', 'S')):>9.3g}"
                   f"{_med(sub('lag', 'S')):>8.3g}{_med(sub('lag', 'A')):>8.3g}"
                   f"{_med(sub('drift1', 'S')):>9.3g}{_med(sub('drift1', 'A')):>9.3g}"
                   f"{_med(sub('noise', 'S')):>9.3g}{_med(sub('noise', 'A')):>9.3g}"
                   f"{_med(sub('refs', 'S')):>8.3g}{_med(sub('refs', 'A')):>8.3g}")
    for key, bands in (("minutes", (("< 10 min", 0, 10), ("10-30 min", 10, 30), (">= 30 min", 30, math.inf))),
                       ("hz", (("< 3 Hz", 0, 3), ("3-10 Hz", 3, 10), (">= 10 Hz", 10, math.inf)))):
        out.append("")
        out.append(f"{'by ' + key:<16}{'n':>4}{'succ':>6}{'S med':>8}{'S p90':>8}{'A med':>8}"
                   f"{'sigma_o est / true (med, n)':>30}")
        for name, low, high in bands:
            members = [m for m in rows if low <= m[key] < high]
            noise = [m["sigma_hat"] / m["true_sigma"] for m in members if "true_sigma" in m and "sigma_hat" in m]
            out.append(f"{name:<16}{len(members):>4}{sum(m['ok'] for m in members):>6}"
                       f"{_med(m['S'] for m in members):>8.3g}{_p90(m['S'] for m in members):>8.3g}"
                       f"{_med(m['A'] for m in members):>8.3g}{_med(noise):>24.3g} ({len(noise)})")
    out.append("")
    out.append("by the oracle's own sensor error (% of the state range): the yardstick's size")
    out.append(f"{'oracle error':<16}{'n':>4}{'succ':>6}{'S med':>8}{'S p90':>8}{'S err % med':>13}{'W err % med':>13}")
    bands = (("< 0.1 %", 0.0, 0.1), ("0.1-1 %", 0.1, 1.0), (">= 1 %", 1.0, math.inf))
    for name, low, high in bands:
        members = [m for m in rows if low <= m["oracle_pct"] < high]
        if members:
            out.append(f"{name:<16}{len(members):>4}{sum(m['ok'] for m in members):>6}"
                       f"{_med(m['S'] for m in members):>8.3g}{_p90(m['S'] for m in members):>8.3g}"
                       f"{_med(m['S_pct'] for m in members):>13.3g}{_med(m['W_err'] for m in members):>13.3g}")
    out.append("")
    out.append("paired: each variant against the default on the machines it ran on")
    out.append(f"{'variant':<10}{'on':<34}{'n':>4}{'succ':>10}{'S med':>14}{'S p90':>14}{'A med':>12}{'A p90':>12}"
               f"{'crash':>6}")
    on = {"state": "every machine", "lag": "lag, no drift (true lags known)",
          "drift1": "drift, no lag (drift=Polynomial(1))", "noise": "no sensing lag, no slow sensor",
          "refs": "every machine (10/90 %, switch 0.25)"}
    for key, where in on.items():
        members = [m for m in rows if key in m]
        if not members:
            continue
        d_s, v_s = [m["S"] for m in members], [m[key]["S"] for m in members]
        d_a, v_a = [m["A"] for m in members], [m[key]["A"] for m in members]
        out.append(f"{key:<10}{where:<34}{len(members):>4}"
                   f"{sum(m['ok'] for m in members):>4}->{sum(m[key]['ok'] for m in members):<4}"
                   f"{_med(d_s):>6.3g}->{_med(v_s):<6.3g}{_p90(d_s):>6.3g}->{_p90(v_s):<6.3g}"
                   f"{_med(d_a):>5.3g}->{_med(v_a):<5.3g}{_p90(d_a):>5.3g}->{_p90(v_a):<5.3g}"
                   f"{sum('error' in m[key] for m in members):>6}")
    out.append("")
    out.append("machines, worst default sensor ratio first (S, A: default; S in: inside the log's state range; "
               "W err: % of range; state/lag/drift1/noise/refs: S/A of the variant):")
    for r in sorted(rows, key=lambda r: -(r["S"] if not math.isnan(r["S"]) else math.inf)):
        extra = "".join(f" {k} {r[k]['S']:.3g}/{r[k]['A']:.3g}" for k in ("state", "lag", "drift1", "noise", "refs") if k in r)
        sw = "none" if r["switch"] is None else f"{r['switch']:.2f}"
        out.append(f"  {r['seed']} S {r['S']:.3g} ({r['S_pct']:.2g} % vs {r['oracle_pct']:.2g} %) A {r['A']:.3g} "
                   f"ok {int(r['ok'])} S in {r['S_in']:.3g} "
                   f"(grid {r['grid_in']:.2f}) W err {r['W_err']:.2g} % | {r['family']}/{r['action']}/{r['drift']}/"
                   f"{r['policy']} lags {r['lag_a']:.2f},{r['lag_s']:.2f} {r['hz']:.3g} Hz {r['minutes']:.3g} min "
                   f"{r['traverses']:.0f} trav {r['unit']} slow {int(r['slow'])} switch {sw} "
                   f"sigma_o/true {r['noise_ratio']:.2g} curv {r['curv']:.2g} |{extra}")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40, help="machines (default 40)")
    parser.add_argument("--start", type=int, default=5000, help="first seed (tuning seeds 5000-5999 only)")
    parser.add_argument("--no-variants", action="store_true", help="the default fit's probes only")
    parser.add_argument("--json", help="write every machine's figures here")
    parser.add_argument("--summarise", help="print the tables of a saved --json run and stop")
    args = parser.parse_args(argv)
    if args.summarise:
        with open(args.summarise) as f:
            print("\n".join(report(json.load(f))))
        return 0
    seeds = range(args.start, args.start + args.n)
    if seeds.start < TUNING.start or seeds.stop > TUNING.stop:
        parser.error("tuning seeds are 5000-5999: this script never reads the report set")
    began = time.perf_counter()
    rows = []
    for seed in seeds:
        rows.append(probe(seed, variants=not args.no_variants))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1, default=float)
    print(f"probes on tuning machines {seeds.start}-{seeds.stop - 1}: {time.perf_counter() - began:.0f} s")
    print("\n".join(report(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
