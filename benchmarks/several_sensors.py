"""Several sensors, one state (issue 27): the two-sensor Aibo, learned jointly, alone, and with the camera dead.

    python benchmarks/several_sensors.py [--seeds 0 1 2 3 4] [--duration 150]

On :class:`~asami_prob.sims.TwoSensorAibo` (camera and IR ranger) for each reported seed, 150 s:

* ``joint``: ``KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4))``;
* ``camera alone``, ``ir alone``: the one-sensor ``KalmanASAMI(Polynomial(3), Polynomial(4))`` on the log of
  that sensor only (the same times, commands and readings);
* ``joint, camera dead``: the joint filter on the log with the camera dead from 75 s on
  (``sims.faults.dead_sensor(log, seed, start=(0.5, 0.5), sensor="camera")``).

Errors (:mod:`asami_prob.evaluation`): each sensor model against its own ground truth
(``TwoSensorAibo.ground_truths()``: the camera at 1000-3000 mm, the IR at 900-1500 mm) after the
best affine map into mm; the action model after the best scale, mm/s; the state: the RMSE, at every reading time of
the full log (either sensor) from 75 s on, of the true distance against the best affine map of
the estimated state (mm). Every run is evaluated at those same times: the fitted filter is run
again, streamed, using the readings its own log has and only predicting
(``SeveralSensorKalman.predict``) at the others, so a run that lost the camera is judged where
the robot is out of the IR's range too; the rows ``near`` keep only the times the robot is within
the IR's range (true distance at most 1500 mm), where the IR can take over. The alone runs are the several-sensor path with one
sensor, which is the one-sensor ``KalmanASAMI`` to rounding (``tests/test_several_sensors.py``). The seeds reported are 0-4; seed 101 was used to look at the filter while writing it
(nothing was chosen on any seed).
"""

from __future__ import annotations

import argparse

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import action_error, sensor_error
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.sims import TwoSensorAibo
from asami_prob.sims.faults import dead_sensor

DEAD_FROM = 0.5  # fraction of the run: 75 s of 150
SWITCH = 1.0  # the switch_ratio reported (per sensor: a dict); ir=4, 16 looked at on tuning seeds 101-103, not adopted (docs/several_sensors.md)
NEAR = 1500.0  # mm: the IR's range, where it can take over (the state error there is also reported)


def tracked(kf, log: Log, names, alive: Log, start: float):
    """Stream ``alive``'s sensor events into ``kf`` (fitted on ``log``'s domains): the readings ``log`` has are
    used, the others only predicted to; returns the times (from ``start`` on) of ``alive``'s readings, the
    state there, and the true state."""
    has = {name: set(log.t[~np.isnan(log.readings[name])].tolist()) for name in names}
    events = alive.sensor_events()
    kf.reset({name: basis.domain for name, basis in ((n, kf.sensor_models[n].basis) for n in names)},
             kf.action_model.basis.domain)
    times, states = [], []
    for t, c, o, k in zip(events.t.tolist(), events.command.tolist(), events.observation.tolist(),
                          events.sensor.tolist()):
        if not np.isnan(c):
            kf.on_command(t, c)
        if k < 0:
            continue
        name = events.names[k]
        if name in names and t in has[name]:
            kf.on_observation(t, o, name)
            w = kf.state_
        else:
            w = kf.predict(t)
        if t - alive.t[0] >= start:
            times.append(t)
            states.append(w)
    return np.array(times), np.array(states), np.interp(times, alive.t, alive.state)


def reading_share(kf, start: float) -> float:
    """The share (%) of the last sensor's readings from ``start`` s on that were reading updates."""
    h = kf.history_
    mine = (h.sensor == len(h.names) - 1) & (h.t >= start)
    return 100.0 * float(np.mean(h.reading_update[mine])) if mine.any() else float("nan")


def state_error(estimate, truth) -> float:
    """RMSE (mm) of the true state against the best affine map of the estimate."""
    design = np.column_stack([np.ones(estimate.size), estimate])
    fit = np.linalg.lstsq(design, truth, rcond=None)[0]
    return float(np.sqrt(np.mean((design @ fit - truth) ** 2)))


