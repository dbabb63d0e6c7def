"""Step handlers that use the instruments: connect, frame calibration, humerus digitizing,
upload, run + capture, refinement; and how a session opens its instruments.

``--sim`` opens the simulated lab in this process (:class:`instruments.simlab.SimLab`: the
controller's FTP and HRMP servers on loopback ports, the simulated tracker on the lab clock, a
plant drawn from the plausible range) and talks to it with the real driver. The lab's ground
truth is used only to *report* errors against it (``truth_error_*``), never by an estimator.
``--host H`` opens the real controller (``HUMREP_FANUC_*`` settings) and the tracker through
the lab's OAPI library (``[optotrak]`` settings / ``HUMREP_OAPI_LIBRARY``).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humrep_lab.errors import HumrepError, InputFormatError, check_known_keys
from humrep_lab.session.engine import Instruments, StepContext, StepOutcome
from humrep_lab.session.errors import InstrumentFault
from humrep_lab.session.offline_steps import StepFailed

#: Tracker set-up of a capture: the hemisphere (and the probe when digitizing), 100 Hz.
CAPTURE_RATE_HZ = 100.0


# -- opening the instruments ------------------------------------------------------------------
def open_instruments(*, sim: bool, host: str | None, seed: int = 2020,
                     lab_settings: str | None = None) -> Instruments:
    """The controller, tracker and trigger box of the simulated lab (``sim``) or the real one
    (``host``)."""
    from instruments.fanuc.client import FanucController

    if sim:
        from instruments.fanuc.plant import draw_plant
        from instruments.optotrak.interface import TrackerSettings
        from instruments.optotrak.sim import default_T_EE_HS, lab_tracker_factory, operator_scene
        from instruments.optotrak.trigger import SerialTriggerBox
        from instruments.simlab import SimLab, SimLabSettings

        plant = draw_plant(np.random.default_rng(seed), seed)
        scene = operator_scene(humerus=simulated_bone(default_T_EE_HS()))
        lab = SimLab(SimLabSettings.on_free_ports(), plant=plant.controller_settings(),
                     tracker_factory=lambda clock, robot: lab_tracker_factory(
                         clock, robot, scene=scene, seed=seed + 1))
        try:
            ctrl = FanucController(lab.driver_settings())
            trigger = SerialTriggerBox(lab.trigger.port)
        except BaseException:
            lab.close()
            raise
        # what the simulated lab's .rig files say (a rig defines its body's frame); the
        # plant's constants and the scene's truth stay with the simulators
        rigs = TrackerSettings(n_markers=scene.n_markers, rigid_bodies=scene.definitions())
        return Instruments(controller=ctrl, tracker=lab.tracker, trigger=trigger,
                           extra={"lab": lab, "sim_operator": scene.operator,
                                  "tracker_settings": rigs})
    return _open_real_lab(host, lab_settings)


def _open_real_lab(host: str | None, lab_settings: str | None) -> Instruments:
    """The real lab: the controller at ``host`` (``HUMREP_FANUC_*`` for ports and
    credentials), the Certus through NDI's library and the trigger box, from the lab settings
    TOML (``[optotrak]`` driver settings, ``[tracker] rigs = ["hemisphere.rig", ...]`` in
    strober order, ``[trigger] port = "/dev/ttyUSB0"``)."""
    import tomllib

    from instruments.fanuc.client import FanucController
    from instruments.fanuc.settings import FanucSettings
    from instruments.optotrak.driver import OptotrakDriverSettings, OptotrakTracker
    from instruments.optotrak.interface import TrackerSettings
    from instruments.optotrak.rig import read_rig
    from instruments.optotrak.trigger import SerialTriggerBox

    if not lab_settings:
        raise InputFormatError("the real lab needs its settings file", field="--lab-settings",
                               expected="LAB.toml with [optotrak], [tracker] rigs, [trigger]")
    path = Path(lab_settings)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputFormatError(str(exc), path=path) from None
    rigs = doc.get("tracker", {}).get("rigs", [])
    port = doc.get("trigger", {}).get("port")
    if not rigs or not isinstance(port, str):
        raise InputFormatError("missing rigid bodies or trigger port", path=path,
                               field="tracker.rigs / trigger.port",
                               expected='rigs = ["hemisphere.rig", ...], port = "/dev/tty..."')
    bodies, first = [], 0
    for r in rigs:
        rp = (path.parent / r) if not Path(r).is_absolute() else Path(r)
        rig = read_rig(rp)
        bodies.append(rig.definition(rp.stem, first))
        first += len(rig.markers_mm)
    ctrl = FanucController(FanucSettings(host=host or "127.0.0.1").with_env())
    opened: list[Any] = [ctrl]
    try:
        tracker = OptotrakTracker.open(OptotrakDriverSettings.from_toml(path))
        opened.append(tracker)
        trigger = SerialTriggerBox(port)
    except BaseException:
        for dev in opened:
            dev.close()
        raise
    return Instruments(controller=ctrl, tracker=tracker, trigger=trigger, extra={
        "tracker_settings": TrackerSettings(n_markers=first, rigid_bodies=tuple(bodies))})


def instrument_status(instr: Instruments) -> tuple[tuple[str, str], ...]:
    """One line per instrument for the status bar (asked, never assumed)."""
    out = []
    if instr.controller is not None:
        try:
            st = instr.controller.status()
            where = f" {st.program}:{st.line}" if st.program else ""
            err = f" {st.error_text}" if st.error_code else ""
            out.append(("controller", f"{st.state.value}{where}{err}"))
        except HumrepError as exc:
            out.append(("controller", f"not answering ({exc})"))
    mon = instr.extra.get("monitor")
    if isinstance(mon, CaptureMonitor):
        out.append(("tracker", mon.line()))
    elif instr.tracker is not None:
        out.append(("tracker", "connected"))
    return tuple(out)


# -- capture ------------------------------------------------------------------------------------
@dataclass
class CaptureMonitor:
    """Live counts of a capture for the status bar (written by the acquisition threads)."""

    frames: int = 0
    visible: int = 0
    markers: int = 0
    t_first: float = float("nan")
    t_last: float = float("nan")
    samples: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def line(self) -> str:
        with self.lock:
            span = self.t_last - self.t_first
            rate = (self.frames - 1) / span if self.frames > 1 and span > 0 else 0.0
            return (f"{rate:.0f} Hz, {self.visible}/{self.markers} markers visible, "
                    f"{self.samples} joint samples")


def _tracker_settings(instr: Instruments, rate_hz: float = CAPTURE_RATE_HZ):
    """The tracker's collection settings at ``rate_hz``: the lab's rigid bodies (``.rig``
    files of the lab settings; in the simulated lab, its bodies' definitions)."""
    import dataclasses

    return dataclasses.replace(instr.extra["tracker_settings"], frame_rate_hz=float(rate_hz))


def _wait_idle(ctx: StepContext, ctrl: Any, name: str, timeout_s: float) -> Any:
    """Poll STATUS until ``name`` has ended (:func:`instruments.fanuc.idle.wait_ended`); an
    alarm, an abort on the controller or overtime suspends the step (a fault); the operator's
    abort interrupts the wait."""
    from instruments.fanuc.errors import ProgramOverdueError, ProgramStoppedError
    from instruments.fanuc.idle import wait_ended

    try:
        return wait_ended(ctrl, name, time.monotonic() + timeout_s, poll_s=0.02,
                          sleep=ctx.wait, check=ctx.check_abort)
    except (ProgramStoppedError, ProgramOverdueError) as exc:
        raise InstrumentFault("controller", str(exc)) from exc


def capture_run(ctx: StepContext, main: str, init: str, out: Path, *,
                attachments: dict[str, bytes], expected_s: float) -> dict[str, Any]:
    """Run ``init`` (to the start pose), then ``main`` while the tracker and the joint stream are
    recorded into ``out`` (MCAP) with a trigger edge at the start; returns the capture's counts.
    Finalizers stop the tracker, close the stream and finish the file whatever happens."""
    from humrep_lab.recording.schemas import SessionEvent, SyncEdge
    from humrep_lab.recording.writer import Recorder

    instr = ctx.instruments
    ctrl, tracker, trigger = instr.controller, instr.tracker, instr.trigger
    ctrl.run(init, confirm=True)           # consent was given for this step by the engine
    _wait_idle(ctx, ctrl, init, 60.0)
    mon = CaptureMonitor()
    instr.extra["monitor"] = mon
    stop = threading.Event()
    errors: list[BaseException] = []
    with Recorder(out, session={"session": str(ctx.store.root), "step": ctx.spec.name}) as rec:
        for name, data in attachments.items():
            rec.attach(name, data, "application/octet-stream")
        stream = ctrl.open_joint_stream()
        tracker.configure(_tracker_settings(instr, ctx.settings.get("frame_rate_hz",
                                                                    CAPTURE_RATE_HZ)))
        tracker.start()

        def joints() -> None:
            try:
                while not stop.is_set():
                    page = stream.read(0.1)
                    if len(page):
                        rec.record(page)
                        with mon.lock:
                            mon.samples += len(page)
            except BaseException as exc:  # reported by the step below
                errors.append(exc)

        def frames() -> None:
            try:
                while not stop.is_set():
                    for fr in tracker.get_frames(0.1):
                        rec.record(fr)
                        with mon.lock:
                            mon.frames += 1
                            mon.markers = len(fr.markers_m)
                            mon.visible = int(np.isfinite(fr.markers_m[:, 0]).sum())
                            mon.t_first = fr.t_host_s if mon.frames == 1 else mon.t_first
                            mon.t_last = fr.t_host_s
            except BaseException as exc:
                errors.append(exc)

        threads = [threading.Thread(target=joints, name="capture-joints", daemon=True),
                   threading.Thread(target=frames, name="capture-tracker", daemon=True)]
        for t in threads:
            t.start()
        try:
            ctx.wait(0.3)                         # a rest before the motion (sync, baseline)
            trigger.arm()
            edge = trigger.fire()
            rec.record(SyncEdge("trigger_box", edge.sequence, edge.t_host_s))
            rec.record(SessionEvent("program_started", time.monotonic(), main))
            ctrl.run(main, confirm=True)
            _wait_idle(ctx, ctrl, main, 3 * expected_s + 30.0)
            rec.record(SessionEvent("program_ended", time.monotonic(), main))
            ctx.wait(0.3)
            if errors:
                raise InstrumentFault("capture", f"acquisition stopped: {errors[0]}")
        except BaseException as exc:
            rec.record(SessionEvent("operator_abort" if "abort" in str(exc).lower()
                                    else "alarm", time.monotonic(), str(exc)))
            raise
        finally:
            stop.set()
            for t in threads:
                t.join(5.0)
            stream.close()
            tracker.stop()
            instr.extra.pop("monitor", None)
        counters = rec.counters()
    if counters.dropped:
        raise InstrumentFault("recorder", f"{counters.dropped} records dropped (queue full)")
    return {"tracker_frames": mon.frames, "joint_samples": mon.samples,
            "dropped": counters.dropped}


# -- steps --------------------------------------------------------------------------------------
def connect_step(ctx: StepContext) -> StepOutcome:
    """Ask each instrument for its state (never assumed) and record what answered."""
    instr = ctx.instruments
    if instr.controller is None or instr.tracker is None:
        raise InstrumentFault("lab", "controller or tracker not opened")
    st = instr.controller.status()
    lab = instr.extra.get("lab")
    tracker_settings = _tracker_settings(instr)
    instr.tracker.configure(tracker_settings)
    doc = {"controller": {"state": st.state.value, "program": st.program,
                          "error_code": st.error_code, "error_text": st.error_text},
           "tracker": {"markers": tracker_settings.n_markers,
                       "bodies": [b.name for b in tracker_settings.rigid_bodies]},
           "lab": "simulated" if lab is not None else "real"}
    if lab is not None:
        doc["simulated"] = {"addresses": lab.addresses(),
                            "plant": "drawn from the plausible range (its constants are the "
                                     "plant's own; nothing that plans or corrects reads them)"}
    (ctx.dir / "instruments.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    return StepOutcome({"instruments": "instruments.json"},
                       {"controller": st.state.value, "markers": tracker_settings.n_markers})


def calibrate_frames_step(ctx: StepContext) -> StepOutcome:
    """Identify T_R_OT and T_EE_HS: the automatic plan runs on the robot while the tracker
    captures. Rejected by the thresholds → the step fails with the reasons."""
    import dataclasses

    from humrep_lab.calibration.frames import frame_errors
    from humrep_lab.calibration.plan import PlanSettings, cell_clearance, make_plan
    from humrep_lab.calibration.results import calibrate_frames_live
    from humrep_lab.fileio import write_json

    instr = ctx.instruments
    lab = instr.extra.get("lab")
    known = {f.name for f in dataclasses.fields(PlanSettings)}
    check_known_keys(ctx.settings, known, "settings.calibrate_frames",
                     f"PlanSettings fields ({', '.join(sorted(known))})")
    plan = make_plan(PlanSettings(**{k: (tuple(v) if isinstance(v, list) else v)
                                     for k, v in ctx.settings.items()}),
                     clearance=cell_clearance())
    res, report = calibrate_frames_live(instr.controller, instr.tracker, ctx.dir, confirm=True,
                                        tracker_settings=_tracker_settings(instr), plan=plan)
    summary = {"accepted": bool(res.accepted), "rms_mm": report.get("rms_mm"),
               "sigma": report.get("sigma_summary")}
    if lab is not None:   # error against the simulator's truth, computed outside the estimator
        truth = lab.tracker.truth.scene
        ez, ex = frame_errors(res.T_R_OT, truth.T_R_OT), frame_errors(res.T_EE_HS,
                                                                      truth.T_EE_HS)
        summary["truth_error_mm"] = {"T_R_OT": ez[0] * 1e3, "T_EE_HS": ex[0] * 1e3}
        summary["truth_error_deg"] = {"T_R_OT": float(np.degrees(ez[1])),
                                      "T_EE_HS": float(np.degrees(ex[1]))}
        write_json(ctx.dir / "truth_error.json", summary)
    if not res.accepted:
        raise StepFailed("frame calibration rejected: " + "; ".join(res.reasons))
    return StepOutcome({"frames": "frames.json", "capture": "capture.parquet",
                        "hemisphere_toolframe": "hemisphere_toolframe.csv"}, summary)


def _operator(ctx: StepContext, task: str, text: str) -> None:
    """Tell the operator what to do now (the TUI shows it); in the simulated lab the simulated
    operator does it (``pivot``, a landmark, ``done``)."""
    ctx.message(text)
    op = ctx.instruments.extra.get("sim_operator")
    if op is not None:
        op.go(task)


def pivot_probe_step(ctx: StepContext) -> StepOutcome:
    """Pivot-calibrate the digitizing probe: the operator rests its tip in the divot and, once
    confirmed, swivels it about two axes for ``seconds`` while the tracker records; the tip
    offset (``probe.json``, with its residual) is what the digitizing uses. Refused (the step
    fails, with the reason) above ``threshold_m`` RMS, below ``min_span_deg`` or about one axis
    (``[settings.pivot_probe]``: :class:`~humrep_lab.calibration.probe.PivotSettings`). In the
    simulated lab the simulator's true tip is used only to report ``truth_error_mm``."""
    from humrep_lab.calibration.probe import PivotSettings, pivot_probe_live
    from humrep_lab.fileio import write_json

    s = PivotSettings.from_mapping(ctx.settings, "settings.pivot_probe")
    lab = ctx.instruments.extra.get("lab")
    instruction = (f"pivot the probe: tip in the divot, then swivel it about two axes "
                   f"(±20-30°) for {s.seconds:g} s")
    ctx.message(instruction)
    ctx.require_consent(f"{ctx.spec.name}: {instruction}. Probe tip in the divot?")

    def prompt(task: str) -> None:
        _operator(ctx, task, "pivot: swivel the probe now" if task == "pivot"
                  else "pivot: done, put the probe down")

    r, report = pivot_probe_live(ctx.instruments.tracker, ctx.dir, settings=s,
                                 tracker_settings=_tracker_settings(ctx.instruments),
                                 on_prompt=prompt, check_abort=ctx.check_abort,
                                 source={"lab": "simulated" if lab is not None else "real"})
    summary = {"passed": r.passed, "rms_mm": report["rms_mm"], "max_mm": report["max_mm"],
               "n_poses": r.n_poses, "rotation_span_deg": r.rotation_span_deg,
               "tip_probe_mm": (r.tip_probe_m * 1e3).tolist()}
    if lab is not None:   # against the simulator's true tip, after the estimate is made
        err = float(np.linalg.norm(r.tip_probe_m - lab.tracker.truth.scene.tip_probe_m))
        summary["truth_error_mm"] = err * 1e3
        write_json(ctx.dir / "truth_error.json", {"tip_truth_error_mm": err * 1e3})
    if not r.passed:
        raise StepFailed("probe pivot refused: " + r.reason)
    return StepOutcome({"probe": "probe.json", "frames": "pivot_frames.parquet"}, summary)


def _frames_of(ctx: StepContext) -> dict[str, np.ndarray]:
    doc = json.loads(ctx.output("calibrate_frames", "frames", trial_level=False).read_text())
    return {k: np.asarray(doc[k], dtype=float) for k in ("T_R_OT", "T_EE_HS")}


def simulated_bone(T_EE_HS: np.ndarray):
    """The simulated lab's humerus (its ground truth): clamped as the fixture's first virtual
    tool frame (1" distal to the head, across the flange), with a mounting error of a few mm
    and about a degree — so the digitized tool frame differs from the virtual one, as in the
    study. Given to the simulated operator who digitizes it; never seen by an estimator."""
    from humrep_lab.geometry import exp_so3, inv, make_pose
    from humrep_lab.mapping.toolframes import Fixture, virtual_toolframes
    from humrep_lab.motion.settings import DEFAULT_HUMERUS_LENGTH_M
    from instruments.optotrak.sim import SimHumerus

    L = DEFAULT_HUMERUS_LENGTH_M
    vt = virtual_toolframes(Fixture(humerus_length=L, n_rotations=12))
    mount_error = make_pose(exp_so3([0.010, -0.015, 0.020]), [0.002, -0.003, 0.0015])
    return SimHumerus(T_HS_H=inv(T_EE_HS) @ vt.T_EE_H[0] @ mount_error,
                      EM_H=np.array([-0.031, 0.0, -L]), EL_H=np.array([0.031, 0.0, -L]))


def digitize_humerus_step(ctx: StepContext) -> StepOutcome:
    """Digitize the humeral head and epicondyles with the probe at a pose facing the tracker
    (live, from the tracker's frames; the operator is prompted landmark by landmark), fit the GH
    centre and the ISB humerus frame, T_EE_H = T_EE_HS · T_HS_H. The probe's tip offset is the
    estimate of the session's ``pivot_probe`` step (recorded in ``humerus.json``). In the
    simulated lab the simulated operator strokes and touches the simulator's bone when
    prompted; its truth is used only to report ``truth_error_*`` afterwards."""
    from humrep_lab.calibration.frames import frame_errors
    from humrep_lab.calibration.plan import PlanSettings
    from humrep_lab.calibration.probe import probe_summary, read_probe
    from humrep_lab.calibration.results import digitize_humerus_live
    from humrep_lab.calibration.run import move_to
    from humrep_lab.fileio import write_json

    instr = ctx.instruments
    lab = instr.extra.get("lab")
    for kind, what in (("pivot_probe", "the probe's pivot calibration (its tip offset)"),
                       ("calibrate_frames", "the frame calibration (T_EE_HS)")):
        if not ctx.has_step(kind):
            raise InputFormatError(f"digitizing needs {what} before it",
                                   field="protocol.session_steps",
                                   expected=f"a {kind!r} step before 'digitize_humerus'")
    frames = _frames_of(ctx)
    probe_path = ctx.output("pivot_probe", "probe", trial_level=False)
    tip, probe_doc = read_probe(probe_path)
    move_to(instr.controller, np.radians(PlanSettings().home_deg), ctx.dir,
            name="HUMREP_DIGITIZE", confirm=True)          # consent was asked for this step

    def prompt(landmark: str) -> None:
        _operator(ctx, landmark, f"digitize: {landmark}")

    res, _ = digitize_humerus_live(
        instr.tracker, ctx.dir, T_EE_HS=frames["T_EE_HS"], tip_offset_m=tip,
        tracker_settings=_tracker_settings(instr), on_prompt=prompt,
        probe=probe_summary(probe_path.relative_to(ctx.store.root), probe_doc))
    truth = {}
    if lab is not None:   # the simulator's truth, afterwards
        e = frame_errors(res.T_HS_H, lab.tracker.truth.scene.humerus.T_HS_H)
        truth = {"truth_error_mm": e[0] * 1e3, "truth_error_deg": float(np.degrees(e[1]))}
        write_json(ctx.dir / "truth_error.json", truth)
    if res.T_EE_H is None or not res.accepted:
        raise StepFailed("humerus digitizing rejected: " + "; ".join(res.reasons))
    return StepOutcome({"humerus": "humerus.json", "toolframe": "toolframe.csv",
                        "points": "points.csv"},
                       {"head_radius_mm": res.head.radius * 1e3,
                        "head_rms_mm": res.head.rms * 1e3, **truth})


def upload_step(ctx: StepContext) -> StepOutcome:
    """Upload the INIT and replay programs (validated first; read back and compared)."""
    ctrl = ctx.instruments.controller
    init = ctrl.upload(ctx.output("program", "init"))
    main = ctrl.upload(ctx.output("program", "program"))
    for up in (init, main):
        if not up.verified:
            raise InstrumentFault("controller", f"{up.name}: read-back differs from what was "
                                                "sent; nothing will run")
    return StepOutcome({}, {"uploaded": [init.name, main.name], "device": main.device})


def _attachments(ctx: StepContext, program: Path, init: Path) -> dict[str, bytes]:
    """What makes a capture self-describing: the desired trial, mapping, calibration, programs."""
    from humrep_lab.geometry import inv

    mapping_path = ctx.output("map", "mapping")
    mapping = json.loads(mapping_path.read_text())
    trial = ctx.output("prepare", "trajectory")
    att = {f"trial{trial.suffix}": trial.read_bytes(), "mapping.json": mapping_path.read_bytes(),
           program.name: program.read_bytes(), init.name: init.read_bytes()}
    if ctx.has_step("calibrate_frames"):
        fr = _frames_of(ctx)
        T_EE_H = np.asarray(mapping["T_EE_H"], dtype=float)
        att["calibration.json"] = json.dumps({
            "T_R_OT": fr["T_R_OT"].tolist(),
            "T_HS_H": (inv(fr["T_EE_HS"]) @ T_EE_H).tolist(),
            "source": "calibrate_frames (T_HS_H = inv(T_EE_HS) · the mapped T_EE_H)"}).encode()
    return att


def run_step(ctx: StepContext) -> StepOutcome:
    """Replay the uploaded program while recording; ``capture.mcap`` and the controller's
    joint stream as ``joints.parquet`` (t on the controller clock, from the program start)."""
    from humrep_lab.motion.formats.seed import write_joint_table

    program, init = ctx.output("program", "program"), ctx.output("program", "init")
    meta = json.loads(ctx.output("map", "mapping").read_text())
    counts = capture_run(ctx, program.stem, init.stem, ctx.dir / "capture.mcap",
                         attachments=_attachments(ctx, program, init),
                         expected_s=float(meta.get("duration_s", 10.0)))
    t, q = program_joints(ctx.dir / "capture.mcap")
    write_joint_table(ctx.dir / "joints.parquet", t, q)
    return StepOutcome({"capture": "capture.mcap", "joints": "joints.parquet"}, counts)


def program_joints(capture: Path) -> tuple[np.ndarray, np.ndarray]:
    """The controller's joint stream while the replay ran (from its ``program_started`` event,
    host clock, to the end), times on the controller clock from that start (s, rad URDF)."""
    from humrep_lab.recording.reader import read_capture

    cap = read_capture(capture)
    j = cap.joints
    starts = [e.t_host_s for e in cap.events if e.kind == "program_started"]
    keep = j.t_host_s >= (starts[0] - 0.02 if starts else -np.inf)
    if keep.sum() < 3:
        raise InstrumentFault("controller", f"{capture.name}: no joint samples after the start")
    t = j.t_controller_s[keep]
    return t - t[0], j.q[keep]


def _verify_capture(capture: Path, out: Path, report: bool = False) -> dict[str, Any]:
    """Verification from the capture alone, on the synchronized clocks (the replay path)."""
    from humrep_lab.recording.reader import read_capture
    from humrep_lab.recording.replay import derive

    doc, result, _sync = derive(read_capture(capture), out, name=capture.name, report=report)
    return {"all_pass": bool(result.all_passed), "doc": doc}


REFINE_KEYS = ("iterations", "operator_filter", "virtual_iterations", "virtual_load_weight")
"""The ``[settings.refine]`` keys: :class:`~humrep_lab.program.refine.RefineSettings` fields."""


def refine_settings(table) -> object:
    """The refinement's settings from a protocol's ``[settings.refine]`` table (``iterations``
    default 2 here; the others ``RefineSettings``' defaults); raises :class:`InputFormatError`
    naming the table for an unknown key or a bad value."""
    from humrep_lab.program.refine import RefineSettings

    check_known_keys(table, REFINE_KEYS, "settings.refine", ", ".join(REFINE_KEYS))
    chosen = {k: table[k] for k in REFINE_KEYS if k in table}
    chosen.setdefault("iterations", 2)
    if not all(isinstance(chosen[k], int) and not isinstance(chosen[k], bool)
               for k in ("iterations", "virtual_iterations") if k in chosen):
        raise InputFormatError(f"{chosen}", field="settings.refine",
                               expected="iterations and virtual_iterations whole numbers")
    w = chosen.get("virtual_load_weight", 0.0)
    if isinstance(w, bool) or not isinstance(w, int | float):
        raise InputFormatError(f"virtual_load_weight = {w!r}", field="settings.refine",
                               expected="virtual_load_weight a number >= 0")
    try:
        return RefineSettings(**chosen)
    except HumrepError as exc:
        raise InputFormatError(str(exc), field="settings.refine") from None


def refine_step(ctx: StepContext) -> StepOutcome:
    """Correct segment times and waypoints from the robot's own runs (iterative learning): each
    iteration is uploaded under its own name, run while recording, and measured from the
    controller's joint stream; stops when the study's goals are met or after ``iterations``
    (``[settings.refine]``, default 2; also ``operator_filter``, ``virtual_iterations`` and
    ``virtual_load_weight``, the :class:`~humrep_lab.program.refine.RefineSettings` fields:
    model iterations on the model identified from the runs before each robot run, fewer runs
    on the specimen for more compute, and the weight of the loads' error in them). Skipped
    when the last verification met every goal."""
    import dataclasses

    from humrep_lab.fileio import write_json
    from humrep_lab.program.motion_program import to_tp
    from humrep_lab.program.refine import best_iteration, goals_met, refine
    from humrep_lab.program.refine_cli import load_inputs
    from instruments.fanuc.ls import program_name, save_ls

    settings = refine_settings(ctx.settings)          # bad settings fail before any work
    if ctx.has_step("verify"):
        _, rec = ctx.completed("verify")
        if rec.summary.get("all_pass"):
            return StepOutcome({}, {"refined": False, "reason": "every goal already met"})
    mapping = ctx.output("map", "mapping")
    trial, T_R_MC, desired, mp = load_inputs(ctx.output("prepare", "trajectory"), mapping,
                                             ctx.output("program", "program"))
    n = settings.iterations
    expected = float(desired.times[-1] - desired.times[0])
    counter = {"k": 0}
    base = mp.name

    def execute(p):
        k = counter["k"]
        counter["k"] += 1
        ctx.check_abort()
        p = dataclasses.replace(p, name=program_name(f"{base}_R{k}", max_length=30))
        d = ctx.dir / f"iter_{k:02d}"
        d.mkdir(parents=True, exist_ok=True)
        main, init = to_tp(p)
        init_path = save_ls(init, d)
        main_path = save_ls(main, d, init=init)
        for path in (init_path, main_path):
            if not ctx.instruments.controller.upload(path).verified:
                raise InstrumentFault("controller", f"{path.name}: read-back differs")
        ctx.message(f"refinement run {k}: {main.name}")
        capture_run(ctx, main.name, init.name, d / "capture.mcap",
                    attachments=_attachments(ctx, main_path, init_path), expected_s=expected)
        return program_joints(d / "capture.mcap")

    rows = []

    def keep(it):
        write_json(ctx.dir / f"iter_{it.index:02d}" / "metrics.json", it.metrics)
        rows.append({"iteration": it.index, **{k: it.metrics[k] for k in (
            "nmae_percent", "duration_error_percent", "score", "kinematic_goals_met",
            "loads") if k in it.metrics}})
        ctx.progress(it.index + 1, n + 1, "refinement iterations")

    its = refine(trial, T_R_MC, desired, mp, execute, settings, on_iteration=keep)
    best = best_iteration(its)
    bdir = f"iter_{best.index:02d}"
    v = _verify_capture(ctx.dir / bdir / "capture.mcap", ctx.dir / bdir / "replay")
    write_json(ctx.dir / "refine.json", {"iterations": rows, "best_iteration": best.index,
                                         "goals_met": goals_met(best.metrics)})
    return StepOutcome({"capture": f"{bdir}/capture.mcap", "refine": "refine.json",
                        "verification": f"{bdir}/replay/verification"},
                       {"iterations": rows, "best_iteration": best.index,
                        "goals_met": goals_met(best.metrics), "all_pass": v["all_pass"]})


HANDLERS = {"connect": connect_step, "pivot_probe": pivot_probe_step,
            "calibrate_frames": calibrate_frames_step,
            "digitize_humerus": digitize_humerus_step, "upload": upload_step, "run": run_step,
            "refine": refine_step}
