"""synthesize_gains: solve the estimator's robust LMI offline over the certified region, verify it on
a denser grid, calibrate the residual gate and the divergence monitor by a Monte Carlo of
fault-free runs over the declared envelope and uncertainty, and write the estimator's gains as a
ROS 2 parameter file (written atomically; nothing is written when any step fails)."""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..core.analysis import IllPosedError
from ..core.calibration import CalibrationError, calibrate, load_envelope, load_uncertainty
from ..core.controller import load_controller_config
from ..core.params import ConfigError, load_plant_config, read_ros_params
from ..core.simulate import package_config_dir
from ..core.synthesis import (GainsError, SynthesisError, build_design, gains_to_params, load_estimator_config,
                              solve_lmi, steady_fault_noise_gain, write_gains)
from . import options as opts

CAL_KEYS = ("runs", "duration_s", "threshold_margin", "threshold_floor_pa", "threshold_high_ratio", "noise_multiplier", "false_alarm_target",
            "filter_time_constant_s", "release_time_constant_s", "arm_after_s", "baseline_window_s",
            "monitor_margin", "monitor_floor_pa", "monitor_samples")


def progress_bar(label: str):
    """A progress callback (done, total): tqdm on a terminal, a line every 10 % otherwise.  Time
    and ETA count from the first call, the start of the phase: the verification grid's callback is
    made only after the LMI solve, whose 10-40 s used to be taken for the first point ("1/4900, 40 s,
    ETA 196062 s")."""
    state = {"bar": None, "last": -1, "t0": None, "d0": 0}

    def cb(done, total):
        if sys.stderr.isatty():
            if state["bar"] is None:
                from tqdm import tqdm
                state["bar"] = tqdm(total=total, desc=label, unit="run" if "run" in label else "pt")
            state["bar"].update(done - state["bar"].n)
            if done >= total:
                state["bar"].close()
        else:
            now = time.monotonic()
            if state["t0"] is None:
                state["t0"], state["d0"] = now, done
            pct = int(100 * done / total) // 10
            if pct != state["last"]:
                state["last"] = pct
                el = now - state["t0"]
                rate_done = done - state["d0"]
                eta = f"{el / rate_done * (total - done):.0f} s" if rate_done > 0 and el > 0 else "?"
                print(f"{label}: {done}/{total} ({100 * done / total:.0f} %), {el:.0f} s, ETA {eta}",
                      file=sys.stderr, flush=True)
    return cb


def check_out_file(path) -> None:
    """--out names a file that can be written (checked before the minutes of work): ConfigError otherwise."""
    out = Path(path)
    if out.is_dir():
        raise ConfigError(f"--out {str(out)!r}: is a directory, give the gains file to write")
    parent = out.parent
    if not parent.is_dir():
        raise ConfigError(f"--out {str(out)!r}: directory {str(parent)!r} does not exist")
    try:  # a probe file where write_gains puts its temp file (os.access says yes to root, also in /proc)
        with tempfile.NamedTemporaryFile(dir=parent, prefix=f".{out.name}.", suffix=".probe"):
            pass
    except OSError as err:
        raise ConfigError(f"--out {str(out)!r}: cannot write in {str(parent)!r}: {err.strerror or err}") from None


