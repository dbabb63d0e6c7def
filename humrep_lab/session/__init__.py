"""Sessions at the robot: a protocol compiled to steps, an engine that runs them, a store.

A session is a folder (``sessions/<date>-<name>/``): ``session.toml`` (operator, specimen, cell,
protocol, settings, versions), one folder per step with one sub-folder per attempt, every
capture, and ``session.log`` (JSON lines). The engine (:mod:`humrep_lab.session.engine`) runs the
steps in order, persists each step's completion, resumes at the first unfinished step after a
crash, never overwrites a result (a re-run adds an attempt), suspends on instrument faults and
aborts on request. The TUI and the CLI only call into it.
"""
