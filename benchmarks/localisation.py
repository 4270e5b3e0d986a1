"""Contact localisation on the robot's surface (issue 23): body accuracy, point and direction errors, the bound.

    .venv/bin/python benchmarks/localisation.py [--touches 14] [--train-touches N] [--seed 1] [--epochs 30]
        [--touch-surface mesh|primitive] [--methods "surface;rings;..."]

Simulated pushes and taps on links 2-8 at poses 1 and 4, on the collision meshes (``--touch-surface
primitive``: on the robot table's cylinders, as the built-in dataset; training recordings of another seed
choose the surface localiser's nearer-body margin and train the learned head), scored for
``momentum-isolation`` with the surface localiser (``method=surface``: by default each body's line-of-action
error refined over its surface, a margin per extra joint, the recording's own rest noise and a cone of mu
1.0; then each of those four undone alone, all four (the last default), and the earlier per-sample margin; its
candidates
at the default resolution and at the other, ``localiser__resolution=uniform|noise``; its point
refined by the line-of-action search, and with the earlier neighbour mean, ``localiser__refine=neighbours``),
the earlier ring isolator (``method=rings``) and a learned link head (``rt2dcnn``,
``isolate=True``, ``class_weight="balanced"``, ``--epochs`` epochs, trained for the body and as the
classifier's twin, ``link_training="twin"``; its accuracy on the bodies its training side touched and
the count of touches on others apart): body accuracy per touch, the
same over the touches the identifiability bound calls identifiable at their pose
(`observers.localisation.surface_identifiability`, 'nearest' count), point and force-direction
errors. Then what the residual allows, touch by touch (`signal_limits`: whether the simulator's true
point explains the event better than every other body's best fit, and the share named right on the touches
where it does and where it does not), and the surface localiser's streaming cost per contact sample on one
test recording:
the update alone and the update with the refined point read (p50, p99, us). Prints one block
per method and the bound per body and pose.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contactbench.compare import registry  # noqa: E402
from contactbench.compare.localisation import LocalisationErrors, localisation_errors, nameable_bodies  # noqa: E402
from contactbench.compare.metrics import IsolationCounts, isolation_metrics  # noqa: E402
from contactbench.data.sim.builtin import DatasetSpec, simulate_job  # noqa: E402
from contactbench.data.sim.plant import TOUCH_SURFACES, SimulationConfig  # noqa: E402


def dataset(seed: int, touches: int, gestures=("ST", "P"), surface: str = "mesh") -> list:
    spec = DatasetSpec(seed=seed, poses=("1", "4"), gestures=gestures, recordings_per_gesture=1,
                       touches_per_recording=touches, free_motion_recordings=0, moving_recordings_per_gesture=0,
                       links=(2, 3, 4, 5, 6, 7, 8), config=SimulationConfig(touch_surface=surface))
    return [simulate_job(spec, job) for job in spec.jobs()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--touches", type=int, default=14, help="touches per recording (4 recordings a side)")
    parser.add_argument("--train-touches", type=int, default=None,
                        help="touches per training recording (default --touches): the learned head trains on them, "
                             "the surface localiser chooses its margin on them")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--epochs", type=int, default=30, help="training epochs of the learned link head")
    parser.add_argument("--touch-surface", choices=TOUCH_SURFACES, default="mesh",
                        help="where the simulated touches land: the collision meshes or the table's cylinders")
    parser.add_argument("--methods", default=None,
                        help="methods to run, separated by ';' (default all): surface, rings, learned, or a full name")
    args = parser.parse_args()
    from contactbench.observers.localisation import SurfaceLocaliser

    other = "uniform" if SurfaceLocaliser().resolution == "noise" else "noise"
    last = {"localiser__choice": "line", "localiser__rule": "nearest", "localiser__noise": "training",
            "localiser__mu": 0.7}
    methods = {"surface": ("momentum-isolation", {}),
               f"surface, resolution {other}": ("momentum-isolation", {"localiser__resolution": other}),
               "surface, grid errors": ("momentum-isolation", {"localiser__choice": "line"}),
               "surface, nearest-body margin": ("momentum-isolation", {"localiser__rule": "nearest"}),
               "surface, training noise": ("momentum-isolation", {"localiser__noise": "training"}),
               "surface, cone mu 0.7": ("momentum-isolation", {"localiser__mu": 0.7}),
               "surface, last default (line, nearest, training noise, mu 0.7)": ("momentum-isolation", last),
               "surface, margin per sample": ("momentum-isolation", {**last, "localiser__choice": "margin"}),
               "surface, neighbour mean": ("momentum-isolation", {"localiser__refine": "neighbours"}),
               "rings": ("momentum-isolation", {"method": "rings"}),
               f"learned rt2dcnn, {args.epochs} epochs": ("rt2dcnn", {"isolate": True, "class_weight": "balanced",
                                                                       "hop": 2, "max_epochs": args.epochs}),
               f"learned rt2dcnn twin, {args.epochs} epochs": ("rt2dcnn", {"isolate": True, "class_weight": "balanced",
                                                                            "hop": 2, "max_epochs": args.epochs,
                                                                            "link_training": "twin"})}
    wanted = None if args.methods is None else set(args.methods.split(";"))
    unknown = sorted(w for w in wanted or () if not any(_named(m, {w}) for m in methods))
    if unknown:
        parser.error(f"--methods: no method {', '.join(map(repr, unknown))}; known: {'; '.join(methods)}")
    t0 = time.process_time()
    train_touches = args.touches if args.train_touches is None else args.train_touches
    if min(args.touches, train_touches) < 1:
        parser.error("--touches and --train-touches must be 1 or more")
    train, test = (dataset(seed, touches, surface=args.touch_surface) for seed, touches in (
        (args.seed + 100, train_touches), (args.seed, args.touches)))
    print(f"simulated {len(train)} + {len(test)} recordings in {time.process_time() - t0:.0f} s CPU")
    from contactbench.data.robot import RobotModel
    from contactbench.data.robots import PANDA
    from contactbench.observers.localisation import surface_identifiability

    model = RobotModel.for_robot("panda")
    bound = {}
    for pose in ("1", "4"):
        bound[pose] = surface_identifiability(model, PANDA, np.array(PANDA.poses[pose]), np.array(PANDA.sim.tau_noise))
        print(f"bound pose {pose}: " + "; ".join(
            f"body {b} identifiable {v['identifiable_pct']:.0f} % (nearest-first {v['nearest_pct']:.0f} %, "
            f"rank {v['rank']:.0f}, cond {v['condition']:.2g}, confused with {v['confused_with']})"
            for b, v in bound[pose].items()))
    surface = None
    for method, (name, params) in methods.items():
        if wanted is not None and not _named(method, wanted):
            continue
        t0 = time.process_time()
        detector = registry.make(name, **params).fit(train)
        nameable = nameable_bodies(detector)
        counts, errors, right, total = IsolationCounts(), LocalisationErrors(), 0, 0
        for rec in test:
            decisions = detector.process(rec)
            counts = counts + isolation_metrics(rec.contact, rec.truth.link, decisions.contact, decisions.link,
                                                nameable=nameable)
            errors = errors + localisation_errors(rec, decisions)
            for s, e in _runs(rec.contact):
                body = int(np.bincount(rec.truth.link[s:e]).argmax())
                named = decisions.link[s:e][decisions.contact[s:e] & (decisions.link[s:e] >= 0)]
                if named.size == 0 or bound[rec.meta.pose][body]["nearest_pct"] < 50:
                    continue
                total += 1
                right += int(np.bincount(named).argmax() == body)
        conf = counts.confusion
        acc = 100 * np.trace(conf) / conf.sum()
        per = {b: f"{100 * conf[b, b] / conf[b].sum():.0f}" for b in range(10) if conf[b].sum()}
        seen = "" if nameable is None else (f"; {counts.seen_acc:.1f} % on the bodies it was trained on {nameable}, "
                                            f"{counts.unseen_touches} touches on others")
        print(f"{method}: {acc:.1f} % of {conf.sum()} touches named right (per body {per}){seen}; "
              f"{100 * right / max(total, 1):.1f} % of {total} on bodies identifiable at their pose (bound >= 50 %); "
              f"margin {getattr(detector, 'margin_', None)}; {errors.summary()}; {time.process_time() - t0:.0f} s CPU")
        print("  confusion rows true:", {b: conf[b, :9].tolist() for b in range(10) if conf[b].sum()})
        if method == "surface":
            surface = detector
    if surface is not None:
        signal_limits(surface, test)
        latency(surface, test[0])


def _named(method: str, wanted: set[str]) -> bool:
    """Whether ``--methods`` asks for ``method``: its full name, or its first word ("learned")."""
    return any(method == w or method.startswith(w + " ") for w in wanted)


def signal_limits(detector, recordings) -> None:
    """What the residual itself allows, touch by touch: does the true contact explain it best?

    Each test recording is walked as `IsolatingDetector` processes it; at the end of each of the
    detector's events, for every touch it overlaps, the error the touch's true point leaves
    (`SurfaceLocaliser.line_error`: one line of action through the simulator's point, its best push there)
    is set against every body's best (``errors_``). A touch (its run of true contact, scored on its longest
    event; its body the run's) is *allowed* where the true point beats every other body's best fit: no search
    over the surface can name the true body where another body explains the residual better than the true
    contact does. A *search miss* is a touch whose body's best error exceeds the true point's (the search did
    not reach the true point's fit, or the true push lies outside the localiser's cone, which the true point's
    error does not ask).
    """
    allowed = {True: [0, 0], False: [0, 0]}  # allowed -> [named right, touches]
    misses = 0
    for rec in recordings:
        contact = detector.contact_.process(rec)
        tracker, start = detector._tracker(rec.meta), None
        localiser, t = tracker.localiser, rec.t - rec.t[0]
        touches = [x for x in rec.meta.extra.get("touches", []) if "point" in x]
        runs = [(a, b, int(np.bincount(rec.truth.link[a:b]).argmax())) for a, b in _runs(rec.contact)]
        scored: dict[int, tuple] = {}  # touch run start -> (overlap, named, body, true point's error, body errors)
        for k, named in detector._walk(tracker, rec, contact):
            start = k if start is None else start
            if k + 1 < rec.n_samples and contact.contact[k + 1]:
                continue
            for a, b, body in runs:
                overlap = min(k + 1, b) - max(start, a)
                began = [x for x in touches if x["link"] == body and x["start"] <= t[a] + 0.05]  # contact follows
                if named < 0 or body <= 0 or not began or overlap <= scored.get(a, (0,))[0]:
                    continue
                point = np.asarray(max(began, key=lambda x: x["start"])["point"])
                scored[a] = (overlap, named, body, localiser.line_error(point, body), localiser.errors_.copy())
            start = None
        bodies = list(localiser.bodies_)
        for _, named, body, truth, errors in scored.values():
            own = errors[bodies.index(body)]
            key = bool(truth < np.delete(errors, bodies.index(body)).min())
            allowed[key][0] += int(named == body)
            allowed[key][1] += 1
            misses += int(own > truth * (1 + 1e-9))
    (yes, n_yes), (no, n_no) = allowed[True], allowed[False]
    print(f"signal limits: on {n_yes} of {n_yes + n_no} touches the true point explains the residual better than "
          f"every other body's best fit, {100 * yes / max(n_yes, 1):.1f} % of them named right (longest event); on "
          f"the other {n_no}, {100 * no / max(n_no, 1):.1f} %; search misses (the touched body's best worse than "
          f"its true point): {misses}")


def latency(detector, recording) -> None:
    """Wall time per contact sample of the surface localiser: its update, and the update with the point read."""
    contact = detector.contact_.process(recording)
    residual = contact.diagnostics["residual"]
    samples = np.flatnonzero(contact.contact)
    contact_samples = set(samples.tolist())
    for read in (False, True):
        tracker = detector._tracker(recording.meta)
        times = []
        for k in samples:
            start = time.perf_counter()
            if tracker.step(True, recording.q[k], residual[k]) >= 0 and read:
                tracker.localiser.point_
            times.append(time.perf_counter() - start)
            if k + 1 not in contact_samples:
                tracker.step(False, recording.q[k], None)
        times = np.array(times[1:]) * 1e6
        print(f"latency per contact sample ({'update and point read' if read else 'update'}, {len(times)} samples): "
              f"median {np.median(times):.0f} us, p99 {np.percentile(times, 99):.0f} us (1 kHz budget: 1000 us)")


def _runs(contact):
    from contactbench.data.recording import label_runs

    return label_runs(np.asarray(contact).astype(np.int8), value=1)


if __name__ == "__main__":
    main()
