"""A Monte-Carlo campaign: one simulated mission per (scenario, seed), run as Ray tasks or in a process pool.

Each run writes the folder ``nova sim`` writes (``OUT/s<seed>/<scenario>/metrics.json``, table.md, profile.json,
the post-mortem of a collision) plus ``campaign_run.json`` (the run's parameters, the faults' drawn onsets and the
command that flies it again alone). A run is written in ``OUT/.partial/`` and moved into place when complete, so a
folder with ``metrics.json`` is a finished run: a campaign started again skips it (resume).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

__all__ = ["RunSpec", "parse_seeds", "pending_runs", "run_campaign", "run_one"]


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a campaign."""

    scenario: str
    seed: int
    out: str
    """The campaign directory."""
    fast: bool = True
    duration_s: Optional[float] = None
    config: Optional[str] = None
    """YAML configuration of the stack (None: the defaults)."""
    plant: Optional[str] = None
    """Plant profile (None: nominal)."""
    faults: str = ""
    """Fault list (:func:`nova.campaigns.faults.parse_faults`)."""
    sensing: str = "ideal"
    """The simulated sensors: a sensing profile or a YAML file (``nova sim --sensing``, issue 15)."""
    sim_ukf: tuple = ()
    """``KEY=VALUE`` entries over the simulator's tuned UKF noise (``nova sim --sim-ukf``)."""

    @property
    def folder(self) -> Path:
        return Path(self.out) / f"s{self.seed}" / self.scenario

    def command(self) -> str:
        """The command that flies this run again alone, into ``<out>-rerun/s<seed>``: ``nova sim`` when it has
        no faults (the same metrics), else ``nova campaign run`` with this one seed."""
        rerun = f"{self.out}-rerun/s{self.seed}"
        if self.faults:
            parts = ["nova campaign run", f"--scenario {self.scenario}", f"--seeds {self.seed}"]
        else:
            parts = ["nova sim", f"--scenario {self.scenario}", f"--seed {self.seed}"]
        if self.fast:
            parts.append("--fast")
        if self.duration_s is not None:
            parts.append(f"--duration {self.duration_s:g}")
        if self.config is not None:
            parts.append(f"--config {self.config}")
        if self.plant is not None:
            parts.append(f"--plant {self.plant}")
        if self.sensing != "ideal":
            parts.append(f"--sensing {self.sensing}")
        parts += [f"--sim-ukf {item}" for item in self.sim_ukf]
        if self.faults:
            parts.append(f"--faults {self.faults}")
        else:
            parts.append("--no-plots")
        parts.append(f"--out {rerun}")
        return " ".join(parts)


def parse_seeds(text: str) -> List[int]:
    """Seeds ``A-B`` (inclusive), ``A`` or ``A,B,C``; ValueError otherwise."""
    seeds: List[int] = []
    for part in str(text).split(","):
        a, dash, b = part.strip().partition("-")
        try:
            lo = int(a)
            hi = int(b) if dash else lo
        except ValueError:
            raise ValueError(f"seeds must be A-B, A or A,B,… with integers ≥ 0, got {text!r}") from None
        if lo < 0 or hi < lo:
            raise ValueError(f"seed range {part.strip()!r} must be A-B with 0 ≤ A ≤ B")
        seeds += range(lo, hi + 1)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"a seed is given twice in {text!r}")
    return seeds


def pending_runs(specs: Sequence[RunSpec]) -> List[RunSpec]:
    """The runs without a finished folder (no metrics.json yet)."""
    return [s for s in specs if not (s.folder / "metrics.json").is_file()]


def run_one(spec: RunSpec) -> dict:
    """Fly one run and write its folder; returns {"seed", "scenario", "metrics", "wall_s"} (or "error")."""
    t0 = time.perf_counter()
    try:
        metrics = _fly(spec)
    except Exception:  # a failed run is reported with the campaign, not lost with the worker's stderr
        return {"seed": spec.seed, "scenario": spec.scenario, "error": traceback.format_exc(),
                "wall_s": time.perf_counter() - t0}
    return {"seed": spec.seed, "scenario": spec.scenario, "metrics": metrics, "wall_s": time.perf_counter() - t0}