def one_seed(seed: int, duration: float, switch=1.0) -> dict:
    domain = TwoSensorAibo()
    truths = domain.ground_truths()
    log = domain.simulate(duration, seed)
    start = DEAD_FROM * duration
    row = {}

    def run(of, sensors):
        ratios = {name: switch[name] for name in sensors if name in switch} if isinstance(switch, dict) else switch
        kf = KalmanASAMI(sensors={name: Polynomial(3) for name in sensors}, action=Polynomial(4),
                         switch_ratio=ratios).fit(of)
        row[f"reading updates, {'+'.join(sensors)}{', camera dead' if of is not log and len(sensors) > 1 else ''}"] = (
            reading_share(kf, start))
        models, action = kf.sensor_models, kf.action_model
        # the state at every reading of the full log from `start` on, same times for every run (refit, streamed)
        _, states, truth = tracked(kf, of, sensors, log, start)
        near = truth <= NEAR
        return models, action, (state_error(states, truth), state_error(states[near], truth[near]))

    models, action, state = run(log, ("camera", "ir"))
    for name in ("camera", "ir"):
        row[f"{name} joint"] = sensor_error(models[name], truths[name])[0]
    row["action joint"] = action_error(action, truths["camera"])[0]
    row["state joint"], row["state joint, near"] = state
    for name in ("camera", "ir"):
        alone = Log(log.t, log.command, state=log.state, sensors={name: log.readings[name]})
        # one sensor through the several path is the one-sensor KalmanASAMI (tests/test_several_sensors.py)
        models, action, state = run(alone, (name,))
        row[f"{name} alone"] = sensor_error(models[name], truths[name])[0]
        row[f"action, {name} alone"] = action_error(action, truths["camera"])[0]
        row[f"state, {name} alone"], row[f"state, {name} alone, near"] = state
    dead = dead_sensor(log, seed, start=(DEAD_FROM, DEAD_FROM), sensor="camera")
    models, action, state = run(dead, ("camera", "ir"))
    row["ir, camera dead"] = sensor_error(models["ir"], truths["ir"])[0]
    row["action, camera dead"] = action_error(action, truths["camera"])[0]
    row["state, camera dead"], row["state, camera dead, near"] = state
    return row


def parse_switch(text: str):
    """``"2"`` -> 2.0; ``"camera=1,ir=4"`` -> {"camera": 1.0, "ir": 4.0}."""
    if "=" not in text:
        return float(text)
    return {name.strip(): float(value) for name, value in (part.split("=") for part in text.split(","))}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--duration", type=float, default=150.0)
    parser.add_argument("--switch", default=None,
                        help="switch_ratio: a number, or per sensor as camera=1,ir=4 (default: the estimator's)")
    args = parser.parse_args(argv)
    switch = SWITCH if args.switch is None else parse_switch(args.switch)
    print(f"switch_ratio {switch}")
    rows = {seed: one_seed(seed, args.duration, switch) for seed in args.seeds}
    keys = list(next(iter(rows.values())))
    print(f"two-sensor Aibo, {args.duration:g} s, seeds {args.seeds}: errors (sensor and state mm, action mm/s)")
    print(f"{'':24s}" + "".join(f"{seed:>9d}" for seed in args.seeds) + f"{'mean':>9s}")
    for key in keys:
        values = [rows[seed][key] for seed in args.seeds]
        print(f"{key:24s}" + "".join(f"{v:9.1f}" for v in values) + f"{np.mean(values):9.1f}")
    mean = {key: np.mean([rows[seed][key] for seed in args.seeds]) for key in keys}
    print()
    print("targets (means):")
    for name in ("camera", "ir"):
        print(f"  {name} joint <= alone: {mean[f'{name} joint']:.2f} vs {mean[f'{name} alone']:.2f}"
              f" ({'met' if mean[f'{name} joint'] <= mean[f'{name} alone'] else 'missed'})")
    best_alone = min(mean["action, camera alone"], mean["action, ir alone"])
    print(f"  action joint < either alone: {mean['action joint']:.2f} vs {best_alone:.2f}"
          f" ({'met' if mean['action joint'] < best_alone else 'missed'})")
    for what, dead, alive in (("ir model", "ir, camera dead", "ir joint"), ("state", "state, camera dead", "state joint"),
                              (f"state within {NEAR:g} mm", "state, camera dead, near", "state joint, near")):
        ratio = mean[dead] / mean[alive]
        print(f"  camera dead from {DEAD_FROM * args.duration:g} s, {what}: {ratio:.2f} x both alive"
              f" ({'met' if ratio <= 1.2 else 'missed'}, target 1.2)")
    wins = {name: sum(rows[s][f"{name} joint"] <= rows[s][f"{name} alone"] for s in args.seeds) for name in ("camera", "ir")}
    wins["action"] = sum(rows[s]["action joint"] < min(rows[s]["action, camera alone"], rows[s]["action, ir alone"])
                         for s in args.seeds)
    print(f"  per seed: camera joint <= alone {wins['camera']}/{len(args.seeds)}, ir {wins['ir']}/{len(args.seeds)},"
          f" action joint < both alone {wins['action']}/{len(args.seeds)}")


if __name__ == "__main__":
    main()
