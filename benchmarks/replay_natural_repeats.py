"""Natural repeats against replays: what the screening's replay guard (asami_prob.screening) separates.

A nearly noiseless machine moving the same way twice repeats its readings value for value; a logger
that flushes its buffer twice repeats them too. For every repeat :func:`replayed_stretches` finds
with the jump rule off (``REPLAY_JUMP = 0``; the noise guard stays), this prints the sum of the two
ends' differences between the copy's neighbours and the original's, over max(step, noise) (the
``REPLAY_JUMP`` score), on clean random machines (``RandomMachine(seed)``, its log's seed ``[seed, 1]``)
and on the fault suite's "30 s replayed" logs of four domains, and how many of each a threshold keeps.
With ``--clean`` it counts the clean random machines the screening, as it is, takes a replay on.

Seeds: tuning 5000+ (``--first 5000``: REPLAY_JUMP = 3 was chosen there), report 6000+ (the default).

Run::

    python benchmarks/replay_natural_repeats.py --first 5000     # the tuning table
    python benchmarks/replay_natural_repeats.py                  # report seeds
    python benchmarks/replay_natural_repeats.py --clean --first 5000 --machines 60   # the rule as it is
"""

from __future__ import annotations

import argparse

import numpy as np

import asami_prob.screening as screening
from asami_prob.sims import DOMAINS, RandomMachine
from asami_prob.sims.faults import FAULTS

THRESHOLDS = (2.0, 2.5, 3.0, 3.5, 4.0)


def scores(values: np.ndarray) -> list[float]:
    """The REPLAY_JUMP score of each repeat found with the jump rule off."""
    step, noise = screening.quantisation(values)
    saved, screening.REPLAY_JUMP = screening.REPLAY_JUMP, 0.0
    try:
        found = screening.replayed_stretches(values)
    finally:
        screening.REPLAY_JUMP = saved
    out = []
    for j, k, length in found:
        ends = 0.0
        if j > 0:
            ends += abs(values[k - 1] - values[j - 1])
        if k + length < values.size:
            ends += abs(values[k + length] - values[j + length])
        out.append(ends / max(step, noise))
    return out


def _readings(log) -> np.ndarray:
    return log.observation[np.isfinite(log.observation)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=6000, help="first seed (5000+: tuning, 6000+: report)")
    parser.add_argument("--machines", type=int, default=100, help="clean random machines")
    parser.add_argument("--replays", type=int, default=60, help="replayed logs per domain")
    parser.add_argument("--clean", action="store_true", help="only count clean machines the screening flags")
    args = parser.parse_args()
    machines = range(args.first, args.first + args.machines)
    if args.clean:
        flagged = []
        for seed in machines:
            machine = RandomMachine(seed)
            log = machine.simulate(machine.trial_duration, seed=[seed, 1])
            skipped = screening.screen_events(log.events())[1].skipped["replayed reading"].size
            if skipped:
                flagged.append((seed, skipped, log.n_observations))
        print(f"clean random machines {machines.start}-{machines.stop - 1}: {len(flagged)} with readings skipped "
              f"as replayed {flagged}")
        return
    natural = {}
    for seed in machines:
        machine = RandomMachine(seed)
        found = scores(_readings(machine.simulate(machine.trial_duration, seed=[seed, 1])))
        if found:
            natural[seed] = found
    k = list(FAULTS).index("30 s replayed") + 1  # the fault suite's seed: its place after "clean"
    replays = []
    for name in ("aibo", "temperature", "throttle", "tank"):
        domain = DOMAINS[name]()
        for seed in range(args.first, args.first + args.replays):
            log = FAULTS["30 s replayed"](domain.simulate(domain.trial_duration, seed), np.random.SeedSequence([seed, k]))
            found = scores(_readings(log))
            replays.append(max(found) if found else None)
    every = [x for v in natural.values() for x in v]
    print(f"clean random machines {machines.start}-{machines.stop - 1}: {len(every)} natural repeats on "
          f"{len(natural)} machines; score range {min(every, default=np.nan):.2f}-{max(every, default=np.nan):.2f}")
    found = [r for r in replays if r is not None]
    print(f"replayed logs (4 domains x {args.replays}): {len(found)} with a repeat; score median "
          f"{np.median(found):.3g}, min {min(found):.3g}")
    print(f"{'threshold':>10}{'natural repeats kept':>22}{'machines':>10}{'replays kept':>14}")
    for t in THRESHOLDS:
        kept = {s for s, v in natural.items() if max(v) > t}
        print(f"{t:>10g}{sum(x > t for x in every):>22}{len(kept):>10}{f'{sum(r > t for r in found)}/{len(replays)}':>14}")


if __name__ == "__main__":
    main()