def _fly(spec: RunSpec) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from nova.campaigns.faults import (FaultyPipeline, activate, apply_plant_faults, crossing_walks, parse_faults,
                                       plant_disturbance)
    from nova.config import load_config
    from nova.pipeline import Pipeline
    from nova.sim.cli import sensing_config
    from nova.sim.config import PlantConfig, SimConfig, parse_sim_ukf_noise
    from nova.sim.postmortem import FlightRecorder, write_postmortem
    from nova.sim.runner import make_mission_world, run_mission
    from nova.sim.world import mission_duration_s

    faults = parse_faults(spec.faults)
    sim = SimConfig(render=not spec.fast,
                    plant=PlantConfig() if spec.plant is None else PlantConfig.profile(spec.plant),
                    sensing=sensing_config(spec.sensing), ukf_noise=parse_sim_ukf_noise(spec.sim_ukf))
    sim = apply_plant_faults(sim, faults)

    def run_length(mission) -> float:
        return float(spec.duration_s) if spec.duration_s is not None else mission_duration_s(mission)

    def walks(mission) -> list:  # a crossing decoy, placed on the mission's path at its onset (the draws below)
        return crossing_walks(activate(faults, spec.seed, run_length(mission)), mission)

    world, config = make_mission_world(spec.scenario, seed=spec.seed, render=not spec.fast,
                                       config=load_config(spec.config), render_rgb=False, walking_decoys=walks)
    duration = run_length(world.mission)
    active = activate(faults, spec.seed, duration)
    crossing_walks(active, world.mission)  # the drawn side and crossing point, for campaign_run.json
    disturb = plant_disturbance(active)
    factory = None
    if active:
        def factory(c, det, mono, s):
            return FaultyPipeline(Pipeline(c, det, mono, s), active)
    result = run_mission(world, seed=spec.seed, duration_s=duration, config=config, sim=sim,
                         pipeline_factory=factory, recorder=FlightRecorder(), disturb=disturb)
    partial = Path(spec.out) / ".partial" / f"s{spec.seed}" / spec.scenario / "run"
    if partial.exists():
        shutil.rmtree(partial)
    result.write(partial, plots=False)
    write_postmortem(result.recording, partial, plots=False)
    (partial / "campaign_run.json").write_text(json.dumps({
        "spec": dataclasses.asdict(spec), "command": spec.command(),
        "faults": [{"name": a.fault.NAME, "onset_s": round(a.onset_s, 4), **a.fault.model_dump(), **a.detail}
                   for a in active]
        + [{"name": f.NAME, **f.model_dump()} for f in faults if f.PLANT]}, indent=2) + "\n")
    target = spec.folder
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists():  # an unfinished folder (no metrics.json), e.g. a `nova sim` stopped half-way
        shutil.rmtree(target)
    os.replace(partial, target)
    return result.metrics


ProgressFn = Callable[[dict, int, int, float], None]


def _progress_line(result: dict, done: int, total: int, elapsed_s: float, failures: List[int]) -> None:
    from nova.sim.campaign import goal_misses

    if "error" in result:
        status = "ERROR"
    else:
        status = "ok" if not goal_misses(result["metrics"]) else "goal missed"
    if status != "ok":
        failures[0] += 1
    eta = elapsed_s / done * (total - done)
    print(f"[{done}/{total}] s{result['seed']} {result['scenario']}: {status} ({result['wall_s']:.1f} s); "
          f"failures {failures[0]}; elapsed {elapsed_s:.0f} s, ETA {eta:.0f} s", file=sys.stderr, flush=True)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it terminates the pool


def _local(pending: Sequence[RunSpec], workers: int, report: Callable[[dict], None]) -> None:
    import multiprocessing as mp

    pool = mp.get_context("spawn").Pool(workers, initializer=_ignore_sigint)
    try:
        for result in pool.imap_unordered(run_one, pending):
            report(result)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _ray(pending: Sequence[RunSpec], workers: int, address: Optional[str], report: Callable[[dict], None]) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs ray: pip install 'nova-autonomy[campaign]' (or use --backend local)")
    started = not ray.is_initialized()
    if started:  # a local Ray's workers inherit this environment; the task sets MUJOCO_GL itself (_fly)
        kwargs = dict(address=address, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
        if address is None:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
    task = ray.remote(num_cpus=1, max_retries=3)(run_one)  # a task lost with its worker is retried
    refs = [task.remote(s) for s in pending]
    try:
        while refs:
            ready, refs = ray.wait(refs, num_returns=1)
            report(ray.get(ready[0]))
    except BaseException:
        if not started:  # on a cluster: stop this campaign's tasks (a Ray started here goes with its shutdown)
            for r in refs:
                ray.cancel(r, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def run_campaign(specs: Sequence[RunSpec], backend: str = "local", workers: int = 2,
                 ray_address: Optional[str] = None) -> Dict[str, list]:
    """Run the unfinished runs of ``specs``; returns {"skipped": [spec…], "results": [result…]}. A progress line
    per finished run goes to stderr. Ctrl-C stops the workers (finished runs stay, unfinished ones leave nothing)."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an int ≥ 1, got {workers!r}")
    from nova.campaigns.faults import parse_faults

    for spec in {s.faults for s in specs}:
        parse_faults(spec)  # a wrong fault list fails here, not in every worker
    pending = pending_runs(specs)
    skipped = [s for s in specs if s not in pending]
    results: List[dict] = []
    t0, failures = time.perf_counter(), [0]

    def report(result: dict) -> None:
        results.append(result)
        _progress_line(result, len(results), len(pending), time.perf_counter() - t0, failures)

    if skipped:
        print(f"{len(skipped)} of {len(specs)} runs already finished: skipped", file=sys.stderr)
    if pending:
        workers = min(workers, len(pending))
        if backend == "local":
            _local(pending, workers, report)
        else:
            _ray(pending, workers, ray_address, report)
    if specs:
        shutil.rmtree(Path(specs[0].out) / ".partial", ignore_errors=True)
    return {"skipped": skipped, "results": results}