@opts.pipe_safe
def main(argv=None) -> int:
    cdir = package_config_dir()
    ap = opts.Parser(prog="synthesize_gains", description=__doc__)
    ap.add_argument("--plant", default=str(cdir / "eha_params.yaml"), help="plant parameter file")
    ap.add_argument("--estimator", default=str(cdir / "estimator.yaml"), help="estimator design file")
    ap.add_argument("--controller", default=str(cdir / "controller.yaml"), help="controller file (calibration runs)")
    ap.add_argument("--envelope", default=str(cdir / "envelope.yaml"), help="operating envelope (calibration)")
    ap.add_argument("--uncertainty", default=str(cdir / "uncertainty.yaml"), help="model uncertainty (calibration)")
    ap.add_argument("--out", default=str(cdir / "uio_gains.yaml"), help="gains file to write")
    ap.add_argument("--measured", nargs="+", help="override measured_outputs")
    ap.add_argument("--faulty", nargs="+", help="override faulty_sensors")
    ap.add_argument("--fault-scale", type=opts.positive_float, help="override design.scaling.fault_pa")
    ap.add_argument("--bandwidth", type=opts.positive_float, help="override design.fault_bandwidth_hz")
    ap.add_argument("--runs", type=opts.positive_int, help="override calibration.runs (Monte Carlo size)")
    ap.add_argument("--workers", type=opts.local_workers, default=2, help="processes for the calibration runs")
    ap.add_argument("--analyze-only", action="store_true", help="print the analysis and stop")
    args = ap.parse_args(argv)
    try:
        check_out_file(args.out)
        plant_cfg = load_plant_config(args.plant)
        over = {}
        if args.measured:
            over["measured_outputs"] = tuple(args.measured)
        if args.faulty:
            over["faulty_sensors"] = tuple(args.faulty)
        if args.bandwidth is not None:
            over["fault_bandwidth_hz"] = args.bandwidth
        est0 = load_estimator_config(args.estimator)
        if args.fault_scale is not None:
            over["scaling"] = {**est0.scaling, "fault_pa": args.fault_scale}
        est = load_estimator_config(args.estimator, **over)
        cal = dict(read_ros_params(args.estimator, "estimator").get("calibration", {}))
        missing = [k for k in CAL_KEYS if k not in cal]
        if missing:
            raise ConfigError(f"{args.estimator}: calibration needs {missing}")
        if args.runs is not None:
            if args.runs < 2:
                raise ConfigError("--runs must be >= 2")
            cal["runs"] = args.runs
        env = load_envelope(args.envelope)
        unc = load_uncertainty(args.uncertainty, plant_cfg.plant)
        design = build_design(plant_cfg, est)
        print(design.analysis.summary())
        if args.analyze_only:
            return 0
        r = est.region
        print(f"solving the LMI over {int(np.prod(r['design_points']))} design grid points (Clarabel; no progress "
              f"until it ends, ~10-30 s here), then verifying on {int(np.prod(r['verify_points']))} points ...",
              file=sys.stderr, flush=True)
        gains = solve_lmi(design, progress=progress_bar("verification grid"))
        c = gains.certificate
        print(f"LMI: {c['solver']} {c['status']} in {c['solve_time_s']:.1f} s over {c['design_grid_points']} grid "
              f"points; verified on {c['verify_grid_points']} points: max eig(N'PN - P) = "
              f"{c['quadratic_stability_max_eig']:.3e} < 0 (worst at {c['worst_margin_state']}), worst rho(N) = "
              f"{c['worst_rho_N']:.4f}, nominal rho(N) = {c['rho_N']:.4f}, min eig(P) = {c['p_min_eig']:.3g}; rate: max "
              f"eig(N'PN - rho_max^2 P) = {c['rate_max_eig']:.3e} < 0; H2 of the weighted error <= "
              f"{c['h2_verified_max']:.4g} (numpy) <= {c['h2_bound_scaled']:.4g} (solver bound)")
        g = steady_fault_noise_gain(design, gains.K)
        print(f"fault estimate: noise gain {g:.3f} (RMS error per unit RMS noise), bandwidth "
              f"{est.fault_bandwidth_hz} Hz; phi covered {c['lipschitz_phi_covered']:.2e}")
        ctrl, _ = load_controller_config(args.controller)
        gate, monitor, rep = calibrate(design, gains.K, plant_cfg, ctrl, cal, env, unc, g, n_runs=int(cal["runs"]),
                                       duration_s=float(cal["duration_s"]), workers=args.workers,
                                       progress=progress_bar("calibration runs"))
        print(f"residual gate: {rep['runs']} fault-free runs ({rep['runs_noise_free']} noise-free); largest fake "
              f"fault level {[round(v, 1) for v in rep['fake_fault_level_max_pa']]} Pa -> thresholds low "
              f"{[round(v, 1) for v in gate.threshold_low]}, high {[round(v, 1) for v in gate.threshold_high]} Pa "
              f"(+ {gate.noise_multiplier} x {g:.3f} x measured noise std); false-alarm rate "
              f"{rep['false_alarm_rate']:.4%} (target {rep['false_alarm_target']:.2%}); minimum detectable fault "
              f"{[round(v) for v in rep['min_detectable_fault_pa']]} Pa, fully compensated above "
              f"{[round(v) for v in rep['min_compensated_fault_pa']]} Pa (noise-free)")
        print(f"divergence monitor: healthy innovation bound {[round(v) for v in monitor.innovation_bound if v < 1e29]} "
              f"for {monitor.samples} samples")
        doc = gains_to_params(design, gains, calibration=gate.to_dict(), monitor=monitor.to_dict())
        doc["estimator"]["ros__parameters"]["certificate"]["calibration"] = rep
        header = ("# Generated by synthesize_gains -- do not edit: the estimator checks the hash and rho(N).\n"
                  f"# plant: {args.plant}\n# estimator: {args.estimator}\n")
        try:
            write_gains(args.out, doc, header)
        except OSError as err:
            raise ConfigError(f"--out {args.out!r}: writing failed: {err.strerror or err}") from None
        print(f"wrote {args.out}")
        return 0
    except (ConfigError, IllPosedError, SynthesisError, GainsError, CalibrationError) as exc:
        print(f"synthesize_gains: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # Ctrl-C: one line, not the solver's traceback; nothing was written
        print(f"synthesize_gains: interrupted, {args.out} not written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
