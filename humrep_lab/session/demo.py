"""``humrep demo``: a complete simulated session, headless — the lab's main job in one command.

``protocols/demo.toml`` against the simulated lab (controller, tracker and trigger box
simulators on loopback, driven by the real drivers; a plant drawn from the plausible range, not
the planner's constants): connect → frame calibration → humerus digitizing → prepare → map →
program → upload → run + capture → verify → refine → report. Prints each step as it ends and a
summary of the session folder's results.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

PREDICTED = ("simulated: the controller is a model whose constants (a plant drawn at random) "
             "differ from the planner's, the tracker is synthetic (0.1 mm noise, its own "
             "clock); at the robot the same steps measure the controller's joint stream and "
             "the Optotrak")


def demo_protocol() -> Path:
    """``protocols/demo.toml`` of this checkout."""
    p = Path(__file__).resolve().parents[2] / "protocols" / "demo.toml"
    if not p.is_file():
        from humrep_lab.errors import InputFormatError

        raise InputFormatError("the demo protocol is missing (humrep demo runs from a checkout "
                               "of the repository)", path=p)
    return p


def run_session_demo(sessions: str | Path, protocol: str | Path | None = None,
                     echo: bool = True) -> dict[str, Any]:
    """Run the demo protocol as a new session under ``sessions``; returns the summary."""
    from humrep_lab.session.engine import Engine, ProtocolConsent
    from humrep_lab.session.launch import open_session

    t0 = time.perf_counter()
    ses = open_session(protocol=protocol or demo_protocol(), sessions_root=sessions, sim=True)
    engine = Engine(ses.store, ses.steps, ses.handlers,
                    consent=ProtocolConsent(ses.protocol.robot_consent == "granted"),
                    instruments=ses.instruments)
    seconds: dict[str, float] = {}
    started: dict[str, float] = {}

    def on_event(ev) -> None:
        if ev.kind == "step_started":
            started[ev.step] = ev.t_monotonic
        elif ev.kind == "step_finished":
            seconds[ev.step] = round(ev.t_monotonic - started.get(ev.step, ev.t_monotonic), 2)
            if echo:
                tail = f" ({ev.message})" if ev.message else ""
                print(f"  {ev.step:32s} {ev.data.get('status')} in {seconds[ev.step]:.1f} s"
                      f"{tail}", file=sys.stderr, flush=True)

    engine.subscribe(on_event)
    try:
        result = engine.run()
    finally:
        ses.instruments.close()
    summary: dict[str, Any] = {"session": str(ses.store.root), "status": result.status,
                               "reason": result.reason, "seconds": round(
                                   time.perf_counter() - t0, 1),
                               "step_seconds": seconds, "predicted_vs_measured": PREDICTED}
    for spec in ses.steps:
        done = ses.store.completed(spec)
        if done is None:
            continue
        path, rec = done
        summary.setdefault("steps", {})[spec.kind] = {"summary": dict(rec.summary),
                                                      "folder": str(path)}
        if spec.kind == "report" and "report" in rec.outputs:
            summary["report"] = str(path / rec.outputs["report"])
    return summary


def print_summary(s: dict[str, Any]) -> None:
    """The human-readable summary of :func:`run_session_demo`."""
    st = s.get("steps", {})
    print(f"humrep demo: a simulated session, {s['status']} in {s['seconds']} s"
          + (f" ({s['reason']})" if s["reason"] else ""))
    piv = st.get("pivot_probe", {}).get("summary", {})
    if piv:
        print(f"  probe pivot: tip residual {piv['rms_mm']:.3f} mm RMS over {piv['n_poses']} "
              f"poses; against the simulator's tip {piv.get('truth_error_mm', float('nan')):.3f}"
              " mm")
    cal = st.get("calibrate_frames", {}).get("summary", {})
    if cal:
        te = cal.get("truth_error_mm", {})
        td = cal.get("truth_error_deg", {})
        print(f"  frame calibration: residual {cal.get('rms_mm', float('nan')):.3f} mm RMS; "
              f"against the simulator's truth T_R_OT {te.get('T_R_OT', float('nan')):.3f} mm "
              f"{td.get('T_R_OT', float('nan')):.4f} deg, T_EE_HS "
              f"{te.get('T_EE_HS', float('nan')):.3f} mm {td.get('T_EE_HS', float('nan')):.4f} "
              "deg (goal 0.2 mm, 0.1 deg)")
    hum = st.get("digitize_humerus", {}).get("summary", {})
    if hum:
        print(f"  humerus digitizing: head radius {hum['head_radius_mm']:.1f} mm, residual "
              f"{hum['head_rms_mm']:.2f} mm; T_HS_H against the truth "
              f"{hum['truth_error_mm']:.2f} mm {hum['truth_error_deg']:.3f} deg")
    mp = st.get("map", {}).get("summary", {})
    if mp:
        print(f"  mapping with the digitized tool frame: feasible {mp['feasible']}, peak joint "
              f"speed {mp['max_vel_utilisation']:.0%} of the limit")
    run = st.get("run", {}).get("summary", {})
    if run:
        print(f"  run + capture: {run['tracker_frames']} tracker frames, "
              f"{run['joint_samples']} joint samples, {run['dropped']} dropped")
    ver = st.get("verify", {}).get("summary", {})
    if ver:
        print("  first run, nMAE %: " + ", ".join(
            f"{k} {v:.1f}" for k, v in ver["nmae_percent"].items()))
    ref = st.get("refine", {}).get("summary", {})
    for it in ref.get("iterations", []):
        nm = it["nmae_percent"]
        print(f"  refinement run {it['iteration']}: duration {it['duration_error_percent']:+.2f}"
              " %, nMAE % " + ", ".join(f"{k} {v:.1f}" for k, v in nm.items()))
    if ref:
        best = next((it for it in ref.get("iterations", [])
                     if it["iteration"] == ref.get("best_iteration")), {})
        kin = "kinematic goals met" if best.get("kinematic_goals_met") else \
            "kinematic goals NOT met"
        loads = best.get("loads", {})
        peaks = ", ".join(f"{k.replace('_', ' ')} {v['error_at_peak_percent']:.0f} %"
                          for k, v in loads.items())
        verdict = "every goal met" if ref.get("goals_met") else "goals NOT all met"
        print(f"  best run {ref.get('best_iteration')}: {verdict}: {kin} (pose 5 %, velocity "
              f"10 %, acceleration 15 %, duration 1 %); loads' error at peak {peaks} "
              "(goal 10 %)")
    print(f"  {s['predicted_vs_measured']}")
    if "report" in s:
        print(f"  report: {s['report']}")
    print(f"  session folder: {s['session']}  (humrep replay {s['session']} re-derives it)")


def main_demo(sessions: str, as_json: bool) -> int:
    summary = run_session_demo(sessions, echo=not as_json)
    if as_json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
    return 0 if summary["status"] == "completed" else 1
